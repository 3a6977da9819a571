"""Generalization suites (research.generalization): determinism, validity, distributions, files, summaries."""
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from metric_planner_ros.core.research import generalization as G
from metric_planner_ros.core.research import suites
from metric_planner_ros.core.research.evaluate import evaluate_scene, straight_depth, summarize
from metric_planner_ros.core.world.exact import shortest_path
from metric_planner_ros.core.world.geometry import polyline_length
from metric_planner_ros.core.world.scene import Scene

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
RANDOM = ("anywhere", "rooms", "gaps", "traps")
SMALL = 4


@pytest.fixture(scope="module")
def full():
    """Every split at full size (generated once; the exact shortest path is the slow part)."""
    return {(s, sp): G.generate(s, sp) for s in G.SUITES for sp in G.SPLITS}


def sides(s):
    b = s["bounds"]
    return b[1] - b[0], b[3] - b[2]


def rim_distance(p, discs):
    return min((math.hypot(p[0] - x, p[1] - y) - r for x, y, r in discs), default=math.inf)


def blocked_fraction(p, discs, n=360):
    """Fraction of ray directions from p that hit a disc (a terminal inside a cup is mostly walled in)."""
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    d = np.stack([np.cos(th), np.sin(th)], 1)
    D = np.asarray(discs, float)
    c = D[:, :2] - np.asarray(p, float)
    along = c @ d.T
    perp = np.abs(c[:, 0, None] * d[None, :, 1] - c[:, 1, None] * d[None, :, 0])
    return float(np.mean(((along > 0) & (perp < D[:, 2, None])).any(0)))


# ---------------------------------------------------------------------------- determinism, splits
@pytest.mark.parametrize("suite", RANDOM)
def test_same_seed_same_scenes_and_prefix(suite):
    gen = getattr(G, f"{suite}_suite")
    a, b = gen(SMALL, 123), gen(SMALL, 123)
    assert a == b
    assert gen(SMALL - 1, 123) == a[:SMALL - 1]            # per-scene streams: a prefix of a longer suite
    assert gen(SMALL, 124) != a
    assert G.generate(suite, "test", SMALL) == G.generate(suite, "test")[:SMALL]


@pytest.mark.parametrize("suite", RANDOM)
def test_validation_and_test_differ(full, suite):
    assert G.SEEDS[suite]["test"] != G.SEEDS[suite]["val"]
    test, val = full[suite, "test"], full[suite, "val"]
    assert (len(test), len(val)) == (G.COUNTS[suite]["test"], G.COUNTS[suite]["val"])
    keys = lambda scenes: {(tuple(s["start"]), tuple(s["goal"]), tuple(map(tuple, s["obstacles"]))) for s in scenes}
    assert not keys(test) & keys(val)


def test_clicks_is_the_same_for_validation_and_test(full):
    assert full["clicks", "test"] == full["clicks", "val"] == G.clicks_suite()


def test_generate_rejects_unknown():
    with pytest.raises(ValueError):
        G.generate("nope")
    with pytest.raises(ValueError):
        G.generate("anywhere", "train")


# ---------------------------------------------------------------------------- validity
@pytest.mark.parametrize("suite", G.SUITES)
def test_every_scene_valid(full, suite):
    for split in G.SPLITS:
        scenes = full[suite, split]
        names = [s["name"] for s in scenes]
        assert len(set(names)) == len(names)
        for i, s in enumerate(scenes):
            assert re.fullmatch(rf"{suite}_{i:03d}(_.+)?", s["name"]), s["name"]
            assert list(s) == list(suites.SCENE_KEYS)
            sc = Scene.from_dict(s)
            assert sc.occupancy_problems() == []
            xmin, xmax, ymin, ymax = s["bounds"]
            clr = 0.05 * max(1.0, max(sides(s)) / 3.0)
            for p in (s["start"], s["goal"]):
                assert xmin + clr <= p[0] <= xmax - clr and ymin + clr <= p[1] <= ymax - clr, s["name"]
                assert rim_distance(p, s["obstacles"]) >= clr, s["name"]
            L, _ = shortest_path(s["start"], s["goal"], s["obstacles"], s["bounds"])
            assert math.isfinite(L) and L >= math.dist(s["start"], s["goal"]) - 1e-9, s["name"]
            # YAML-exact numbers: 4 decimals for coordinates, 3 for radii
            for v in s["bounds"] + s["start"] + s["goal"] + [c for x, y, _ in s["obstacles"] for c in (x, y)]:
                assert v == round(v, 4)
            assert all(r == round(r, 3) and r > 0 for *_, r in s["obstacles"])


