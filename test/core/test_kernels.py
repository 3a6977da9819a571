"""Every compiled kernel computes what its torch reference (or the exact geometry) computes.

* torch ``compose_lie`` == a reference written here slot by slot from the equations (explicit R B Rᵀ);
* the compiled Encoder + Router + Composer == torch ``slot_params`` + ``compose_lie`` on random networks,
  including points exactly on keypoints; the cut-off stays within its bound;
* ``fexp`` == numpy's exp; ``lattice_metric`` == ``lie.bound_sym`` then ``lie.expsym``; the exact path
  cost == ``cost.path_cost``;
* the guard == ``geometry.segments_clearance`` on every edge; edge costs == Simpson's rule from torch's
  ExpSym; Dijkstra == scipy's csgraph on the same graph; the entry node == a brute-force search;
* the smoother's hand-written gradient == torch autograd of ``smoother.path_objective`` == finite
  differences (disc penalty and the maps' distance penalty), and its L-BFGS lowers the objective;
* the passage gates' edge costs == Simpson's rule from torch's ExpSym of the interpolated field;
* the planner on the compiled path == the planner on the torch path.
"""
import math

import numpy as np
import pytest
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from metric_planner_ros.core import MetricPlanner, Scene
from metric_planner_ros.core.metric.composer_kernel import SceneTables, compose_rows, lattice_tiles
from metric_planner_ros.core.metric.cost import path_cost, polyline_cost
from metric_planner_ros.core.metric.expsym_kernel import lattice_metric
from metric_planner_ros.core.metric.fexp import exp_array
from metric_planner_ros.core.metric.field import MetricField
from metric_planner_ros.core.metric.lie import GENERATORS, bound_sym, expsym
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig, compose_lie
from metric_planner_ros.core.metric.router_kernel import CompiledRouter
from metric_planner_ros.core.plan import collision, graph, search, smoother
from metric_planner_ros.core.plan.lattice import OFFSETS_16, Lattice
from metric_planner_ros.core.research.suites import load_named_suite
from metric_planner_ros.core.world.geometry import segments_clearance

REL = 1e-9


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-300))


# ---------------------------------------------------------------------------- the torch reference itself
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
            # R B R^T; for B_iso that is I for every rotation (also where the blend v vanishes)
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


@pytest.mark.parametrize("K,masked,use_mask", [(1, 0, False), (2, 1, False), (4, 0, True), (7, 2, False)])
def test_torch_composer_is_the_equations_slot_by_slot(K, masked, use_mask):
    rng = np.random.default_rng(K)
    params = random_params(rng, K, masked_dirs=masked)
    kp = rng.uniform(-1, 1, (K, 2))
    radii = np.concatenate([rng.uniform(0.05, 0.5, K - 1), [1.0]])
    pts = np.concatenate([rng.uniform(-1.5, 1.5, (300, 2)), kp])     # also exactly on every keypoint
    mask = (rng.random((K, 9)) > 0.3).astype(float) if use_mask else None
    with torch.no_grad():
        got = compose_lie(params, torch.as_tensor(kp), torch.as_tensor(radii), torch.as_tensor(kp[-1]),
                          torch.as_tensor(pts), None if mask is None else torch.as_tensor(mask)).numpy()
    assert rel_err(got, reference_compose(params, kp, radii, kp[-1], pts, mask)) < REL


# ---------------------------------------------------------------------------- compiled field vs torch
def random_network(seed, **cfg):
    torch.manual_seed(seed)
    model = MetricNet(ModelConfig(**cfg)).double()
    with torch.no_grad():
        for p in model.parameters():
            p.normal_(0, 0.5)
    return model.eval()


