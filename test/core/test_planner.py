import math

import numpy as np
import pytest
import torch

from metric_planner_ros.core import MetricPlanner, Scene, default_scene
from metric_planner_ros.core.world.exact import shortest_path_length
from metric_planner_ros.core.world.geometry import polyline_clearance, polyline_length

from core_fields import FieldModel, constant_h

EMPTY = Scene(name="empty", obstacles=np.zeros((0, 3)))
ONE = Scene(name="one", obstacles=np.array([[0.0, 0.0, 0.3]]))


def planner(model, **kw):
    return MetricPlanner(model, **kw)


def test_identity_metric_free_space_gives_straight_line(identity_model):
    r = planner(identity_model).plan(EMPTY)
    assert r.success and r.collision_free and r.reason == ""
    assert np.allclose(r.path[0], [-1, -1]) and np.allclose(r.path[-1], [1, 1])
    assert abs(r.length - 2 * math.sqrt(2)) < 1e-6
    assert abs(r.cost - 2 * math.sqrt(2)) < 1e-6


def test_identity_metric_with_guard_goes_around_close_to_exact(identity_model):
    r = planner(identity_model).plan(ONE)
    exact = shortest_path_length(ONE.start, ONE.goal, ONE.obstacles, ONE.bounds)
    assert r.success and r.clearance > 0
    assert abs(polyline_clearance(r.path, ONE.obstacles) - r.clearance) < 1e-12
    assert r.length / exact < 1.02
    assert r.refined and r.cost <= r.cost_grid


def test_metric_only_never_reports_a_colliding_path_as_free(identity_model):
    # identity metric knows nothing of the disc: the geodesic goes straight through it
    r = planner(identity_model, guard=False).plan(ONE)
    assert not r.collision_free and not r.success
    assert r.reason == "PATH_IN_COLLISION"
    assert r.clearance < 0 and polyline_clearance(r.path, ONE.obstacles) < 0


def test_constant_anisotropic_metric_16_neighbours_beat_8_and_refinement_recovers_geodesic():
    # G = diag(e, 1/e) * ... constant: the geodesic is the straight segment, cost sqrt(dᵀ G d)
    model = FieldModel(constant_h(1.1, 0.4, -1.1))
    g = torch.linalg.matrix_exp(torch.tensor([[1.1, 0.4], [0.4, -1.1]], dtype=torch.float64)).numpy()
    scene = Scene(name="aniso", start=np.array([-1.0, 0.3]), goal=np.array([1.2, -0.4]))
    d = scene.goal - scene.start
    true_cost = math.sqrt(d @ g @ d)
    c8 = planner(model, neighbourhood=8, refine=False).plan(scene).cost
    c16 = planner(model, neighbourhood=16, refine=False).plan(scene).cost
    ref = planner(model).plan(scene)
    assert true_cost < c16 < c8
    assert ref.cost <= c16 and abs(ref.cost - true_cost) / true_cost < 2e-3


def test_high_cost_band_is_avoided_by_the_geodesic():
    # conformal barrier on the vertical strip |x| < 0.2 except a cheap gate at y > 1.0
    def h(p):
        band = torch.sigmoid((0.2 - p[:, 0].abs()) * 60) * torch.sigmoid((1.0 - p[:, 1]) * 60) * 6.0
        return torch.stack([band, torch.zeros_like(band), band], -1)
    scene = Scene(name="band", start=np.array([-1.0, 0.0]), goal=np.array([1.0, 0.0]))
    r = planner(FieldModel(h), guard=False).plan(scene)
    assert r.success
    crossing = r.path[np.argmin(np.abs(r.path[:, 0]))]
    assert crossing[1] > 0.95            # crosses the strip through the gate
    straight = planner(FieldModel(h), guard=False).path_cost(scene, np.array([[-1.0, 0.0], [1.0, 0.0]]))
    assert straight > 3 * r.cost / r.length * 2.0