# ---------------------------------------------------------------------------- distributions
def test_anywhere_distribution(full):
    scenes = full["anywhere", "test"]
    assert {len(s["obstacles"]) for s in scenes} == set(range(9))
    radii = [r for s in scenes for *_, r in s["obstacles"]]
    assert 0.1 <= min(radii) < 0.13 and 0.37 < max(radii) <= 0.4
    for s in scenes:
        assert s["bounds"] == [-1.5, 1.5, -1.5, 1.5]
        assert math.dist(s["start"], s["goal"]) >= 0.5
        assert all(-1.5 <= x <= 1.5 and -1.5 <= y <= 1.5 for x, y, _ in s["obstacles"])
    for key in ("goal", "start"):
        quadrants = {(s[key][0] > 0, s[key][1] > 0) for s in scenes}
        assert len(quadrants) == 4, key
        xs = [s[key][0] for s in scenes]
        assert min(xs) < -1.2 and max(xs) > 1.2                      # all the way to the margins
    assert len({tuple(s["start"]) for s in scenes}) == len(scenes)   # not a fixed start
    assert sum(straight_depth(s) > G.DEEP for s in scenes) >= 20


def test_rooms_distribution(full):
    scenes = full["rooms", "test"]
    w, h = np.array([sides(s) for s in scenes]).T
    assert w.min() >= 5 - 1e-9 and w.max() <= 25 + 1e-9 and h.min() >= 5 - 1e-9 and h.max() <= 25 + 1e-9
    assert w.max() - w.min() > 15 and h.max() - h.min() > 15
    assert np.mean(np.abs(w - h) > 3) > 0.5                         # mostly non-square
    x0 = [s["bounds"][0] for s in scenes]
    y0 = [s["bounds"][2] for s in scenes]
    assert min(x0) >= -50 and max(x0) <= 50 and max(x0) - min(x0) > 60 and max(y0) - min(y0) > 60
    counts = [len(s["obstacles"]) for s in scenes]
    assert min(counts) >= 10 and max(counts) <= 50 and max(counts) - min(counts) > 30
    radii = [r for s in scenes for *_, r in s["obstacles"]]
    assert 0.1 <= min(radii) < 0.12 and 0.78 < max(radii) <= 0.8
    overlapping = 0
    for s in scenes:
        b = s["bounds"]
        assert all(b[0] <= x <= b[1] and b[2] <= y <= b[3] for x, y, _ in s["obstacles"])
        assert math.dist(s["start"], s["goal"]) >= math.hypot(*sides(s)) / 3
        d = np.asarray(s["obstacles"])
        dist = np.hypot(*(d[:, None, :2] - d[None, :, :2]).transpose(2, 0, 1))
        overlapping += bool(np.any(np.triu(dist < d[:, None, 2] + d[None, :, 2], 1)))
    assert overlapping > 10


def test_clicks_goals():
    scenes = G.clicks_suite()
    lattice = [round(float(v), 4) for v in np.linspace(-1.3, 1.3, 7)]
    assert lattice == [-1.3, -0.8667, -0.4333, 0.0, 0.4333, 0.8667, 1.3]
    empty = [s for s in scenes if not s["obstacles"]]
    train = [s for s in scenes if s["obstacles"]]
    assert scenes == empty + train and (len(empty), len(train)) == (48, 46)
    grid = {(x, y) for x in lattice for y in lattice}
    assert {tuple(s["goal"]) for s in empty} == grid - {(-0.8667, -0.8667)}
    assert {tuple(s["goal"]) for s in train} == grid - {(-0.8667, -0.8667), (0.0, 0.0), (0.4333, 0.4333)}
    for s in scenes:
        assert s["start"] == [-1.0, -1.0] and s["bounds"] == [-1.5, 1.5, -1.5, 1.5]
        assert s["obstacles"] in ([], [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]])
    assert [s["name"] for s in scenes] == [f"clicks_{i:03d}" for i in range(94)]


