"""Equivariance of the invariant model (issue 10): rotate, translate or uniformly scale a whole scene and
the field transforms with it, H(T s) = R H(s) Rᵀ for rigid T and H(λ s) = H(s) for scaling (so the same
holds for G = exp(H)), on random scenes drawn by hypothesis. Also: the local features are invariant and
the paper's model (absolute features) is not, so these tests can fail."""
import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from metric_planner_ros.core import MetricPlanner
from metric_planner_ros.core.metric.features import keypoint_features, neighbour_sums
from metric_planner_ros.core.metric.field import MetricField
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig

INVARIANT = ModelConfig(features="local", goal="local", amplitude="exp", h_max=40.0)


def network(cfg: ModelConfig, seed: int = 3) -> MetricNet:
    torch.manual_seed(seed)
    model = MetricNet(cfg).double().eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model


MODELS = {"random invariant network": network(INVARIANT)}
_shipped = MetricPlanner.load().model
if _shipped.cfg.features == "local" and _shipped.cfg.goal == "local":
    MODELS["shipped model"] = _shipped


def field_h(model, obs, goal, pts) -> np.ndarray:
    with torch.no_grad():
        return model.lie_field(torch.as_tensor(obs), torch.as_tensor(goal), torch.as_tensor(pts)).numpy()


def sym(h):
    return np.stack([np.stack([h[:, 0], h[:, 1]], -1), np.stack([h[:, 1], h[:, 2]], -1)], -2)


scenes = st.fixed_dictionaries({
    "obs": st.lists(st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0.05, 0.5)),
                    min_size=0, max_size=7),
    "goal": st.tuples(st.floats(-1.3, 1.3), st.floats(-1.3, 1.3)),
    "angle": st.floats(-math.pi, math.pi),
    "shift": st.tuples(st.floats(-30, 30), st.floats(-30, 30)),
    "scale": st.floats(0.1, 10.0),
    "seed": st.integers(0, 2 ** 31 - 1),
})


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=scenes)
def test_field_rotates_translates_and_scales_with_the_scene(name, case):
    model = MODELS[name]
    obs = np.array(case["obs"], float).reshape(-1, 3)
    goal = np.array(case["goal"], float)
    pts = np.random.default_rng(case["seed"]).uniform(-1.5, 1.5, (64, 2))
    pts = np.concatenate([pts, obs[:, :2] + obs[:, 2:] * 1.02])       # and just outside each rim
    c, s = math.cos(case["angle"]), math.sin(case["angle"])
    R = np.array([[c, -s], [s, c]])
    t = np.array(case["shift"])
    h0 = field_h(model, obs, goal, pts)
    # exact up to rounding and the kernels' regulariser (d² + 1e-12 m²), which is not scale-free: for discs
    # of 5 mm and more it moves H by less than 1e-6 of its size
    tol = 1e-6 * max(1.0, float(np.max(np.abs(h0))))
    # rigid motion: discs, goal and query points move; H turns with R
    moved = np.column_stack([obs[:, :2] @ R.T + t, obs[:, 2]])
    h1 = field_h(model, moved, goal @ R.T + t, pts @ R.T + t)
    assert np.max(np.abs(sym(h1) - R @ sym(h0) @ R.T)) <= tol
    # uniform scaling about the origin: H is unchanged
    lam = case["scale"]
    h2 = field_h(model, obs * lam, goal * lam, pts * lam)
    assert np.max(np.abs(h2 - h0)) <= tol


@settings(max_examples=30, deadline=None)
@given(case=scenes)
def test_local_features_are_invariant_and_do_not_see_the_goal(case):
    obs = np.array(case["obs"], float).reshape(-1, 3)
    f0 = keypoint_features(obs, case["goal"], "local")
    c, s = math.cos(case["angle"]), math.sin(case["angle"])
    R = np.array([[c, -s], [s, c]])
    moved = np.column_stack([(obs[:, :2] @ R.T + case["shift"]) * case["scale"], obs[:, 2] * case["scale"]])
    f1 = keypoint_features(moved, (-5.0, 7.0), "local")                # and another goal
    assert np.allclose(f0, f1, rtol=1e-9, atol=1e-9)