@pytest.mark.parametrize("kw, reason", [
    (dict(start=[-2.0, 0.0]), "START_OUTSIDE_MAP"),
    (dict(goal=[0.0, 1.6]), "GOAL_OUTSIDE_MAP"),
    (dict(start=[0.1, 0.1]), "START_OCCUPIED"),
    (dict(goal=[0.0, 0.2]), "GOAL_OCCUPIED"),
    (dict(start=[math.nan, 0.0]), "INVALID_INPUT"),
    (dict(goal_tolerance=-1.0), "INVALID_INPUT"),
])
def test_failure_reasons(identity_model, kw, reason):
    r = planner(identity_model).plan(ONE, **kw)
    assert not r.success and not r.collision_free
    assert r.reason == reason and r.message
    assert r.path.shape == (0, 2)


def test_goal_tolerance_relaxes_obstructed_goal(identity_model):
    p = planner(identity_model)
    assert p.plan(ONE, goal=[0.0, 0.25], goal_tolerance=0.02).reason == "GOAL_OCCUPIED"
    r = p.plan(ONE, goal=[0.0, 0.25], goal_tolerance=0.1)
    assert r.success
    assert np.hypot(*(r.goal - [0.0, 0.25])) <= 0.1
    assert np.hypot(*r.goal) > 0.3 and np.allclose(r.path[-1], r.goal)


def test_no_valid_path_when_goal_is_enclosed(identity_model):
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.full(12, 0.15)], -1)
    scene = Scene(name="ring", start=np.array([-1.2, -1.2]), goal=np.array([0.0, 0.0]), obstacles=ring)
    assert math.isinf(shortest_path_length(scene.start, scene.goal, ring, scene.bounds))
    r = planner(identity_model).plan(scene)
    assert r.reason == "NO_VALID_PATH" and not r.success


def test_robot_radius_inflates_discs_for_planning_and_checking(identity_model):
    p = planner(identity_model, robot_radius=0.1)
    r = p.plan(ONE)
    assert r.success
    assert polyline_clearance(r.path, ONE.obstacles) > 0.1
    assert p.plan(ONE, start=[0.35, 0.0]).reason == "START_OCCUPIED"


def test_configure_validates_and_changes_nothing_on_error(identity_model):
    p = planner(identity_model)
    for bad in (dict(grid_size=3), dict(neighbourhood=4), dict(guard="yes"), dict(robot_radius=-1.0),
                dict(robot_radius=math.nan), dict(colour=1)):
        with pytest.raises(ValueError):
            p.configure(**bad)
    assert (p.grid_size, p.neighbourhood, p.guard, p.robot_radius) == (101, 16, True, 0.0)
    p.configure(grid_size=51, neighbourhood=8)
    r = p.plan(ONE)
    assert r.success and p.grid_size == 51


def test_field_is_cached_per_scene(untrained_model):
    p = planner(untrained_model)
    s = default_scene()
    a = p.plan(s)
    b = p.plan(s, start=[-1.2, 0.5])
    assert a.timings["field"] == b.timings["field"]          # same cached preparation
    c = p.plan(s.with_(obstacles=[[0.0, 0.0, 0.2]]))
    assert c.timings["field"] != a.timings["field"]


def test_untrained_model_runs_end_to_end_and_stays_collision_free(untrained_model):
    r = planner(untrained_model).plan(default_scene())
    assert r.success and r.clearance > 0
    assert set(r.timings) == {"field", "graph", "search", "refine", "verify", "total"}
    d = r.to_dict()
    assert {"success", "collision_free", "reason", "cost", "length", "clearance", "time_ms", "path"} <= set(d)


def test_metric_field_shape_and_values_match_network(untrained_model):
    p = planner(untrained_model)
    xs, ys = np.linspace(-1, 1, 7), np.linspace(-1, 1, 5)
    f = p.metric_field(default_scene(), xs, ys)
    assert f.shape == (5, 7, 2, 2) and f.dtype == np.float64
    direct = p.metric_fn(default_scene())(torch.tensor([[xs[3], ys[2]]], dtype=torch.float64))
    assert np.allclose(f[2, 3], direct[0].detach().numpy())