def torch_h(model, obs, goal, pts, bounded=False):
    o, g, q = torch.as_tensor(obs), torch.as_tensor(goal), torch.as_tensor(pts)
    with torch.no_grad():
        if bounded:
            return model.lie_field(o, g, q).numpy()
        params = model.slot_params(o, g)
        kp = torch.cat([o[:, :2], g[None]])
        radii = torch.cat([o[:, 2], torch.ones(1, dtype=g.dtype)])
        return compose_lie(params, kp, radii, g, q, model.gate_mask(params)).numpy()


def random_scene_arrays(rng, k):
    obs = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(0.1, 0.4, k)]).reshape(-1, 3)
    return obs, rng.uniform(-1, 1, 2)


INVARIANT = {"features": "local", "goal": "local", "amplitude": "exp", "h_max": 40.0}


@pytest.mark.parametrize("cfg,stage", [({}, 3), ({"frame_heads": False}, 3), ({}, 1), ({}, 2), (INVARIANT, 3),
                                       (INVARIANT, 1), ({"features": "local"}, 2), ({"goal": "local"}, 1),
                                       ({"amplitude": "exp"}, 3)])
def test_compiled_encoder_router_composer_equal_torch_on_random_networks(cfg, stage):
    model = random_network(7, **cfg)
    model.set_stage(stage)
    router = CompiledRouter(model)
    assert router.usable
    rng = np.random.default_rng(stage)
    for k in (0, 1, 3, 9):
        obs, goal = random_scene_arrays(rng, k)
        xs = np.linspace(-1.5, 1.5, 41)
        gx, gy = np.meshgrid(xs, xs)
        pts = np.concatenate([np.stack([gx.ravel(), gy.ravel()], -1), obs[:, :2], goal[None]])
        got = compose_rows(router(obs, goal), pts, np.float64).T
        ref = torch_h(model, obs, goal, pts)
        assert rel_err(got, ref) < 1e-12
        if cfg.get("goal") == "local" and k == 0:
            assert np.all(ref == 0.0)       # no obstacles, no length scale: the goal term is off


def test_the_field_refuses_compiled_code_that_no_longer_mirrors_the_model():
    torch.manual_seed(0)
    model = MetricNet(ModelConfig()).double().eval()
    field = MetricField(model)
    assert field.compiled
    router = CompiledRouter(model)
    with torch.no_grad():
        model.router.heads["amplitude"].bias.add_(0.5)     # the torch model changed after the mirror was built
    assert not field._agrees(router)
    topk = MetricField(random_network(1, gating="topk", top_k=6))
    assert not topk.compiled                          # a layout the compiled router does not cover: torch
    with pytest.raises(ValueError, match="jit"):
        topk.set_backend("jit")
    with pytest.raises(ValueError, match="backend"):
        topk.set_backend("gpu")


@pytest.mark.parametrize("cutoff", [1e-9, 1e-4])
def test_cutoff_stays_within_its_stated_bound(cutoff):
    model = random_network(3)
    rng = np.random.default_rng(11)
    obs, goal = random_scene_arrays(rng, 6)
    tab = CompiledRouter(model)(obs, goal)
    m = 81
    xs = np.linspace(-1.5, 1.5, m)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    exact = compose_rows(tab, pts, np.float64)
    perm, ranges = lattice_tiles(m, m, 16)
    assert np.array_equal(np.sort(perm), np.arange(m * m)) and ranges[-1][1] == m * m
    cut = np.empty_like(exact)
    cut[:, perm] = compose_rows(tab, pts[perm], np.float64, ranges=ranges, cutoff=cutoff)
    assert np.max(np.abs(cut - exact)) <= 18 * tab.K * cutoff


@pytest.mark.parametrize("mx, my, tile", [(1, 1, 16), (5, 3, 16), (17, 33, 16), (100, 37, 16), (64, 64, 16),
                                           (129, 257, 8), (31, 2, 4)])