def test_the_paper_features_are_not_invariant():
    obs = np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]])
    a = keypoint_features(obs, (1.0, 1.0), "absolute")
    b = keypoint_features(obs + [1.0, 0.0, 0.0], (2.0, 1.0), "absolute")
    assert not np.allclose(a, b)
    model = network(ModelConfig())                     # the paper's model: a translated scene changes H
    pts = np.random.default_rng(0).uniform(-1, 1, (32, 2))
    shift = np.array([1.0, 0.0])
    h0 = field_h(model, obs, np.array([1.0, 1.0]), pts)
    h1 = field_h(model, obs + [1.0, 0.0, 0.0], np.array([2.0, 1.0]), pts + shift)
    assert np.max(np.abs(h1 - h0)) > 1e-6


def _scene(kind, rng):
    n = 700
    if kind == "spread":           # radii over a factor 20
        return np.column_stack([rng.uniform(-20, 20, (n, 2)), rng.uniform(0.05, 1.0, n)])
    if kind == "wall cover":       # a map's cover: many small discs in rows, a few large ones, far from the origin
        x = np.repeat(np.arange(35) * 0.06, 20) + 5000.0
        y = np.tile(np.arange(20) * 0.5, 35) - 300.0
        r = np.where(rng.random(n) < 0.02, 0.5, rng.uniform(0.02, 0.06, n))
        return np.column_stack([x, y, r])
    if kind == "stacked":          # every centre the same: one bin, every pair overlapping
        return np.column_stack([np.zeros((n, 2)), rng.uniform(0.1, 0.3, n)])
    x = rng.uniform(0, 20, n) + np.where(np.arange(n) < n // 2, 0.0, 1e5)   # two clusters 100 km apart: the bins
    return np.column_stack([x, rng.uniform(0, 1.0, n), rng.uniform(0.05, 0.3, n)])  # capped at 4096 a side


@pytest.mark.parametrize("kind", ["spread", "wall cover", "stacked", "long"])
def test_neighbour_sums_of_many_discs_equal_all_pairs(monkeypatch, kind):
    from metric_planner_ros.core.metric import features
    obs = _scene(kind, np.random.default_rng(1))
    binned = neighbour_sums(obs)                        # 700 discs: the binned (compiled) path
    monkeypatch.setattr(features, "_BRUTE_FORCE", 10 ** 6)
    assert np.allclose(binned, neighbour_sums(obs), rtol=1e-12, atol=1e-12)
    assert np.count_nonzero(binned[:, 0]) > 100         # the sums are not trivially zero


def test_an_empty_scene_has_the_euclidean_metric():
    field = MetricField(network(INVARIANT))
    pts = np.random.default_rng(2).uniform(-5, 5, (50, 2))
    G = field.at(np.zeros((0, 3)), np.array([1.0, -2.0]), pts)
    assert np.array_equal(G, np.broadcast_to(np.eye(2), G.shape))


def test_the_local_goal_term_has_a_bounded_reach():
    from metric_planner_ros.core.metric.model import GOAL_REACH
    model = network(INVARIANT)
    obs = torch.tensor([[0.0, 0.0, 0.2], [0.4, -0.3, 0.1]], dtype=torch.float64)
    goal = torch.tensor([3.0, 3.0], dtype=torch.float64)
    reach = GOAL_REACH * 0.15                              # median radius 0.15
    ang = torch.linspace(0, 2 * math.pi, 40, dtype=torch.float64)
    ring = lambda rad: goal + rad * torch.stack([torch.cos(ang), torch.sin(ang)], -1)
    with torch.no_grad():
        params = model.slot_params(obs, goal)
        params["gate"] = params["gate"] * (torch.arange(3) == 2).double()[:, None]   # the goal keypoint alone
        goal_only = lambda pts: model.lie_field(obs, goal, pts, params).numpy()
        assert np.all(goal_only(ring(1.001 * reach)) == 0.0)          # beyond the reach: exactly zero
        assert np.max(np.abs(goal_only(ring(0.5 * reach)))) > 1e-6     # within it: the goal term acts
