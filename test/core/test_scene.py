import math

import numpy as np
import pytest
import yaml

from metric_planner_ros.core.world.scene import (Scene, SceneError, default_scene, load_scene, load_suite, save_scene,
                                           save_suite)

GOOD = {"name": "t", "bounds": [-1.5, 1.5, -1.5, 1.5], "start": [-1.0, -1.0], "goal": [1.0, 1.0],
        "obstacles": [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]}


def codes(d):
    with pytest.raises(SceneError) as e:
        Scene.from_dict(d)
    return {(p.field, p.code) for p in e.value.problems}, str(e.value)


def test_roundtrip_yaml(tmp_path):
    s = Scene.from_dict(GOOD)
    save_scene(s, tmp_path / "s.yaml")
    text = (tmp_path / "s.yaml").read_text()
    assert yaml.safe_load(text) == GOOD
    back = load_scene(tmp_path / "s.yaml")
    assert back.to_dict() == GOOD


def test_suite_roundtrip(tmp_path):
    scenes = [Scene.from_dict(GOOD), Scene.from_dict(dict(GOOD, name="empty", obstacles=[]))]
    save_suite(scenes, tmp_path / "suite.yaml", header="made by a test")
    assert (tmp_path / "suite.yaml").read_text().startswith("# made by a test")
    back = load_suite(tmp_path / "suite.yaml")
    assert [b.to_dict() for b in back] == [s.to_dict() for s in scenes]
    assert back[1].obstacles.shape == (0, 3)


@pytest.mark.parametrize("change, field, code", [
    ({"start": [math.nan, 0.0]}, "start", "NON_FINITE"),
    ({"goal": [0.0, math.inf]}, "goal", "NON_FINITE"),
    ({"obstacles": [[0.0, 0.0, 0.0]]}, "obstacles[0]", "BAD_RADIUS"),
    ({"obstacles": [[0.0, 0.0, 0.3], [0.2, 0.1, -1.0]]}, "obstacles[1]", "BAD_RADIUS"),
    ({"obstacles": [[0.0, math.nan, 0.3]]}, "obstacles[0]", "NON_FINITE"),
    ({"bounds": [1.5, -1.5, -1.5, 1.5]}, "bounds", "BAD_BOUNDS"),
    ({"bounds": [-1.5, 1.5, math.nan, 1.5]}, "bounds", "NON_FINITE"),
    ({"start": [-2.0, 0.0]}, "start", "START_OUTSIDE_MAP"),
    ({"goal": [0.0, 9.0]}, "goal", "GOAL_OUTSIDE_MAP"),
    ({"colour": "red"}, "colour", "UNKNOWN_KEY"),
    ({"start": "here"}, "start", "BAD_TYPE"),
])
def test_each_validation_error_names_its_field(change, field, code):
    found, text = codes(dict(GOOD, **change))
    assert (field, code) in found
    assert field in text


def test_all_problems_reported_at_once():
    found, _ = codes(dict(GOOD, start=[9.0, 9.0], goal=[math.nan, 0.0], obstacles=[[0, 0, -1]], extra=1))
    assert {c for _, c in found} == {"START_OUTSIDE_MAP", "NON_FINITE", "BAD_RADIUS", "UNKNOWN_KEY"}


def test_missing_start_reported():
    d = dict(GOOD)
    del d["start"]
    found, _ = codes(d)
    assert ("start", "MISSING_KEY") in found


def test_occupancy_is_distinct_and_respects_robot_radius():
    s = Scene.from_dict(dict(GOOD, start=[0.1, 0.0]))          # start inside disc 0
    assert [p.code for p in s.occupancy_problems()] == ["START_OCCUPIED"]
    g = Scene.from_dict(dict(GOOD, goal=[0.5, 0.75]))          # goal inside disc 1
    assert [p.code for p in g.occupancy_problems()] == ["GOAL_OCCUPIED"]
    near = Scene.from_dict(dict(GOOD, goal=[0.5, 0.85]))       # 0.05 outside disc 1
    assert near.occupancy_problems() == []
    assert [p.code for p in near.occupancy_problems(robot_radius=0.1)] == ["GOAL_OCCUPIED"]


def test_scene_is_immutable_and_copies_input():
    obs = np.array([[0.0, 0.0, 0.3]])
    s = Scene(obstacles=obs)
    obs[0, 2] = 5.0
    assert s.obstacles[0, 2] == 0.3
    with pytest.raises(ValueError):
        s.obstacles[0, 0] = 1.0


def test_default_scene_is_the_paper_training_scene():
    s = default_scene()
    assert s.to_dict() == dict(GOOD, name="train")


def test_bad_file_is_a_scene_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: [unclosed")
    with pytest.raises(SceneError, match="bad.yaml"):
        load_scene(p)
    with pytest.raises(SceneError, match="not_there"):
        load_scene(tmp_path / "not_there.yaml")
