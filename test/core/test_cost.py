import math

import torch

from metric_planner_ros.core.metric.cost import path_cost, polyline_cost
from metric_planner_ros.core.metric.lie import expsym


def const_metric(a, b, c):
    g = expsym(torch.tensor([a, b, c], dtype=torch.float64))
    return lambda p: g.expand(p.shape[0], 2, 2)


def bump_metric(p):
    # conformal metric exp(2 exp(-|p|^2/0.1)) I: expensive near the origin
    h = 2.0 * torch.exp(-(p * p).sum(-1) / 0.1)
    return expsym(torch.stack([h, torch.zeros_like(h), h], -1))


def test_constant_metric_cost_is_exact_for_any_sampling():
    metric = const_metric(0.4, 0.3, -0.2)
    g = metric(torch.zeros(1, 2))[0]
    path = torch.tensor([[-1.0, -1.0], [0.2, 0.1], [1.0, 1.0]], dtype=torch.float64)
    exact = sum(math.sqrt(float(d @ g @ d)) for d in path[1:] - path[:-1])
    for step in (1.0, 0.1, 0.003):
        assert abs(float(path_cost(metric, path, step=step)) - exact) < 1e-12
    for samples in (1, 4):
        assert abs(float(polyline_cost(metric, path, samples=samples)) - exact) < 1e-12


def test_identity_metric_cost_is_euclidean_length():
    path = torch.tensor([[0.0, 0.0], [3.0, 4.0]], dtype=torch.float64)
    assert abs(float(path_cost(const_metric(0, 0, 0), path)) - 5.0) < 1e-12


def test_cost_converges_with_sampling_density():
    path = torch.tensor([[-1.0, -0.05], [1.0, 0.05]], dtype=torch.float64)
    steps = [0.2, 0.1, 0.05, 0.025, 0.0125]
    vals = [float(path_cost(bump_metric, path, step=s)) for s in steps]
    diffs = [abs(a - b) for a, b in zip(vals, vals[1:])]
    assert all(d2 < d1 for d1, d2 in zip(diffs, diffs[1:]))
    assert diffs[-1] < 1e-4
    # midpoint rule is second order: halving the step cuts the difference ~4x
    assert diffs[-2] / diffs[-1] > 3.0
    assert vals[-1] > 2.0 + 0.5   # the bump really costs something


def test_batched_polyline_cost_matches_single_and_is_differentiable():
    paths = torch.randn(5, 11, 2, dtype=torch.float64, requires_grad=True)
    batch = polyline_cost(bump_metric, paths, samples=3)
    single = torch.stack([polyline_cost(bump_metric, p, samples=3) for p in paths])
    assert torch.allclose(batch, single, rtol=1e-12)
    batch.sum().backward()
    assert torch.isfinite(paths.grad).all() and paths.grad.abs().sum() > 0


def test_path_cost_gradient_pushes_path_away_from_expensive_region():
    path = torch.tensor([[-1.0, 0.0], [0.0, 0.05], [1.0, 0.0]], dtype=torch.float64, requires_grad=True)
    path_cost(bump_metric, path, step=0.01).backward()
    assert path.grad[1, 1] < 0   # moving the middle point up (away from the bump) lowers the cost
