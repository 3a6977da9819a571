"""The compiled kernels (core.jit) compute what the numpy code they replace computes.

* ``fexp`` against numpy's exp in float64 and float32, underflow to exactly 0;
* the compiled Composer against the numpy Composer (and so against ``compose_lie``), with blocks,
  ranges and the kernel cut-off;
* the compiled refinement objective and L-BFGS against the numpy ones (the same iterates);
* the planner gives the same plans with the compiled kernels and with METRIC_PLANNER_JIT=0.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from metric_planner_ros.core import MetricPlanner, jit
from metric_planner_ros.core.fastfield import SlotTables, compose_tables, lattice_tiles
from metric_planner_ros.core.fastrefine import PathObjective, refine_path

from test_composer_equivalence import _objective_case, random_params, rel_err

if os.environ.get("METRIC_PLANNER_JIT", "1") == "0":
    pytestmark = pytest.mark.skip(reason="METRIC_PLANNER_JIT=0: the compiled kernels are switched off on purpose")


def test_numba_is_installed_and_the_kernels_are_on():
    # requirements.txt installs numba: a missing one would silently fall back to the slower numpy code
    assert jit.AVAILABLE, jit.WHY_NOT


@pytest.mark.parametrize("dtype,tol", [(np.float64, 4e-16), (np.float32, 2e-7)])
def test_fexp_matches_numpy_exp_and_underflows_to_zero(dtype, tol):
    # relative error: a few ulps, plus ~3e-17 |x| from the range reduction under fast-math
    lo = -700.0 if dtype == np.float64 else -86.0
    hi = 700.0 if dtype == np.float64 else 87.0
    x = np.concatenate([np.linspace(lo, hi, 200001), [0.0, 1e-30, -1e-30, 0.5 * np.log(2.0)]]).astype(dtype)
    out = np.empty_like(x)
    jit.exp_array(x, out)
    ref = np.exp(x.astype(np.float64))
    assert np.max(np.abs(out / ref - 1.0) / (1.0 + np.abs(x.astype(np.float64)) / 8.0)) < tol
    tiny = np.array([-800.0, -1e6, -3e38], dtype=dtype)          # finite inputs only (fast-math kernel)
    o = np.empty_like(tiny)
    jit.exp_array(tiny, o)
    assert np.all(o == 0.0)


@pytest.mark.parametrize("K", [1, 3, 8])
def test_compiled_composer_matches_numpy_composer(K):
    rng = np.random.default_rng(100 + K)
    params = random_params(rng, K, masked_dirs=K % 2)
    kp = rng.uniform(-1, 1, (K, 2))
    radii = np.concatenate([rng.uniform(0.1, 0.5, K - 1), [1.0]])
    pts = rng.uniform(-2, 2, (3000, 2))
    pts[:K] = kp                                  # points on the keypoints themselves
    tab = SlotTables(params, kp, radii, kp[-1])
    ref = compose_tables(tab, pts, np.float64, backend="numpy", threads=1)
    fast = compose_tables(tab, pts, np.float64, backend="jit")
    assert fast.dtype == np.float64 and rel_err(fast, ref) < 1e-12
    f32 = compose_tables(tab, pts, np.float32, backend="jit")
    assert f32.dtype == np.float32 and rel_err(f32, ref) < 1e-5
    ranges = [(0, 1), (1, 1000), (1000, 3000)]
    assert rel_err(compose_tables(tab, pts, np.float64, ranges=ranges, backend="jit"), ref) < 1e-12


@pytest.mark.parametrize("cutoff", [1e-9, 1e-4])
def test_compiled_cutoff_stays_within_its_bound_and_matches_numpy(cutoff):
    import torch
    rng = np.random.default_rng(7)
    K = 6
    params = random_params(rng, K)
    params["decay"] = torch.as_tensor(rng.uniform(1.0, 3.0, (K, 9)))
    params["range"] = torch.as_tensor(rng.uniform(0.05, 0.3, (K, 9)))
    kp = rng.uniform(-1, 1, (K, 2))
    radii = np.concatenate([rng.uniform(0.05, 0.2, K - 1), [1.0]])
    tab = SlotTables(params, kp, radii, kp[-1])
    xs = np.linspace(-1.5, 1.5, 81)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    perm, ranges = lattice_tiles(81, 16)
    exact = compose_tables(tab, pts[perm], np.float64, backend="jit")
    cut = compose_tables(tab, pts[perm], np.float64, ranges=ranges, cutoff=cutoff, backend="jit")
    bound = 18 * K * cutoff
    assert np.max(np.abs(cut - exact)) <= bound
    assert np.max(np.abs(cut - exact)) > 0          # something was skipped: the test exercises the cut-off
    ref = compose_tables(tab, pts[perm], np.float64, ranges=ranges, cutoff=cutoff, backend="numpy")
    assert np.max(np.abs(cut - ref)) <= 2 * bound


def test_compiled_refinement_takes_the_numpy_iterates():
    H, m, bounds, p, centres, radii = _objective_case()
    obj = PathObjective(H, bounds, m, p[0], p[-1], centres, radii)
    g_np = obj.value_grad(p)
    grad = np.empty_like(p)
    J = jit.path_value_grad(p, obj.h, obj.lo[0], obj.lo[1], obj.scale[0], obj.scale[1], m,
                            centres[:, 0].copy(), centres[:, 1].copy(), radii, 1e-3, 1e3, grad)
    assert abs(J - g_np[0]) < 1e-12 * abs(J) and np.max(np.abs(grad - g_np[1])) < 1e-10
    for iters in (1, 5, 20):
        a = refine_path(obj, p, iters, backend="numpy")
        b = refine_path(obj, p, iters, backend="jit")
        assert np.max(np.abs(a - b)) < 1e-9
        assert obj.value_grad(b)[0] < obj.value_grad(p)[0]


def test_backend_names_are_checked():
    H, m, bounds, p, centres, radii = _objective_case()
    obj = PathObjective(H, bounds, m, p[0], p[-1], centres, radii)
    with pytest.raises(ValueError, match="backend"):
        refine_path(obj, p, 3, backend="cuda")


_PLAN_SCRIPT = """
import json, sys
from metric_planner_ros.core import MetricPlanner, jit
from metric_planner_ros.core.suites import load_named_suite
from metric_planner_ros.core.scene import Scene
pl = MetricPlanner.load()
out = {"jit": jit.AVAILABLE, "plans": []}
for d in load_named_suite("paper")[:6]:
    r = pl.plan(Scene.from_dict(d))
    out["plans"].append([r.success, r.cost, r.length, r.path.tolist()])
