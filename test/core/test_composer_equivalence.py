"""The fast inference paths agree with the model they replace (issue 5: speed may not change results).

* ``fastfield.compose_lie_np`` (blocked numpy Composer) == ``model.compose_lie`` (torch) == a
  straightforward reference written here from the equations (explicit R B R^T per slot), to 1e-9
  relative, on random slot parameters and on real networks' parameters;
* ``fastfield.NumpyParams`` == ``MetricNet.slot_params`` / ``gate_mask``;
* the planner's fast ``metric_field`` and exact path cost == the torch model's;
* ``fastrefine.PathObjective`` gradient == finite differences == torch autograd of the same objective.
"""
import math

import numpy as np
import pytest
import torch

from metric_planner_ros.core import MetricPlanner, Scene
from metric_planner_ros.core.cost import path_cost, polyline_cost
from metric_planner_ros.core.fastfield import NumpyParams, SlotTables, compose_lie_np, compose_tables, lattice_tiles
from metric_planner_ros.core.fastrefine import PathObjective, refine_path
from metric_planner_ros.core.lie import GENERATORS, expsym
from metric_planner_ros.core.model import MetricNet, ModelConfig, compose_lie

REL = 1e-9


def reference_compose(params, keypoints, radii, goal, points, gate_mask=None):
    """H(s) = sum_k sum_i g a sgn K_i(s) R(v) B_{i%3} R(v)^T, one slot at a time, 2x2 matrices."""
    P = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
    kp, rad = np.asarray(keypoints, float), np.asarray(radii, float)
    g, s = np.asarray(goal, float), np.asarray(points, float)
    K, S = P["gate"].shape
    gates = P["gate"] * (1.0 if gate_mask is None else np.asarray(gate_mask, float))
    H = np.zeros((len(s), 2, 2))

    def unit(v):
        return v / np.sqrt((v * v).sum(-1, keepdims=True) + 1e-18)

    to_goal = unit(g[None] - s)
    for k in range(K):
        normal = unit(s - kp[k][None])
        tangent = np.stack([-normal[:, 1], normal[:, 0]], -1)
        for i in range(S):
            w = P["w_dir"][k, i]
            v = unit(w[0] * to_goal + w[1] * normal + w[2] * tangent)
            th = P["dtheta"][k, i]
            v = np.stack([math.cos(th) * v[:, 0] - math.sin(th) * v[:, 1],
                          math.sin(th) * v[:, 0] + math.cos(th) * v[:, 1]], -1)
            R = np.stack([np.stack([v[:, 0], -v[:, 1]], -1), np.stack([v[:, 1], v[:, 0]], -1)], -2)  # x-axis -> v
            a, b, c = GENERATORS[i % 3]
            B = np.array([[a, b], [b, c]])
            # R B R^T; for B_iso that is I for every rotation (also where the blend v vanishes,
            # as at the goal itself; there the aniso/shear terms vanish with v, like compose_lie's)
            rot = np.broadcast_to(B, R.shape) if i % 3 == 0 else R @ B @ np.transpose(R, (0, 2, 1))
            r_goal = P["range"][k, i] * P["ds"][k, i]
            r_obs = r_goal if k == K - 1 else rad[k] * P["ds"][k, i]
            rate, half_p = P["sigma"][k, i] * P["decay"][k, i], 0.5 * P["p"][k, i]
            d2g = ((s - g[None]) ** 2).sum(-1)
            d2k = ((s - kp[k][None]) ** 2).sum(-1)
            kern = (P["w_ker"][k, i, 0] * np.exp(-rate * ((d2g + 1e-12) / r_goal ** 2) ** half_p)
                    + P["w_ker"][k, i, 1] * np.exp(-rate * ((d2k + 1e-12) / r_obs ** 2) ** half_p))
            H += (gates[k, i] * P["amplitude"][k, i] * P["sign"][k, i] * kern)[:, None, None] * rot
    return np.stack([H[:, 0, 0], 0.5 * (H[:, 0, 1] + H[:, 1, 0]), H[:, 1, 1]], -1)


