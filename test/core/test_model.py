import math

import pytest
import torch

from metric_planner_ros.core.metric.lie import spd_eig
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig, Router

OBS = torch.tensor([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3], [-0.6, 0.4, 0.2]], dtype=torch.float64)
GOAL = torch.tensor([1.0, 1.0], dtype=torch.float64)


def grid(n=25):
    xs = torch.linspace(-1.5, 1.5, n, dtype=torch.float64)
    x, y = torch.meshgrid(xs, xs, indexing="xy")
    return torch.stack([x.ravel(), y.ravel()], -1)


def model(seed=0, **cfg):
    torch.manual_seed(seed)
    return MetricNet(ModelConfig(**cfg)).double()


def test_metric_is_spd_finite_and_batched():
    m = model()
    g = m.metric(OBS, GOAL, grid())
    assert g.shape == (625, 2, 2)
    assert torch.isfinite(g).all()
    assert torch.equal(g[:, 0, 1], g[:, 1, 0])
    lmin, _, _ = spd_eig(g)
    assert (lmin > 0).all()


def test_permutation_of_obstacles_does_not_change_g():
    m = model(1)
    p = grid()
    g1 = m.metric(OBS, GOAL, p)
    g2 = m.metric(OBS[[2, 0, 1]], GOAL, p)
    assert torch.allclose(g1, g2, rtol=1e-12, atol=0)


def test_any_number_of_obstacles_including_zero():
    m = model(2)
    p = grid(9)
    for n in (0, 1, 3, 12):
        obs = torch.rand(n, 3, dtype=torch.float64) * torch.tensor([2.0, 2.0, 0.3], dtype=torch.float64) \
            - torch.tensor([1.0, 1.0, -0.05], dtype=torch.float64)
        g = m.metric(obs, GOAL, p)
        assert g.shape == (81, 2, 2) and torch.isfinite(g).all()


def test_each_keypoint_yields_full_slot_parameter_set():
    m = model()
    params = m.slot_params(OBS, GOAL)
    for name in ("amplitude", "decay", "range", "gate", "sign", "p", "sigma", "dtheta", "ds"):
        assert params[name].shape == (4, 9), name
    assert params["w_dir"].shape == (4, 9, 3)
    assert params["w_ker"].shape == (4, 9, 2)
    assert params["frame"].shape == (4, 4)
    assert len(Router.HEADS) == 11


def test_router_output_ranges_hold_for_extreme_weights():
    m = model(3)
    with torch.no_grad():
        for p in m.router.parameters():
            p.mul_(200.0)
    params = m.slot_params(OBS * 10, GOAL)
    eps = m.cfg.eps
    for name in ("amplitude", "decay", "range"):
        assert (params[name] >= eps).all()
    assert ((params["gate"] >= 0) & (params["gate"] <= 1)).all()
    assert ((params["sign"] >= -1) & (params["sign"] <= 1)).all()
    assert ((params["p"] >= 0.5) & (params["p"] <= 5.0)).all()
    assert ((params["sigma"] >= 0.1) & (params["sigma"] <= 10.0)).all()
    assert (params["dtheta"].abs() <= math.pi / 6 + 1e-12).all()
    assert ((params["ds"] >= 0.5 - 1e-12) & (params["ds"] <= 2.0 + 1e-12)).all()
    assert torch.allclose(params["w_dir"].sum(-1), torch.ones(4, 9, dtype=torch.float64))
    assert torch.allclose(params["w_ker"].sum(-1), torch.ones(4, 9, dtype=torch.float64))
    assert torch.isfinite(m.metric(OBS * 10, GOAL, grid(7))).all()


def test_curriculum_stages_unlock_direction_bases():
    m = model()
    m.set_stage(1)
    w = m.slot_params(OBS, GOAL)["w_dir"]
    assert torch.all(w[..., 1:] == 0) and torch.allclose(w[..., 0], torch.ones_like(w[..., 0]))
    m.set_stage(2)
    w = m.slot_params(OBS, GOAL)["w_dir"]
    assert torch.all(w[..., 2] == 0) and torch.all(w[..., 1] > 0)
    m.set_stage(3)
    assert torch.all(m.slot_params(OBS, GOAL)["w_dir"] > 0)
    with pytest.raises(ValueError):
        m.set_stage(4)


def test_frame_ablation_freezes_offsets():
    m = model(frame_heads=False)
    params = m.slot_params(OBS, GOAL)
    assert torch.all(params["dtheta"] == 0) and torch.all(params["ds"] == 1)


def test_topk_gating_keeps_exactly_k_slots():
    m = model(gating="topk", top_k=6)
    params = m.slot_params(OBS, GOAL)
    mask = m.gate_mask(params)
    assert mask.shape == (4, 9)
    assert torch.all(mask.sum(1) == 6)
    dense = model()
    assert dense.gate_mask(dense.slot_params(OBS, GOAL)) is None


def test_gradients_reach_every_parameter_group():
    m = model(4)
    g = m.metric(OBS, GOAL, grid(11))
    g.log().nan_to_num().sum().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert any(p.grad.abs().sum() > 0 for n, p in m.named_parameters() if n.startswith("encoder.ref_head"))
    assert any(p.grad.abs().sum() > 0 for n, p in m.named_parameters() if n.startswith("router.heads.dtheta"))


def test_far_from_everything_field_decays_toward_goal_kernel_only():
    # obstacle kernels decay with distance: adding an obstacle far away changes G little far from it
    m = model(5)
    p = torch.tensor([[-1.4, -1.4]], dtype=torch.float64)
    base = m.metric(OBS[:0], GOAL, p)
    with_far = m.metric(torch.tensor([[1.2, -1.2, 0.05]], dtype=torch.float64), GOAL, p)
    near = m.metric(torch.tensor([[-1.3, -1.4, 0.05]], dtype=torch.float64), GOAL, p)
    assert (with_far - base).abs().max() < (near - base).abs().max()