def test_gaps_distribution(full):
    scenes = full["gaps", "test"]
    assert {len(s["obstacles"]) for s in scenes} == {2, 3}
    gaps, through = [], 0
    for s in scenes:
        assert all(3 - 1e-9 <= v <= 10 + 1e-9 for v in sides(s))
        d = s["obstacles"]
        rim = [math.hypot(b[0] - a[0], b[1] - a[1]) - a[2] - b[2] for a, b in zip(d, d[1:] + d[:1])]
        named = float(re.fullmatch(r"gaps_\d{3}_g(\d+\.\d{4})", s["name"]).group(1))
        g = rim[0]
        assert named == pytest.approx(g, abs=6e-5)
        assert 0.01 - 2e-4 <= g <= 0.6 + 2e-4
        if len(d) == 3:  # equal gaps along the row; the third pair is far apart
            assert min(rim[1], rim[2]) == pytest.approx(g, abs=4e-4) and max(rim[1], rim[2]) > g
        # the straight segment crosses the centre line of the gap pair, near the gap
        (x1, y1, r1), (x2, y2, r2) = d[:2]
        c1, c2 = np.array([x1, y1]), np.array([x2, y2])
        e = (c2 - c1) / np.linalg.norm(c2 - c1)
        mid = c1 + e * (r1 + g / 2)
        a, b = np.array(s["start"]), np.array(s["goal"])
        u = (b - a) / np.linalg.norm(b - a)
        assert abs(float(np.dot(u, e))) < 1e-3                     # row perpendicular to the segment
        off = float(u[0] * (mid - a)[1] - u[1] * (mid - a)[0])
        assert abs(off) <= g / 2 + 0.5 * max(r1, r2) + 1e-3
        t = float(np.dot(mid - a, u))
        assert 0 < t < np.linalg.norm(b - a)
        through += abs(off) < g / 2
        gaps.append(g)
    assert min(gaps) < 0.03 and max(gaps) > 0.3
    assert 15 <= through <= 45                                    # both through and beside the gap


def test_traps_distribution(full):
    scenes = full["traps", "test"]
    hints = [re.fullmatch(r"traps_\d{3}_([CU])(\d+)_(goal|start)in", s["name"]).groups() for s in scenes]
    assert {h[0] for h in hints} == {"C", "U"} and {h[2] for h in hints} == {"goal", "start"}
    assert all(int(n) == len(s["obstacles"]) for (_, n, _), s in zip(hints, scenes))
    assert {len(s["obstacles"]) for s in scenes} <= set(range(5, 13)) and len({len(s["obstacles"]) for s in scenes}) > 4
    for (_, _, inside), s in zip(hints, scenes):
        d = s["obstacles"]
        assert all(math.hypot(b[0] - a[0], b[1] - a[1]) < a[2] + b[2] for a, b in zip(d, d[1:]))  # a closed wall
        assert straight_depth(s) > G.DEEP                          # the straight line runs into the wall
        p_in, p_out = (s["goal"], s["start"]) if inside == "goal" else (s["start"], s["goal"])
        assert blocked_fraction(p_in, d) > 0.55 > 0.45 > blocked_fraction(p_out, d), s["name"]
        L = shortest_path(s["start"], s["goal"], d, s["bounds"])[0]
        assert L > 1.3 * math.dist(s["start"], s["goal"]), s["name"]   # the way out is around, not through
    angles = {round(math.degrees(math.atan2(s["goal"][1] - s["start"][1], s["goal"][0] - s["start"][0])) / 90)
              for s in scenes}
    assert len(angles) >= 4                                       # random orientation


# ---------------------------------------------------------------------------- files and names
def test_written_files_reload_exactly_and_match_committed(full, tmp_path, capsys):
    assert suites.main(["--write-generalization", "--dir", str(tmp_path)]) == 0
    for s in G.SUITES:
        for sp in G.SPLITS:
            name = G.file_name(s, sp)
            text = (tmp_path / name).read_text()
            assert "Generated by: python -m metric_planner_ros.core.research.suites --write-generalization. " \
                   "Do not edit by hand." in text
            if s != "clicks":
                assert f"seed={G.SEEDS[s][sp]}" in text
            assert suites.load_suite_file(tmp_path / name) == full[s, sp]
            assert suites.load_suite_file(SCENES / name) == full[s, sp], f"{name} is stale: rerun {G.COMMAND}"
            assert (SCENES / name).read_text() == text
    capsys.readouterr()
    assert suites.main(["--list"]) == 0
    out = capsys.readouterr().out
    assert "anywhere: 200 scenes" in out and "anywhere_val: 60 scenes" in out and "traps: 40 scenes" in out


def test_named_suites(full):
    assert suites.GENERALIZATION_SUITES == G.SUITES
    for s in G.SUITES:
        assert s in suites.NAMED_SUITES and f"{s}_val" in suites.NAMED_SUITES
        assert suites.load_named_suite(s) == full[s, "test"]
        assert suites.load_named_suite(f"{s}_val") == full[s, "val"]
    union = suites.load_named_suite("generalization")
    assert union == [d for s in G.SUITES for d in full[s, "test"]]
    assert len(union) == 200 + 100 + 94 + 60 + 40
    assert suites.load_named_suite("generalization_val") == [d for s in G.SUITES for d in full[s, "val"]]