def random_params(rng, K, S=9, masked_dirs=0):
    w_dir = rng.normal(size=(K, S, 3))
    if masked_dirs:
        w_dir[..., 3 - masked_dirs:] = -np.inf
    w_dir = np.exp(w_dir - w_dir.max(-1, keepdims=True))
    w_dir /= w_dir.sum(-1, keepdims=True)
    w_ker = rng.random((K, S, 2))
    w_ker /= w_ker.sum(-1, keepdims=True)
    p = {"amplitude": rng.uniform(0.01, 3.0, (K, S)), "decay": rng.uniform(0.01, 3.0, (K, S)),
         "range": rng.uniform(0.05, 2.0, (K, S)), "gate": rng.random((K, S)), "sign": rng.uniform(-1, 1, (K, S)),
         "w_dir": w_dir, "w_ker": w_ker, "p": rng.uniform(0.5, 5.0, (K, S)), "sigma": rng.uniform(0.1, 10.0, (K, S)),
         "dtheta": rng.uniform(-math.pi / 6, math.pi / 6, (K, S)), "ds": rng.uniform(0.5, 2.0, (K, S))}
    return {k: torch.as_tensor(v) for k, v in p.items()}


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-300))


def torch_compose(params, kp, radii, goal, pts, mask=None):
    with torch.no_grad():
        return compose_lie(params, torch.as_tensor(kp), torch.as_tensor(radii), torch.as_tensor(goal),
                           torch.as_tensor(pts), None if mask is None else torch.as_tensor(mask)).numpy()


@pytest.mark.parametrize("K,masked,use_mask", [(1, 0, False), (2, 1, False), (4, 0, True), (7, 2, False)])
def test_fast_composer_matches_compose_lie_and_reference_on_random_inputs(K, masked, use_mask):
    rng = np.random.default_rng(10 * K + masked)
    params = random_params(rng, K, masked_dirs=masked)
    kp = rng.uniform(-1, 1, (K, 2))
    radii = np.concatenate([rng.uniform(0.1, 0.5, K - 1), [1.0]])
    goal = kp[-1]
    pts = rng.uniform(-2, 2, (2500, 2))
    mask = (rng.random((K, 9)) > 0.3).astype(float) if use_mask else None
    ref = reference_compose(params, kp, radii, goal, pts, mask)
    cur = torch_compose(params, kp, radii, goal, pts, mask)
    fast = compose_lie_np(params, kp, radii, goal, pts, None if mask is None else torch.as_tensor(mask))
    assert rel_err(cur, ref) < REL        # the reference reads the equations like compose_lie does
    assert rel_err(fast, cur) < REL       # the fast path gives compose_lie's output
    assert rel_err(fast, ref) < REL


def test_fast_composer_blocks_and_threads_do_not_change_the_result():
    rng = np.random.default_rng(3)
    params = random_params(rng, 5)
    kp = rng.uniform(-1, 1, (5, 2))
    radii = np.concatenate([rng.uniform(0.1, 0.5, 4), [1.0]])
    pts = rng.uniform(-1.5, 1.5, (9000, 2))
    tab = SlotTables(params, kp, radii, kp[-1])
    one = compose_tables(tab, pts, np.float64, block=9000, threads=1)
    for block, threads in ((64, 1), (1000, 2), (777, 2)):
        assert rel_err(compose_tables(tab, pts, np.float64, block=block, threads=threads), one) < 1e-13
    f32 = compose_tables(tab, pts, np.float32)
    assert f32.dtype == np.float32 and rel_err(f32, one) < 1e-5


@pytest.mark.parametrize("cutoff", [1e-9, 1e-4])
def test_kernel_cutoff_stays_within_its_stated_bound(cutoff):
    rng = np.random.default_rng(11)
    K = 6
    params = random_params(rng, K)
    params["decay"] = torch.as_tensor(rng.uniform(1.0, 3.0, (K, 9)))     # kernels that decay within the map
    params["range"] = torch.as_tensor(rng.uniform(0.05, 0.3, (K, 9)))
    kp = rng.uniform(-1, 1, (K, 2))
    radii = np.concatenate([rng.uniform(0.05, 0.2, K - 1), [1.0]])
    tab = SlotTables(params, kp, radii, kp[-1])
    m = 81
    xs = np.linspace(-1.5, 1.5, m)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    exact = compose_tables(tab, pts, np.float64, threads=1)
    perm, ranges = lattice_tiles(m, 16)
    assert np.array_equal(np.sort(perm), np.arange(m * m)) and ranges[-1][1] == m * m
    cut = np.empty_like(exact)
    cut[perm] = compose_tables(tab, pts[perm], np.float64, ranges=ranges, cutoff=cutoff)
    assert np.max(np.abs(cut - exact)) <= 18 * K * cutoff
    if cutoff >= 1e-4:
        assert np.any(cut != exact)          # something was skipped