print(json.dumps(out))
"""


def test_planner_plans_the_same_with_and_without_the_compiled_kernels():
    runs = {}
    for flag in ("1", "0"):
        env = dict(os.environ, METRIC_PLANNER_JIT=flag)
        res = subprocess.run([sys.executable, "-c", _PLAN_SCRIPT], env=env, capture_output=True, text=True,
                             timeout=300)
        assert res.returncode == 0, res.stderr
        runs[flag] = json.loads(res.stdout.strip().splitlines()[-1])
    assert runs["1"]["jit"] is True and runs["0"]["jit"] is False
    for a, b in zip(runs["1"]["plans"], runs["0"]["plans"]):
        assert a[0] and b[0]
        # float32 lattice fields differ in the last bits between the two composers; the plans agree
        assert abs(a[1] - b[1]) < 1e-4 * a[1] and abs(a[2] - b[2]) < 1e-3 * a[2]


# ---------------------------------------------------------------------------- planner kernels
from metric_planner_ros.core import Scene                                   # noqa: E402
from metric_planner_ros.core.fastfield import bound_sym_np, expsym_np        # noqa: E402
from metric_planner_ros.core.planner import _edge_costs, _shortest_tree       # noqa: E402
from metric_planner_ros.core.suites import load_named_suite                   # noqa: E402


@pytest.fixture(scope="module")
def twin_planners():
    jp = MetricPlanner.load(backend="jit")
    npl = MetricPlanner.load(backend="numpy")
    return jp, npl


def _scenes(n=12):
    return [Scene.from_dict(d) for d in load_named_suite("paper")][:n]


def test_lattice_metric_is_bound_sym_then_expsym():
    rng = np.random.default_rng(5)
    P = 5000
    h = (rng.normal(size=(P, 3)) * np.array([1.0, 1.0, 1.0]) * rng.choice([1e-5, 0.3, 5.0, 40.0], (P, 1)))
    hc = np.ascontiguousarray(h.T.astype(np.float32))
    perm = rng.permutation(P)
    out = np.empty((P, 3))
    g = [np.empty(P) for _ in range(3)]
    jit.lattice_metric(hc, perm, 20.0, out, *g)
    ref = bound_sym_np(hc.T.astype(np.float64).copy(), 20.0)
    assert np.max(np.abs(out[perm] - ref)) < 1e-12 * 20
    ref_g = expsym_np(ref)
    scale = np.abs(ref_g[0]) + np.abs(ref_g[2])        # the matrix's size (an off-diagonal entry can be ~0)
    for a, b in zip(g, ref_g):
        assert np.max(np.abs(a[perm] - b) / scale) < 1e-10


def test_compiled_graph_guard_and_dijkstra_match_the_numpy_ones(twin_planners):
    jp, npl = twin_planners
    for scene in _scenes():
        goal = np.asarray(scene.goal, float)
        lat = jp._lattice(scene.bounds)
        a, b = jp._prepare(scene, goal, lat), npl._prepare(scene, goal, npl._lattice(scene.bounds))
        ca, cb = a.csr(lat), b.csr(lat)
        assert isinstance(b.graph, tuple) and not isinstance(a.graph, tuple)    # numpy: CSR, compiled: dense
        assert np.array_equal(ca[0], cb[0]) and np.array_equal(ca[1], cb[1])
        assert np.max(np.abs(ca[2] - cb[2]) / cb[2]) < 1e-5        # float32 fields, two composers
        src = lat.node_of(scene.start)
        d1, p1 = jit.dijkstra_grid(a.graph, lat.n, lat.dj, lat.di, src)             # the planner's search
        d0, p0 = _shortest_tree(ca, src)                                             # scipy on the same graph
        fin = np.isfinite(d0)
        assert np.array_equal(fin, np.isfinite(d1)) and fin.sum() > lat.n
        assert np.max(np.abs(d1[fin] - d0[fin])) < 1e-12 * np.max(d0[fin])
        assert np.all(p1[~fin] == -9999) and p1[src] == -9999
        # the compiled tree's predecessors are shortest: dist(v) = dist(pred v) + w(pred v, v)
        indptr, indices, data = ca
        for v in np.flatnonzero(fin)[::97]:
            if v == src:
                continue
            u = p1[v]
            row = slice(indptr[u], indptr[u + 1])
            w = data[row][indices[row] == v]
            assert len(w) == 1 and abs(d1[u] + w[0] - d1[v]) < 1e-12 * max(d1[v], 1.0)


def test_compiled_guard_mask_is_the_numpy_guard():
    pl = MetricPlanner.load(backend="jit")
    rng = np.random.default_rng(2)
    lat = pl._lattice((-1.0, 1.0, -1.0, 1.0))
    xmin, _, ymin, _ = lat.bounds
    for _ in range(5):
        discs = np.column_stack([rng.uniform(-1.2, 1.2, (6, 2)), rng.uniform(0.01, 0.4, 6)])
        ref = pl._guarded(lat, discs).reshape(lat.n * lat.n, -1)
        got = jit.guard_mask(lat.n, xmin, ymin, lat.hx, lat.hy, lat.max_edge, lat.dj, lat.di, lat.mirror_arr,
                             lat.positive_arr, discs, 0.002)
        assert ref.any() and np.array_equal(got, ref)


def test_compiled_edge_costs_are_the_numpy_simpson_costs():
    pl = MetricPlanner.load(backend="jit")
    lat = pl._lattice((-1.0, 1.0, -1.0, 1.0))
    rng = np.random.default_rng(4)
    h = rng.normal(size=(lat.m * lat.m, 3)) * 0.5
    g = expsym_np(h)
    ref = _edge_costs(lat, *g)
    no_guard = np.zeros((lat.n * lat.n, len(lat.offsets)), dtype=bool)
    dense = jit.edge_costs(*g, lat.m, lat.n, lat.hx, lat.hy, lat.dj, lat.di, lat.mirror_arr, lat.positive_arr,
                           no_guard)
    indptr, indices, data = jit.dense_to_csr(dense, lat.n, lat.dj, lat.di)
    assert np.array_equal(indptr, lat.indptr) and np.array_equal(indices, lat.dst)
    assert np.max(np.abs(data - ref) / ref) < 1e-14


def test_compiled_entry_node_and_exact_cost_match_numpy(twin_planners):
    jp, npl = twin_planners
    rng = np.random.default_rng(8)
    for scene in _scenes():
        lat = jp._lattice(scene.bounds)
        discs = np.asarray(scene.obstacles, float).reshape(-1, 3)
        for p in rng.uniform(-1, 1, (20, 2)):
            assert jp._entry_node(lat, p, discs) == npl._entry_node(lat, p, discs)
        goal = np.asarray(scene.goal, float)
        path = np.vstack([scene.start, rng.uniform(-1, 1, (5, 2)), goal])
        a = jp._exact_cost(jp._prepare(scene, goal, lat), None, path)
        b = npl._exact_cost(npl._prepare(scene, goal, npl._lattice(scene.bounds)), None, path)
        assert abs(a - b) < 1e-12 * b


def test_compiled_and_numpy_planners_plan_alike(twin_planners):
    jp, npl = twin_planners
    for scene in _scenes():
        a, b = jp.plan(scene), npl.plan(scene)
        assert a.success and b.success and a.reason == b.reason
        assert abs(a.cost - b.cost) < 1e-4 * b.cost and abs(a.length - b.length) < 1e-3 * b.length
        assert a.clearance > 0 and b.clearance > 0


def test_backend_option_is_validated():
    pl = MetricPlanner.load()
    assert pl.compiled
    with pytest.raises(ValueError, match="backend"):
        pl.configure(backend="gpu")
    assert pl.backend == "auto"
    pl.configure(backend="numpy")
    assert not pl.compiled


@pytest.mark.parametrize("cfg", [{}, {"frame_heads": False}, {"gating": "topk", "top_k": 6}])
def test_compiled_encoder_router_tables_match_numpy_slot_tables(cfg):
    import torch
    from metric_planner_ros.core.model import MetricNet, ModelConfig
    torch.manual_seed(3)
    model = MetricNet(ModelConfig(**cfg))
    jp = MetricPlanner(model, backend="jit")
    npl = MetricPlanner(model, backend="numpy")
    if cfg.get("gating") == "topk":       # not the layout scene_tables mirrors: the planner keeps numpy tables
        assert jp._compiled_params is None
    else:
        assert jp._compiled_params is not None
    rng = np.random.default_rng(4)
    for k in (0, 1, 4):
        obs = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(0.1, 0.4, k)])
        scene = Scene(name="t", bounds=(-1.5, 1.5, -1.5, 1.5), start=np.array([-1.2, -1.2]),
                      goal=rng.uniform(-1, 1, 2), obstacles=obs.reshape(-1, 3))
        a = jp._tables(scene, scene.goal)
        b = npl._tables(scene, scene.goal)
        for x, y in zip(a._jit.arrays(np.float64) if hasattr(a, "_jit") else jit.JitTables(a).arrays(np.float64),
                        jit.JitTables(b).arrays(np.float64)):
            x, y = np.asarray(x, float), np.asarray(y, float)
            assert x.shape == y.shape and np.allclose(x, y, rtol=1e-12, atol=1e-12)