# ---------------------------------------------------------------------------- evaluation additions
def test_straight_depth_known_scenes():
    base = dict(name="d", bounds=[-3.0, 3.0, -3.0, 3.0], start=[-1.0, -1.0], goal=[1.0, 1.0])
    assert straight_depth({**base, "obstacles": []}) == 0.0
    assert straight_depth({**base, "obstacles": [[0.0, 0.0, 0.3]]}) == pytest.approx(1.0)
    assert straight_depth({**base, "obstacles": [[0.3, -0.3, 0.3]]}) == 0.0             # misses the diagonal
    off = [0.1, -0.1, 0.3]                                                              # 0.2 / sqrt 2 from it
    assert straight_depth({**base, "obstacles": [off]}) == pytest.approx((0.3 - 0.2 / math.sqrt(2)) / 0.3)
    assert straight_depth({**base, "obstacles": [[2.0, 2.0, 0.5]]}) == 0.0              # on the line, past the goal
    two = {**base, "obstacles": [[0.3, -0.3, 0.3], off]}
    assert straight_depth(Scene.from_dict(two)) == straight_depth(two) == pytest.approx(0.5286, abs=1e-4)


class _ExactStub:
    def configure(self, **kw):
        pass

    def plan(self, s):
        L, wp = shortest_path(s.start, s.goal, s.obstacles, s.bounds)
        return SimpleNamespace(path=wp, cost=L, length=polyline_length(wp), reason="")

    def path_cost(self, s, path):
        return polyline_length(path)


def test_evaluate_scene_rows_have_depth_and_empty():
    scenes = G.clicks_suite()
    empty, crossing = scenes[0], next(s for s in scenes if straight_depth(s) > 0.5)
    r0 = evaluate_scene(_ExactStub(), Scene.from_dict(empty))
    r1 = evaluate_scene(_ExactStub(), Scene.from_dict(crossing))
    assert (r0["empty"], r0["straight_depth"]) == (True, 0.0)
    assert r1["empty"] is False and r1["straight_depth"] == pytest.approx(straight_depth(crossing), abs=1e-6)
    assert r1["straight_penetrates"] is True


def _row(name, ratio, clearance, sep, depth, success=True, feasible=True, obstacles=1):
    return {"name": name, "obstacles": obstacles, "feasible": feasible, "success": success if feasible else None,
            "length_ratio": ratio, "clearance": clearance, "separation": sep, "straight_penetrates": depth > 0,
            "straight_depth": depth, "empty": obstacles == 0, "pos_cost": 1.0, "time_ms": 1.0}


def test_summarize_new_keys():
    rows = [_row("a", 1.0, 0.10, 5e3, 0.5), _row("b", 1.1, 0.20, 2e2, 0.3), _row("c", 1.2, 0.30, 1e4, 0.01),
            _row("d", 1.3, 0.40, None, 0.0, obstacles=0), _row("e", 2.0, -0.05, 50.0, 0.9, success=False),
            _row("f", None, None, None, 0.0, feasible=False)]
    rows[4]["length_ratio"] = None      # a failure has no ratio in the success set anyway
    rows[3]["clearance"] = "inf"        # empty scene: no rim, excluded like min_clearance does
    sm = summarize(rows)
    ratios = [1.0, 1.1, 1.2, 1.3]       # the successful rows a-d
    assert sm["p90_length_ratio"] == pytest.approx(1.2 + 0.7 * 0.1)           # index 0.9 * 3 = 2.7
    assert sm["p90_length_ratio"] == pytest.approx(float(np.quantile(ratios, 0.9)))
    assert sm["p10_clearance"] == pytest.approx(float(np.quantile([0.1, 0.2, 0.3, -0.05], 0.1)))
    assert sm["p10_clearance"] == pytest.approx(-0.05 + 0.3 * 0.15)
    assert sm["crossing_deep_scenes"] == 3                  # a, b, e (c is only 1 % deep; f infeasible)
    assert sm["crossing_deep_sep_ge_1e3"] == 1              # a
    assert sm["min_crossing_deep_separation"] == 50.0       # e
    assert sm["crossing_scenes"] == 4 and sm["min_crossing_separation"] == 50.0   # old keys unchanged
    assert sm["empty_scenes"] == 1
    none = summarize([_row("x", None, None, None, 0.0, feasible=False)])
    assert none["p90_length_ratio"] is None and none["p10_clearance"] is None
    assert none["crossing_deep_scenes"] == 0 and none["min_crossing_deep_separation"] is None
    legacy = [{k: v for k, v in r.items() if k not in ("straight_depth", "empty")} for r in rows]
    assert summarize(legacy)["crossing_deep_scenes"] == 0 and summarize(legacy)["empty_scenes"] == 1