def test_fast_composer_on_network_parameters_including_points_on_keypoints():
    torch.manual_seed(1)
    model = MetricNet(ModelConfig()).double()
    obs = torch.tensor([[0.0, 0.0, 0.3], [0.5, -0.4, 0.2], [-0.6, 0.6, 0.35]], dtype=torch.float64)
    goal = torch.tensor([1.0, 1.0], dtype=torch.float64)
    with torch.no_grad():
        params = model.slot_params(obs, goal)
    kp = torch.cat([obs[:, :2], goal[None]]).numpy()
    radii = np.concatenate([obs[:, 2].numpy(), [1.0]])
    xs = np.linspace(-1.5, 1.5, 61)   # includes (0, 0): a lattice point exactly on a keypoint
    gx, gy = np.meshgrid(xs, xs)
    pts = np.concatenate([np.stack([gx.ravel(), gy.ravel()], -1), kp])   # and exactly on every keypoint
    cur = torch_compose(params, kp, radii, goal.numpy(), pts)
    fast = compose_lie_np(params, kp, radii, goal.numpy(), pts)
    assert rel_err(fast, cur) < REL
    assert rel_err(cur, reference_compose(params, kp, radii, goal.numpy(), pts)) < REL


def test_composer_cost_is_linear_in_keypoints_by_construction():
    # every keypoint contributes an independent term: H(K1 + K2) = H(K1) + H(K2)
    rng = np.random.default_rng(5)
    params = random_params(rng, 6)
    kp = rng.uniform(-1, 1, (6, 2))
    radii = np.concatenate([rng.uniform(0.1, 0.5, 5), [1.0]])
    pts = rng.uniform(-1.5, 1.5, (500, 2))
    whole = compose_lie_np(params, kp, radii, kp[-1], pts)

    def part(rows):   # a subset of obstacle rows plus the goal keypoint (always the last row)
        rows = list(rows) + [5]
        return compose_lie_np({k: v[rows] for k, v in params.items()}, kp[rows], radii[rows], kp[-1], pts)
    assert rel_err(part([0, 1, 2]) + part([3, 4]) - part([]), whole) < 1e-12


@pytest.mark.parametrize("cfg,stage", [(ModelConfig(), 3), (ModelConfig(frame_heads=False), 2),
                                       (ModelConfig(gating="topk"), 1)])
def test_numpy_slot_params_match_torch(cfg, stage):
    torch.manual_seed(7)
    model = MetricNet(cfg).double()
    for p in model.parameters():
        p.data.normal_(0, 0.5)
    model.set_stage(stage)
    npp = NumpyParams(model)
    assert npp.check(model)
    obs = np.array([[0.2, -0.1, 0.3], [-0.5, 0.4, 0.25]])
    goal = np.array([0.9, 1.1])
    with torch.no_grad():
        tp = model.slot_params(torch.as_tensor(obs), torch.as_tensor(goal))
        tmask = model.gate_mask(tp)
    nparams, nmask = npp(obs, goal)
    for k, v in nparams.items():
        np.testing.assert_allclose(v, tp[k].numpy(), rtol=1e-12, atol=1e-12)
    assert (tmask is None and nmask is None) or np.array_equal(tmask.numpy(), nmask)


def test_numpy_slot_params_refuse_a_model_they_do_not_mirror():
    torch.manual_seed(0)
    model = MetricNet(ModelConfig()).double()
    npp = NumpyParams(model)
    with torch.no_grad():
        model.router.heads["sign"].bias.add_(1.0)    # the torch model changed after the mirror was built
    assert not npp.check(model)


@pytest.fixture(scope="module")
def planners():
    fast = MetricPlanner.load(grid_size=41)
    assert fast._fast and fast._np_params is not None
    return fast


SCENE = Scene(name="eq", obstacles=np.array([[0.0, 0.0, 0.3], [0.6, -0.5, 0.25]]))


