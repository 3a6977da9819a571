"""RViz's 2D Goal Pose anywhere (issue 10): start (-1, -1) on the default scene, goals on a 7x7 lattice over
the map, each sent as ``goal_pose``. Every published plan is collision-free and within 1.02x the exact
shortest path (core.exact)."""
import math

import numpy as np
import pytest

from metric_planner_ros.core import default_scene
from metric_planner_ros.core.world.exact import shortest_path
from metric_planner_ros.core.world.geometry import polyline_clearance, polyline_length
from metric_planner_ros.ros import conversions as conv
from ros_harness import Harness


@pytest.fixture(scope='module')
def node(ros):
    h = Harness()
    yield h
    h.close()


def lattice_goals(scene):
    out = []
    for gx in np.linspace(-1.3, 1.3, 7):
        for gy in np.linspace(-1.3, 1.3, 7):
            g = np.array([gx, gy])
            if math.dist(g, scene.start) < 0.3 or any(math.dist(g, o[:2]) < o[2] + 0.05 for o in scene.obstacles):
                continue
            out.append(g)
    return out


def test_every_clicked_goal_gets_a_near_shortest_collision_free_plan(node):
    scene = default_scene()
    goals = lattice_goals(scene)
    assert len(goals) >= 40
    ratios = []
    for g in goals:
        msg, diag = node.send_goal(float(g[0]), float(g[1]))
        path = conv.path_from_msg(msg)
        assert diag['reason'] == '' and len(path) >= 2, (g, diag)
        assert np.allclose(path[0], scene.start) and np.allclose(path[-1], g, atol=1e-9)
        assert polyline_clearance(path, scene.obstacles) > 0, g
        ref = shortest_path(scene.start, g, scene.obstacles, scene.bounds)[0]
        ratios.append(polyline_length(path) / ref)
        assert ratios[-1] <= 1.02, f'goal {g.tolist()}: length {polyline_length(path):.4f} vs exact {ref:.4f}'
    assert min(ratios) >= 1.0 - 1e-9          # the exact path is the shortest: a smaller ratio is a bug
