"""Tests for the scene suites (config/scenes/*.yaml and metric_planner_ros.core.research.suites)."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from metric_planner_ros.core.research import suites
from metric_planner_ros.core.world.exact import shortest_path

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "config" / "scenes"
KEYS = ["name", "bounds", "start", "goal", "obstacles"]

PAPER_NAMES = ["goal_only", "1obs_centre", "1obs_shift", "1obs_corner", "1obs_far", "2obs_aligned",
               "2obs_diagonal", "2obs_vertical", "2obs_unseen", "3obs_cluster", "3obs_spread", "train"]
PAPER_COUNTS = [0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 2]
STRESS_NAMES = ["dense4_box", "dense4_row", "dense5_cross", "dense5_mixed", "dense6_plain", "dense6_grid",
                "overlap_050", "overlap_025"]
STRESS_COUNTS = [4, 4, 5, 5, 6, 6, 2, 2]


def raw_suite(fname):
    data = yaml.safe_load((SCENES / fname).read_text())
    assert isinstance(data, dict) and list(data) == ["scenes"]
    return data["scenes"]


def check_scene_form(s):
    assert list(s) == KEYS  # exact keys, in the documented order
    assert isinstance(s["name"], str) and s["name"]
    b = s["bounds"]
    assert len(b) == 4 and b[0] < b[1] and b[2] < b[3]
    assert len(s["start"]) == 2 and len(s["goal"]) == 2
    assert isinstance(s["obstacles"], list)
    for row in s["obstacles"]:
        assert len(row) == 3 and row[2] > 0 and all(math.isfinite(v) for v in row)
    for p in (s["start"], s["goal"]):
        assert b[0] <= p[0] <= b[1] and b[2] <= p[1] <= b[3]
        for x, y, r in s["obstacles"]:
            assert math.hypot(p[0] - x, p[1] - y) > r, (s["name"], p, (x, y, r))


def exact_length(s):
    return shortest_path(s["start"], s["goal"], s["obstacles"], s["bounds"])[0]


# ---------------------------------------------------------------------------- files
@pytest.mark.parametrize("fname,count", [("paper.yaml", 12), ("stress.yaml", 8), ("random.yaml", 100),
                                         ("validation.yaml", 20)])
def test_suite_file_form(fname, count):
    scenes = raw_suite(fname)
    assert len(scenes) == count
    names = [s["name"] for s in scenes]
    assert len(set(names)) == len(names)
    for s in scenes:
        check_scene_form(s)


def test_train_file_is_the_paper_training_scene():
    s = yaml.safe_load((SCENES / "train.yaml").read_text())
    check_scene_form(s)
    assert s == {"name": "train", "bounds": [-1.5, 1.5, -1.5, 1.5], "start": [-1.0, -1.0], "goal": [1.0, 1.0],
                 "obstacles": [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]}
    assert exact_length(s) == pytest.approx(2.9250, abs=1e-3)
    assert suites.load_named_suite("train") == [s]


def test_paper_suite_names_counts_and_common_setup():
    scenes = raw_suite("paper.yaml")
    assert [s["name"] for s in scenes] == PAPER_NAMES
    assert [len(s["obstacles"]) for s in scenes] == PAPER_COUNTS
    for s in scenes:
        assert s["start"] == [-1.0, -1.0] and s["goal"] == [1.0, 1.0]
        assert s["bounds"] == [-1.5, 1.5, -1.5, 1.5]
        assert all(r == 0.3 for _, _, r in s["obstacles"])
    by = {s["name"]: s for s in scenes}
    assert by["1obs_centre"]["obstacles"] == [[0.0, 0.0, 0.3]]
    assert by["train"] == yaml.safe_load((SCENES / "train.yaml").read_text())


def test_stress_suite_names_counts():
    scenes = raw_suite("stress.yaml")
    assert [s["name"] for s in scenes] == STRESS_NAMES
    assert [len(s["obstacles"]) for s in scenes] == STRESS_COUNTS
    by = {s["name"]: s for s in scenes}
    for name, sep in (("overlap_050", 0.5), ("overlap_025", 0.25)):
        (x1, y1, r1), (x2, y2, r2) = by[name]["obstacles"]
        assert r1 == r2 == 0.3
        assert math.hypot(x1 - x2, y1 - y2) == pytest.approx(sep, abs=1e-12)
        assert math.hypot(x1 - x2, y1 - y2) < r1 + r2  # physically overlapping
        # placed across the diagonal: the centre line is perpendicular to start-goal, midpoint on it
        assert (x1 - x2) * 1.0 + (y1 - y2) * 1.0 == pytest.approx(0.0, abs=1e-12)
        assert (x1 + x2) / 2 == pytest.approx((y1 + y2) / 2, abs=1e-12)


@pytest.mark.parametrize("fname", ["paper.yaml", "stress.yaml", "validation.yaml"])
def test_every_scene_feasible(fname):
    for s in raw_suite(fname):
        L, path = shortest_path(s["start"], s["goal"], s["obstacles"], s["bounds"])
        assert math.isfinite(L), s["name"]
        assert L >= math.dist(s["start"], s["goal"]) - 1e-12


def test_paper_scene_geometry_matches_descriptions():
    by = {s["name"]: s for s in raw_suite("paper.yaml")}
    straight = 2.0 * math.sqrt(2.0)
    L = {k: exact_length(v) for k, v in by.items()}
    assert L["goal_only"] == pytest.approx(straight)
    assert L["1obs_far"] == pytest.approx(straight)        # away from the start-goal line
    assert L["2obs_diagonal"] == pytest.approx(straight)   # threads between the two
    for k in ("1obs_centre", "1obs_shift", "1obs_corner", "2obs_aligned", "2obs_vertical", "2obs_unseen",
              "3obs_cluster", "3obs_spread", "train"):
        assert L[k] > straight + 1e-6, k                   # obstacle(s) cut the straight line
    assert L["3obs_cluster"] == max(L.values())            # "forcing a wide detour"
    # "slaloms": the exact path touches every disc of 3obs_spread, alternating sides
    s = by["3obs_spread"]
    _, path = shortest_path(s["start"], s["goal"], s["obstacles"], s["bounds"])
    sides = []
    for x, y, r in s["obstacles"]:
        d = np.hypot(path[:, 0] - x, path[:, 1] - y) - r
        k = int(np.argmin(d))
        assert d[k] < 1e-6
        sides.append(np.sign((path[k, 1] - y) - (path[k, 0] - x)))
    assert sides[0] != sides[1] != sides[2]


def test_random_file_matches_generator():
    assert raw_suite("random.yaml") == suites.random_suite()


def test_validation_file_matches_generator_and_header():
    text = (SCENES / "validation.yaml").read_text()
    assert "python -m metric_planner_ros.core.research.suites --write-validation" in text.splitlines()[1]
    assert raw_suite("validation.yaml") == suites.validation_suite()


# ---------------------------------------------------------------------------- generators
def test_random_suite_properties():
    scenes = suites.random_suite()
    assert len(scenes) == 100
    assert [s["name"] for s in scenes] == [f"random_{i:03d}" for i in range(100)]
    counts = [len(s["obstacles"]) for s in scenes]
    assert min(counts) >= 1 and max(counts) <= 6 and len(set(counts)) == 6
    for s in scenes:
        check_scene_form(s)
        assert s["start"] == [-1.0, -1.0] and s["goal"] == [1.0, 1.0]
        for x, y, r in s["obstacles"]:
            assert -0.8 <= x <= 0.8 and -0.8 <= y <= 0.8 and r == 0.3
        assert math.isfinite(exact_length(s))


def test_random_suite_deterministic_per_seed():
    a, b = suites.random_suite(20, seed=7), suites.random_suite(20, seed=7)
    assert a == b
    assert suites.random_suite(20, seed=8) != a
    assert suites.random_suite(100, seed=0)[:20] == suites.random_suite(20, seed=0)


def test_validation_differs_from_random():
    val = suites.validation_suite()
    assert len(val) == 20 and len({s["name"] for s in val}) == 20
    rnd = suites.random_suite()
    rnd_obstacles = {tuple(map(tuple, s["obstacles"])) for s in rnd}
    assert not any(tuple(map(tuple, s["obstacles"])) in rnd_obstacles for s in val)
    radii = [r for s in val for _, _, r in s["obstacles"]]
    assert min(radii) >= 0.2 and max(radii) <= 0.35 and len(set(radii)) > 5
    assert all(1 <= len(s["obstacles"]) <= 5 for s in val if not s["name"].startswith("val_corridor"))
    assert sum(s["name"].startswith("val_corridor") for s in val) == 2
    for s in val:
        check_scene_form(s)


@pytest.mark.parametrize("gap", suites.CORRIDOR_GAPS)
def test_corridor_gap_exact(gap):
    (s,) = [c for c in suites.corridor_suite() if c["name"] == f"corridor_{gap:g}"]
    check_scene_form(s)
    (x1, y1, r1), (x2, y2, r2) = s["obstacles"]
    assert r1 == r2 == 0.3
    assert math.hypot(x1 - x2, y1 - y2) - r1 - r2 == pytest.approx(gap, abs=1e-12)
    # symmetric about the start-goal diagonal and straddling it: the diagonal runs through the gap
    assert x1 == pytest.approx(-x2, abs=1e-15) and y1 == pytest.approx(-y2, abs=1e-15)
    assert x1 == pytest.approx(-y1, abs=1e-15)
    for x, y, r in s["obstacles"]:
        assert abs(y - x) / math.sqrt(2.0) == pytest.approx(r + gap / 2, abs=1e-12)
    assert exact_length(s) == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)


def test_corridor_suite_names_and_custom_gaps():
    assert [s["name"] for s in suites.corridor_suite()] == [
        "corridor_0.02", "corridor_0.05", "corridor_0.1", "corridor_0.2", "corridor_0.3", "corridor_0.4",
        "corridor_0.5", "corridor_0.6"]
    assert [s["name"] for s in suites.corridor_suite((0.07,))] == ["corridor_0.07"]


# ---------------------------------------------------------------------------- loading / writing
@pytest.mark.parametrize("name,count", [("paper", 12), ("stress", 8), ("random", 100), ("corridor", 8),
                                        ("validation", 20), ("train", 1)])
def test_load_named_suite(name, count):
    scenes = suites.load_named_suite(name)
    assert len(scenes) == count
    for s in scenes:
        check_scene_form(s)
        assert all(type(v) is float for v in s["bounds"] + s["start"] + s["goal"])


def test_load_named_suite_unknown_and_path():
    with pytest.raises(ValueError, match="known suites"):
        suites.load_named_suite("nope")
    assert suites.load_named_suite(str(SCENES / "paper.yaml")) == suites.load_named_suite("paper")
    assert suites.scenes_dir() == SCENES


def test_write_suite_roundtrip(tmp_path):
    scenes = suites.corridor_suite((0.1, 0.3)) + [suites.make_scene("empty")]
    p = suites.write_suite(tmp_path / "x" / "s.yaml", scenes, header="line one\nline two")
    text = p.read_text()
    assert text.startswith("# line one\n# line two\n")
    assert suites.load_suite_file(p) == scenes
    assert yaml.safe_load(text)["scenes"][2]["obstacles"] == []


def test_scene_class_accepts_suite_dicts():
    scene_mod = pytest.importorskip("metric_planner_ros.core.world.scene")
    for name in ("paper", "stress", "validation", "train"):
        for d in suites.load_named_suite(name):
            sc = scene_mod.Scene.from_dict(d)
            assert sc.occupancy_problems() == []


def test_main_writes_validation(tmp_path):
    assert suites.main(["--write-validation", "--write-random", "--dir", str(tmp_path)]) == 0
    assert (tmp_path / "validation.yaml").read_text() == (SCENES / "validation.yaml").read_text()
    assert (tmp_path / "random.yaml").read_text() == (SCENES / "random.yaml").read_text()