def test_planner_metric_field_matches_the_torch_model(planners):
    xs = np.linspace(-1.5, 1.5, 37)
    G = planners.metric_field(SCENE, xs, xs)
    gx, gy = np.meshgrid(xs, xs)
    pts = torch.as_tensor(np.stack([gx.ravel(), gy.ravel()], -1))
    with torch.no_grad():
        ref = planners.metric_fn(SCENE)(pts).numpy().reshape(G.shape)
    assert rel_err(G, ref) < REL


def test_planner_exact_cost_matches_core_path_cost(planners):
    r = planners.plan(SCENE)
    assert r.success
    with torch.no_grad():
        ref = float(path_cost(planners.metric_fn(SCENE), torch.as_tensor(r.path), step=planners.cost_step))
    assert abs(r.cost - ref) <= REL * ref
    assert abs(planners.path_cost(SCENE, r.path) - ref) <= REL * ref


def _objective_case():
    rng = np.random.default_rng(0)
    m, bounds = 41, (-1.5, 1.5, -1.5, 1.5)
    xs = np.linspace(-1.5, 1.5, m)
    gx, gy = np.meshgrid(xs, xs)
    H = np.stack([0.4 * np.sin(2 * gx), 0.3 * np.cos(3 * gy), 0.5 * gx * gy], -1).reshape(-1, 3)
    H += 0.05 * rng.normal(size=H.shape)
    n = 24
    t = np.linspace(0, 1, n)
    path = np.stack([-1 + 2 * t, -1 + 2 * t + 0.3 * np.sin(3 * t)], -1)
    centres, radii = np.array([[0.0, 0.1], [0.5, 0.4]]), np.array([0.3, 0.2])
    return H, m, bounds, path, centres, radii


def test_refinement_gradient_matches_finite_differences_and_autograd():
    H, m, bounds, p, centres, radii = _objective_case()
    obj = PathObjective(H, bounds, m, p[0], p[-1], centres, radii)
    J, g = obj.value_grad(p)
    eps = 1e-6
    fd = np.zeros_like(p)
    for i in range(1, len(p) - 1):
        for k in range(2):
            a, b = p.copy(), p.copy()
            a[i, k] += eps
            b[i, k] -= eps
            fd[i, k] = (obj.value_grad(a)[0] - obj.value_grad(b)[0]) / (2 * eps)
    assert np.max(np.abs(fd[1:-1] - g[1:-1])) < 1e-5 * max(1.0, np.max(np.abs(g)))
    # the same objective through torch autograd (bilinear on the lattice, expsym, penalty)
    ht = torch.as_tensor(H)
    xmin, xmax, ymin, ymax = bounds

    def metric(q):
        fx = ((q[:, 0] - xmin) / (xmax - xmin) * (m - 1)).clamp(0, m - 1 - 1e-9)
        fy = ((q[:, 1] - ymin) / (ymax - ymin) * (m - 1)).clamp(0, m - 1 - 1e-9)
        j0, i0 = fx.floor().long(), fy.floor().long()
        tx, ty = (fx - j0)[:, None], (fy - i0)[:, None]
        f = lambda i, j: ht[i * m + j]
        return expsym((1 - ty) * ((1 - tx) * f(i0, j0) + tx * f(i0, j0 + 1))
                      + ty * ((1 - tx) * f(i0 + 1, j0) + tx * f(i0 + 1, j0 + 1)))

    x = torch.tensor(p, requires_grad=True)
    seg = x[1:] - x[:-1]
    q = torch.cat([x, 0.5 * (x[1:] + x[:-1])])
    d = torch.sqrt(((q[:, None] - torch.as_tensor(centres)[None]) ** 2).sum(-1) + 1e-18) - torch.as_tensor(radii)
    loss = polyline_cost(metric, x, samples=2) + 1e-3 * (seg * seg).sum() + 1e3 * torch.relu(-d).pow(2).sum()
    loss.backward()
    assert abs(float(loss.detach()) - J) < 1e-10 * abs(J)
    assert np.max(np.abs(x.grad.numpy() - g)) < 1e-9 * max(1.0, np.max(np.abs(g)))


def test_refinement_lowers_the_objective_and_keeps_endpoints():
    H, m, bounds, p, centres, radii = _objective_case()
    obj = PathObjective(H, bounds, m, p[0], p[-1], centres, radii)
    out = refine_path(obj, p, 10)
    assert out is not None and np.array_equal(out[0], p[0]) and np.array_equal(out[-1], p[-1])
    assert obj.value_grad(out)[0] < obj.value_grad(p)[0]