def test_lattice_tiles_are_the_lattices_rectangles_row_by_row(mx, my, tile):
    # the tiles written out with slices: about ``tile`` a side (equal parts, the last ones shorter), row by row
    sides = [-(-m // -(-m // tile)) for m in (mx, my)]
    idx = np.arange(mx * my).reshape(my, mx)
    want = [idx[i:i + sides[1], j:j + sides[0]].ravel() for i in range(0, my, sides[1]) for j in range(0, mx, sides[0])]
    perm, ranges = lattice_tiles(mx, my, tile)
    assert np.array_equal(perm, np.concatenate(want))
    assert [b - a for a, b in ranges] == [len(t) for t in want] and ranges[0][0] == 0
    assert all(a == b for (_, a), (b, _) in zip(ranges, ranges[1:]))


@pytest.mark.parametrize("nx, ny", [(2, 2), (3, 5), (17, 9), (40, 23)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_node_to_half_rows_is_the_half_lattice_gathered_in_tile_order(nx, ny, dtype):
    # the compiled gather equals the numpy interpolation, gathered and transposed, bit for bit
    lat = Lattice((-3.0, 1.0, 2.0, 7.5), nx, ny, OFFSETS_16)
    h = np.random.default_rng(nx * ny).normal(size=(lat.size, 3)).astype(dtype)
    for perm in (lat.tile_order(True, 4)[0], np.arange(lat.mx * lat.my)[::-3]):
        got = lat.node_to_half_rows(h, perm)
        want = lat.node_to_half(h)[perm].T
        assert got.dtype == dtype and got.flags.c_contiguous and np.array_equal(got, want)


def test_composer_is_a_sum_over_keypoints():
    # every keypoint contributes an independent term: H(K1 + K2) = H(K1) + H(K2) (Eq. superposition)
    model = random_network(5)
    rng = np.random.default_rng(5)
    obs, goal = random_scene_arrays(rng, 5)
    tab = CompiledRouter(model)(obs, goal)
    pts = rng.uniform(-1.5, 1.5, (500, 2))

    def part(rows):   # a subset of obstacle rows plus the goal keypoint (always the last row)
        rows = list(rows) + [5]
        sub = SceneTables(tab.wg[rows], tab.wo[rows], tab.hp[rows], tab.cg[rows], tab.co[rows], tab.blend[rows],
                          tab.keypoints[rows], tab.goal, tab.reach)
        return compose_rows(sub, pts, np.float64)
    assert rel_err(part([0, 1, 2]) + part([3, 4]) - part([]), compose_rows(tab, pts, np.float64)) < 1e-12


@pytest.mark.parametrize("dtype,tol", [(np.float64, 4e-16), (np.float32, 2e-7)])
def test_fexp_matches_numpy_exp_and_underflows_to_zero(dtype, tol):
    # relative error: a few ulps, plus ~3e-17 |x| from the range reduction under fast-math
    lo = -700.0 if dtype == np.float64 else -86.0
    hi = 700.0 if dtype == np.float64 else 87.0
    x = np.concatenate([np.linspace(lo, hi, 200001), [0.0, 1e-30, -1e-30, 0.5 * np.log(2.0)]]).astype(dtype)
    out = np.empty_like(x)
    exp_array(x, out)
    ref = np.exp(x.astype(np.float64))
    assert np.max(np.abs(out / ref - 1.0) / (1.0 + np.abs(x.astype(np.float64)) / 8.0)) < tol
    tiny = np.array([-800.0, -1e6, -3e38], dtype=dtype)          # finite inputs only (fast-math kernel)
    o = np.empty_like(tiny)
    exp_array(tiny, o)
    assert np.all(o == 0.0)


def test_lattice_metric_is_bound_sym_then_expsym():
    rng = np.random.default_rng(5)
    h = np.concatenate([rng.normal(size=(2000, 3)) * 6.0, rng.normal(size=(200, 3)) * 1e-5, np.zeros((5, 3))])
    P = len(h)
    perm = rng.permutation(P)
    out = np.empty((P, 3))
    g = [np.empty(P) for _ in range(3)]
    blocks = (np.array([0, 1000]), np.array([1000, P]), np.ones(2, dtype=bool))
    lattice_metric(np.ascontiguousarray(h.T), perm, 20.0, out, *g, *blocks)
    ref = bound_sym(torch.as_tensor(h), 20.0)
    assert np.max(np.abs(out[perm] - ref.numpy())) < 1e-12 * 20
    ref_g = expsym(ref).numpy()
    scale = np.abs(ref_g[:, 0, 0]) + np.abs(ref_g[:, 1, 1])   # the matrix's size (an off-diagonal entry can be ~0)
    for a, b in zip(g, (ref_g[:, 0, 0], ref_g[:, 0, 1], ref_g[:, 1, 1])):
        assert np.max(np.abs(a[perm] - b) / scale) < 1e-10


@pytest.fixture(scope="module")
def planners():
    return MetricPlanner.load(grid_size=41), MetricPlanner.load(grid_size=41, backend="torch")


SCENE = Scene(name="eq", obstacles=np.array([[0.0, 0.0, 0.3], [0.6, -0.5, 0.25]]))


def test_planner_metric_field_matches_the_torch_model(planners):
    compiled, reference = planners
    assert compiled.compiled and not reference.compiled
    xs = np.linspace(-1.5, 1.5, 37)
    G = compiled.metric_field(SCENE, xs, xs)
    assert rel_err(G, reference.metric_field(SCENE, xs, xs)) < REL


def test_planner_exact_cost_matches_torch_path_cost(planners):
    compiled, _ = planners
    r = compiled.plan(SCENE)
    assert r.success
    with torch.no_grad():
        ref = float(path_cost(compiled.metric_fn(SCENE), torch.as_tensor(r.path), step=compiled.cost_step))
    assert abs(r.cost - ref) <= REL * ref
    assert abs(compiled.path_cost(SCENE, r.path) - ref) <= REL * ref


def test_compiled_and_torch_planners_plan_alike(planners):
    compiled, reference = planners
    for d in load_named_suite("paper"):
        scene = Scene.from_dict(d)
        a, b = compiled.plan(scene), reference.plan(scene)
        assert a.success and b.success and a.reason == b.reason
        # float32 lattice fields differ in the last bits between the two implementations; the plans agree
        assert abs(a.cost - b.cost) < 1e-3 * b.cost and abs(a.length - b.length) < 1e-3 * b.length
        assert a.clearance > 0 and b.clearance > 0


# ---------------------------------------------------------------------------- graph kernels
LAT = Lattice((-1.0, 1.5, -1.0, 1.0), 31, 25, OFFSETS_16)     # non-square, hx != hy


def edges(lat):
    """Every directed edge of the lattice as (node, offset, target) index arrays."""
    u, k = np.meshgrid(np.arange(lat.size), np.arange(len(lat.offsets)), indexing="ij")
    u, k = u.ravel(), k.ravel()
    i, j = u // lat.nx + lat.di[k], u % lat.nx + lat.dj[k]
    ok = (i >= 0) & (i < lat.ny) & (j >= 0) & (j < lat.nx)
    return u[ok], k[ok], (i * lat.nx + j)[ok]


def test_guard_removes_exactly_the_edges_within_the_margin_of_a_disc():
    rng = np.random.default_rng(2)
    u, k, v = edges(LAT)
    for _ in range(5):
        discs = np.column_stack([rng.uniform(-1.2, 1.2, (6, 2)), rng.uniform(0.01, 0.4, 6)])
        mask = collision.guarded_edges(LAT, discs, 0.002)
        ref = segments_clearance(LAT.nodes[u], LAT.nodes[v], discs) <= 0.002
        assert ref.any() and np.array_equal(mask[u, k], ref)
        out = np.ones(mask.shape, dtype=bool)
        out[u, k] = False
        assert not mask[out].any()                  # offsets that leave the grid are never marked


def test_edge_costs_are_simpsons_rule_under_torch_expsym():
    rng = np.random.default_rng(4)
    h = torch.as_tensor(rng.normal(size=(LAT.mx * LAT.my, 3)) * 0.5)
    g = expsym(h)
    gxx, gxy, gyy = (g[:, 0, 0].numpy(), g[:, 0, 1].numpy(), g[:, 1, 1].numpy())
    removed = collision.guarded_edges(LAT, np.array([[0.2, -0.3, 0.25]]), 0.002)   # both directions of each edge
    cost = graph.edge_costs(LAT, gxx, gxy, gyy, removed)
    u, k, v = edges(LAT)
    half = lambda node: 2 * (node // LAT.nx) * LAT.mx + 2 * (node % LAT.nx)
    mid = (half(u) + half(v)) // 2          # the midpoint's half-lattice index
    d = torch.as_tensor(np.stack([LAT.dj[k] * LAT.hx, LAT.di[k] * LAT.hy], -1))
    f = lambda idx: torch.sqrt(torch.einsum("ei,eij,ej->e", d, g[idx], d)).numpy()
    ref = (f(half(u)) + 4 * f(mid) + f(half(v))) / 6
    cut = removed[u, k]
    assert np.array_equal(cut, removed[v, LAT.mirror[k]])       # the guard removes both directions
    assert np.all(np.isinf(cost[u[cut], k[cut]])) and cut.any()
    assert np.max(np.abs(cost[u[~cut], k[~cut]] - ref[~cut]) / ref[~cut]) < 1e-14
    assert np.isfinite(cost).sum() == (~cut).sum()


def test_dijkstra_equals_scipy_and_its_tree_is_shortest():
    rng = np.random.default_rng(6)
    g = expsym(torch.as_tensor(rng.normal(size=(LAT.mx * LAT.my, 3)) * 0.8))
    discs = np.array([[0.1, 0.0, 0.3], [-0.5, 0.5, 0.2]])
    cost = graph.edge_costs(LAT, g[:, 0, 0].numpy(), g[:, 0, 1].numpy(), g[:, 1, 1].numpy(),
                            collision.guarded_edges(LAT, discs, 0.002))
    u, k, v = edges(LAT)
    fin = np.isfinite(cost[u, k])
    N = LAT.size
    csr = csr_matrix((cost[u, k][fin], (u[fin], v[fin])), shape=(N, N))
    for src in (0, LAT.node_of((0.9, -0.9)), LAT.node_of((0.1, 0.0))):   # the last one: inside a disc, isolated
        d0 = dijkstra(csr, directed=True, indices=src)
        d1, p1 = search.shortest_tree(LAT, cost, src)
        reach = np.isfinite(d0)
        assert np.array_equal(reach, np.isfinite(d1))
        assert np.max(np.abs(d1[reach] - d0[reach])) <= 1e-12 * max(np.max(d0[reach]), 1.0)
        assert np.all(p1[~reach] == -9999) and p1[src] == -9999
        # A* with the admissible bound of the field's smallest eigenvalue: the same distance to any target
        lam = float(np.min(np.linalg.eigvalsh(g.numpy())))
        for tgt in np.flatnonzero(reach)[::211]:
            da, pa = search.shortest_path(LAT, cost, src, tgt, lam * (1 - 1e-9))
            assert abs(da[tgt] - d0[tgt]) <= 1e-12 * max(d0[tgt], 1.0)
            chain = search.node_chain(pa, tgt, src)
            assert chain[0] == tgt and chain[-1] == src
        for node in np.flatnonzero(reach)[::37]:
            chain = search.node_chain(p1, node, src)
            steps = [cost[a][np.flatnonzero(a + LAT.di * LAT.nx + LAT.dj == b)[0]] for a, b in zip(chain[:-1], chain[1:])]
            assert abs(sum(steps) - d1[node]) <= 1e-9 * max(d1[node], 1.0)


def test_entry_node_is_the_nearest_node_reachable_past_the_guard():
    rng = np.random.default_rng(8)
    discs = np.array([[0.0, 0.0, 0.3], [0.5, 0.45, 0.2]])
    r = LAT.entry_radius()
    for p in rng.uniform(-1, 1, (60, 2)):
        for guard in (True, False):
            got = collision.entry_node(LAT, p, discs, 0.002, guard)
            box = np.all(np.abs(LAT.nodes - p) <= r + 1e-12, axis=1)
            if guard:
                box &= segments_clearance(np.repeat(p[None], len(LAT.nodes), 0), LAT.nodes, discs) > 0.002
            cand = np.flatnonzero(box)
            if len(cand) == 0:
                assert got is None
            else:
                dist = np.hypot(*(LAT.nodes[cand] - p).T)
                assert got is not None and abs(np.hypot(*(LAT.nodes[got] - p)) - dist.min()) < 1e-12


# ---------------------------------------------------------------------------- smoother
def _objective_case():
    rng = np.random.default_rng(0)
    lat = Lattice((-1.5, 2.0, -1.5, 1.5), 25, 21, OFFSETS_16)
    gx, gy = lat.half_points.T
    H = np.stack([0.4 * np.sin(2 * gx), 0.3 * np.cos(3 * gy), 0.5 * gx * gy], -1)
    H += 0.05 * rng.normal(size=H.shape)
    t = np.linspace(0, 1, 24)
    path = np.stack([-1 + 2 * t, -1 + 2 * t + 0.3 * np.sin(3 * t)], -1)
    return lat, H, path, np.array([[0.0, 0.1], [0.5, 0.4]]), np.array([0.3, 0.2])


def test_smoother_gradient_matches_autograd_of_the_reference_and_finite_differences():
    lat, H, p, centres, radii = _objective_case()
    J, g = smoother.value_grad(lat, H, p, centres, radii)
    x = torch.tensor(p, requires_grad=True)
    ref = smoother.path_objective(lat, torch.as_tensor(H), x, torch.as_tensor(centres), torch.as_tensor(radii))
    ref.backward()
    assert abs(float(ref.detach()) - J) < 1e-10 * abs(J)
    assert np.max(np.abs(x.grad.numpy() - g)) < 1e-9 * max(1.0, np.max(np.abs(g)))
    eps = 1e-6
    for i, c in [(1, 0), (7, 1), (12, 0), (22, 1)]:
        a, b = p.copy(), p.copy()
        a[i, c] += eps
        b[i, c] -= eps
        fd = (smoother.value_grad(lat, H, a, centres, radii)[0] - smoother.value_grad(lat, H, b, centres, radii)[0])
        assert abs(fd / (2 * eps) - g[i, c]) < 1e-5 * max(1.0, np.max(np.abs(g)))


def test_smoother_distance_penalty_matches_autograd_of_the_reference():
    # on a map the smoother keeps points at clearance R_d from a distance field on the lattice
    lat, H, p, _, _ = _objective_case()
    gx, gy = lat.half_points.T
    dist = np.abs(np.hypot(gx - 0.2, gy - 0.1) - 0.3)               # a ring: the penalty is active on the path
    none = np.zeros((0, 2)), np.zeros(0)
    J, g = smoother.value_grad(lat, H, p, *none, dist, 0.25)
    assert J > smoother.value_grad(lat, H, p, *none)[0]             # the penalty is on and adds to J
    x = torch.tensor(p, requires_grad=True)
    ref = smoother.path_objective(lat, torch.as_tensor(H), x, torch.zeros((0, 2)), torch.zeros(0),
                                  torch.as_tensor(dist), 0.25)
    ref.backward()
    assert abs(float(ref.detach()) - J) < 1e-10 * abs(J)
    assert np.max(np.abs(x.grad.numpy() - g)) < 1e-9 * max(1.0, np.max(np.abs(g)))


def test_smoother_conformal_factor_matches_autograd_of_the_reference():
    # a map's costs as ds' = rho ds: ln rho interpolated like H and added twice to its diagonal
    lat, H, p, centres, radii = _objective_case()
    gx, gy = lat.half_points.T
    lnrho = np.log1p(2.0 * np.exp(-4 * ((gx - 0.3) ** 2 + (gy + 0.2) ** 2)))      # rho in [1, 3]
    J, g = smoother.value_grad(lat, H, p, centres, radii, lnrho=lnrho)
    assert J > smoother.value_grad(lat, H, p, centres, radii)[0]                    # rho >= 1 costs more
    x = torch.tensor(p, requires_grad=True)
    ref = smoother.path_objective(lat, torch.as_tensor(H), x, torch.as_tensor(centres), torch.as_tensor(radii),
                                  lnrho=torch.as_tensor(lnrho))
    ref.backward()
    assert abs(float(ref.detach()) - J) < 1e-10 * abs(J)
    assert np.max(np.abs(x.grad.numpy() - g)) < 1e-9 * max(1.0, np.max(np.abs(g)))


def test_exact_cost_with_a_conformal_factor_matches_torch(planners):
    compiled, torch_planner = planners
    scene = Scene.from_dict({"name": "c", "bounds": [-1.5, 1.5, -1.5, 1.5], "start": [-1.0, -1.0], "goal": [1.0, 1.0],
                             "obstacles": [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]})
    path = np.array([[-1.0, -1.0], [-0.5, 0.4], [0.3, 0.9], [1.0, 1.0]])
    rho = lambda q: 1.0 + 3.0 * np.exp(-np.sum((np.asarray(q) - [0.0, 0.5]) ** 2, axis=1))
    costs = []
    for pl in (compiled, torch_planner):
        tab = pl.field.tables(scene.obstacles, scene.goal)
        costs.append(pl.field.exact_cost(tab, scene.obstacles, scene.goal, path, 0.01, rho=rho))
        plain = pl.field.exact_cost(tab, scene.obstacles, scene.goal, path, 0.01)
        assert costs[-1] > plain * 1.05
    assert abs(costs[0] - costs[1]) < 1e-9 * costs[1]


def test_gate_edge_costs_are_simpsons_rule_under_the_interpolated_field():
    from metric_planner_ros.core.plan.gates import _simpson_costs
    lat, H, _, _, _ = _objective_case()
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-1.5, 2.0, 40), rng.uniform(-1.5, 1.5, 40)])
    src, dst = np.arange(20), np.arange(20, 40)
    xmin, xmax, ymin, ymax = lat.bounds
    got = _simpson_costs(pts, src, dst, H, xmin, ymin, (lat.mx - 1) / (xmax - xmin), (lat.my - 1) / (ymax - ymin),
                         lat.mx, lat.my)
    Ht = torch.as_tensor(H)
    a, b = torch.as_tensor(pts[src]), torch.as_tensor(pts[dst])
    f = lambda q: torch.sqrt(torch.einsum("pi,pij,pj->p", b - a, expsym(lat.interpolate(Ht, q)), b - a))
    ref = ((f(a) + 4 * f(0.5 * (a + b)) + f(b)) / 6).numpy()
    assert rel_err(got, ref) < 1e-12


def test_tables_with_a_moved_goal_compose_as_fresh_tables():
    # a map's prepared tables move only their goal keypoint per query, sharing the keypoint bins
    planner = MetricPlanner.load()
    rng = np.random.default_rng(5)
    discs = np.column_stack([rng.uniform(-4, 4, (300, 2)), rng.uniform(0.05, 0.4, 300)])
    base = planner.field.tables(discs, np.array([0.0, 0.0]))
    pts = rng.uniform(-4, 4, (2000, 2))
    compose_rows(base, pts, np.float64, cutoff=1e-5)                 # fills the bins at the placeholder goal
    for goal in rng.uniform(-4, 4, (3, 2)):
        moved = base.with_goal(goal)
        fresh = planner.field.tables(discs, goal)
        a = compose_rows(moved, pts, np.float64, cutoff=1e-5)
        b = compose_rows(fresh, pts, np.float64, cutoff=1e-5)
        assert np.array_equal(a, b)


def test_smoother_lowers_the_objective_and_keeps_the_endpoints():
    lat, H, p, centres, radii = _objective_case()
    discs = np.column_stack([centres, radii])
    out = smoother.smooth(lat, H, p, discs, 10, 1, 0.0)
    assert out is not None and np.array_equal(out[0], p[0]) and np.array_equal(out[-1], p[-1])
    init = smoother.resample_polyline(p, len(out))            # the smoother's start, and its grown radii
    spacing = smoother.polyline_length(init) / (len(init) - 1)
    grown = radii + spacing ** 2 / (32 * radii)
    assert smoother.value_grad(lat, H, out, centres, grown)[0] < smoother.value_grad(lat, H, init, centres, grown)[0]


@pytest.mark.parametrize("which", ["random invariant network", "shipped model"])
def test_spatial_bins_change_nothing(which, monkeypatch):
    # with many keypoints each block visits only those whose support can reach it: the sums are bit-identical
    from metric_planner_ros.core.metric import composer_kernel
    model = random_network(9, **INVARIANT) if which.startswith("random") else MetricPlanner.load().model
    rng = np.random.default_rng(4)
    obs = np.column_stack([rng.uniform(-10, 10, (120, 2)), rng.uniform(0.05, 0.6, 120)])
    goal = np.array([3.0, -2.0])
    tab = CompiledRouter(model)(obs, goal)
    xs = np.linspace(-11, 11, 161)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    perm, ranges = lattice_tiles(161, 161, 16)
    binned = compose_rows(tab, pts[perm], np.float32, ranges=ranges, cutoff=1e-9)
    ptr, _ = tab.candidates(np.array([a for a, _ in ranges]), np.array([b for _, b in ranges]),
                            pts[perm, 0], pts[perm, 1], math.log(1e-9))
    monkeypatch.setattr(composer_kernel, "BIN_MIN_KEYPOINTS", 10 ** 9)
    every = compose_rows(composer_kernel.SceneTables(tab.wg, tab.wo, tab.hp, tab.cg, tab.co, tab.blend, tab.keypoints,
                                                     tab.goal, tab.reach), pts[perm], np.float32, ranges=ranges,
                         cutoff=1e-9)
    assert np.array_equal(binned, every)
    wide = tab._bins[math.log(1e-9)][-1]          # keypoints whose support is wider than a bin: tested per block
    assert 0 < len(wide) < 0.1 * tab.K
    if which == "shipped model" and model.cfg.goal == "local":   # a trained local model's supports are compact:
        assert np.mean(np.diff(ptr)) < 0.2 * tab.K                # blocks visit few keypoints


def test_bins_stay_small_for_far_apart_keypoints_with_tiny_supports():
    model = MetricPlanner.load().model
    rng = np.random.default_rng(5)
    obs = np.column_stack([rng.uniform(-5000, 5000, (40, 2)), rng.uniform(0.01, 0.02, 40)])
    tab = CompiledRouter(model)(obs, np.array([0.0, 0.0]))
    pts = rng.uniform(-5000, 5000, (512, 2))
    ptr, idx = tab.candidates(np.array([0, 256]), np.array([256, 512]), pts[:, 0], pts[:, 1], math.log(1e-9))
    r2, _, _, cell, x0, y0, nbx, nby, bin_ptr, _, _ = tab._bins[math.log(1e-9)]
    assert nbx * nby <= 4 * tab.K + 2 * (nbx + nby)        # the bins are bounded by the keypoint count
    assert len(ptr) == 3
