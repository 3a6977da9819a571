"""The map search's A* bound (``plan.heuristic``): the lattice gauge is the free-space graph distance, and A* with
the goal-aware bound returns the cost of a plain Dijkstra on the same graph: exactly where the bound is consistent,
else within what it pays as a constant (closed nodes are not reopened), also where G is made smaller than 1 at
scattered nodes."""
import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from metric_planner_ros.core import MetricPlanner
from metric_planner_ros.core.plan.heuristic import SQRT_LAMBDA_CANDIDATES, deficits, gauge_forms, goal_bound, \
    lattice_gauge, sqrt_lambda_min
from metric_planner_ros.core.plan.lattice import OFFSETS_8, OFFSETS_16
from metric_planner_ros.core.plan.map_field import field_for
from metric_planner_ros.core.research import maps


@pytest.mark.parametrize("offsets", [OFFSETS_8, OFFSETS_16], ids=["8", "16"])
@pytest.mark.parametrize("hx, hy", [(1.0, 1.0), (0.05, 0.05), (0.03, 0.045)])
def test_the_gauge_is_the_free_space_graph_distance(offsets, hx, hy):
    # scipy's Dijkstra on an obstacle-free lattice with edge length |δ| (written here, not the planner's graph)
    n = 25
    ii, jj = np.mgrid[0:n, 0:n]
    rows, cols, w = [], [], []
    for dj, di in offsets:
        ok = (ii + di >= 0) & (ii + di < n) & (jj + dj >= 0) & (jj + dj < n)
        rows.append((ii * n + jj)[ok])
        cols.append(((ii + di) * n + jj + dj)[ok])
        w.append(np.full(ok.sum(), math.hypot(dj * hx, di * hy)))
    g = csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n, n * n))
    src = 12 * n + 12
    dist = dijkstra(g, indices=src)
    forms = gauge_forms(offsets, hx, hy)
    # the middle of the lattice: far enough from the edges that no shortest path needs to leave it
    for i in range(6, 19):
        for j in range(6, 19):
            d = lattice_gauge((j - 12) * hx, (i - 12) * hy, *forms)
            assert d == pytest.approx(dist[i * n + j], rel=1e-12, abs=1e-12)
            assert d >= math.hypot((j - 12) * hx, (i - 12) * hy) * (1 - 1e-12)     # never below Euclid


def test_gauge_forms_refuses_an_asymmetric_neighbourhood():
    with pytest.raises(ValueError, match="symmetric"):
        gauge_forms([(1, 0), (0, 1), (1, 1)], 1.0, 1.0)


def eig_sqrt_lambda_min(gxx, gxy, gyy) -> np.ndarray:
    """sqrt of the smaller eigenvalue of each [[gxx, gxy], [gxy, gyy]], by numpy's eigvalsh (the tests' reference)."""
    G = np.stack([np.stack([gxx, gxy], -1), np.stack([gxy, gyy], -1)], -2)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[:, 0], 0.0))


def test_sqrt_lambda_min_is_the_smaller_eigenvalue():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(200, 2, 2))
    G = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(2)
    s = [sqrt_lambda_min(g[0, 0], g[0, 1], g[1, 1]) for g in G]
    assert np.allclose(s, np.sqrt(np.linalg.eigvalsh(G)[:, 0]))


def test_deficits_sum_each_candidates_shortfall_over_the_usable_nodes():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(500, 2, 2)) * 0.2
    G = np.eye(2) * rng.uniform(0.9, 1.05, (500, 1, 1)) + a @ a.transpose(0, 2, 1) * 0.05
    g = (G[:, 0, 0].copy(), G[:, 0, 1].copy(), G[:, 1, 1].copy())
    usable = rng.random(500) < 0.7
    cands = np.array([0.9, 0.95, 0.97, 0.99, 1.0, 1.02])
    s = np.sqrt(np.linalg.eigvalsh(G)[:, 0])[usable]
    ref = np.array([np.maximum(c - s, 0.0).sum() for c in cands])
    assert np.allclose(deficits(g, usable, cands), ref, rtol=1e-12, atol=1e-12)


def _goal_bound_scan(start, goal, graph, s_min, deficit_sums, window):
    """goal_bound's choice written as a scan over the candidates (the reference)."""
    forms = graph.gauge_forms
    D_s = float(lattice_gauge(start[0] - goal[0], start[1] - goal[1], *forms))
    pts, s_win = window
    D_win = lattice_gauge(pts[:, 0] - goal[0], pts[:, 1] - goal[1], *forms)
    h_best, best = s_min * D_s, (s_min, s_min, 0.0, 0.0)
    for c, b in zip(SQRT_LAMBDA_CANDIDATES, graph.e_node * np.asarray(deficit_sums)):
        low = s_win < c
        r, s_in = (float(D_win[low].max()) + graph.e_max, min(float(c), float(s_win.min()))) if low.any() else \
            (0.0, float(c))
        h = c * D_s - (c - s_in) * min(D_s, 2.0 * r) - b
        if h > h_best:
            h_best, best = h, (float(c), s_in, r, float(b))
    return best


def test_goal_bound_picks_the_candidate_a_scan_picks():
    pl = MetricPlanner.load(cost_weight=0.0)
    prep = pl.prepare_map(maps.generate("blobs", 4, width=160, height=120, resolution=0.05), robot_radius=0.2)
    rng = np.random.default_rng(5)
    chosen = set()
    for trial in range(300):
        n = int(rng.integers(0, 40))
        goal = rng.uniform(0, 6, 2)
        pts = goal + rng.normal(0, 0.4, (n, 2))
        s_win = rng.choice([0.9, 0.96, 0.985, 0.9975, 0.9999, 1.0], n) * rng.uniform(0.99, 1.0, n)
        sums = np.sort(rng.uniform(0, 0.02, len(SQRT_LAMBDA_CANDIDATES))) * rng.integers(0, 2)
        start = goal + rng.normal(0, 3.0, 2)
        s_min = float(rng.uniform(0.85, 1.0))
        got = goal_bound(start, goal, prep.graph, s_min, sums, (pts, s_win))
        assert got == _goal_bound_scan(start, goal, prep.graph, s_min, sums, (pts, s_win)), trial
        chosen.add(got[0])
    assert len(chosen) >= 4                  # several candidates won, the global one among them


def _dijkstra_cost(prep, g, s_node, t_node):
    """The same graph and edge costs with a zero heuristic: a plain Dijkstra."""
    return prep.graph.search(g, prep.weight, s_node, t_node, 0.0, (0.0, 0.0, 0.0, 0.0))[0]


@pytest.fixture(scope="module")
def shipped():
    return MetricPlanner.load()


@pytest.mark.parametrize("kind, seed, cost_weight", [("blobs", 1, 4.0), ("rooms", 2, 0.0), ("doorways", 3, 4.0)])
@pytest.mark.parametrize("dent", [False, True], ids=["as_trained", "dented"])
def test_a_star_with_the_goal_bound_returns_dijkstras_cost(shipped, kind, seed, cost_weight, dent):
    pl = MetricPlanner.load(cost_weight=cost_weight)
    m = maps.generate(kind, seed, width=220, height=160, resolution=0.05)
    prep = pl.prepare_map(m, robot_radius=0.2)
    rng = np.random.default_rng(seed)
    if dent:                        # G shrunk to 0.85-0.99 of itself at 0.05% of the nodes: deficits the bound pays
        k = rng.choice(len(prep.g[0]), len(prep.g[0]) // 2000, replace=False)
        f = rng.uniform(0.85, 0.99, len(k))
        for arr in prep.g:
            arr[k] *= f
        s = eig_sqrt_lambda_min(*prep.g)
        prep.lambda_min = float(np.min(s[prep.usable]) ** 2) * (1 - 1e-9)
        prep.deficits = deficits(prep.g, prep.usable)
    comp = prep.graph.components
    nodes = np.flatnonzero(prep.usable & (prep.graph.bits != 0))        # nodes with edges
    lat, checked, tighter, exact = prep.lattice, 0, 0, 0
    for _ in range(10):
        s_node = int(rng.choice(nodes))
        same = nodes[comp[nodes] == comp[s_node]]
        t_node = int(rng.choice(same))
        if t_node == s_node:
            continue
        goal = lat.half_points[t_node]
        _, _, g, lam, window, undo = field_for(pl, prep, goal)
        try:
            lam = min(lam, prep.lambda_min)
            bound = goal_bound(lat.half_points[s_node], goal, prep.graph, math.sqrt(lam), prep.deficits, window)
            ref = _dijkstra_cost(prep, g, s_node, t_node)
            # the planner searches goal -> start; the bound holds either way
            for a, z in ((t_node, s_node), (s_node, t_node)):
                cost, expanded, chain = prep.graph.search(g, prep.weight, a, z, lam, bound)
                # not reopened: within what the bound pays as a constant (the deficits, and the goal's ball,
                # where the bound's slope is s_out while edges may cost s_in |δ|; a shortest path crosses it once)
                s_out, s_in, r, b_off = bound
                assert ref * (1 - 1e-9) <= cost <= ref * (1 + 1e-9) + b_off + (s_out - s_in) * 2 * r, (kind, a, z,
                                                                                                     bound)
                exact += cost == pytest.approx(ref, rel=1e-9)
                assert chain[0] == z and chain[-1] == a
            plain = prep.graph.search(g, prep.weight, t_node, s_node, lam)      # the global bound
        finally:
            undo()
        assert plain[0] == pytest.approx(ref, rel=1e-9)
        checked += 1
        tighter += bound[0] > math.sqrt(lam)
    assert checked >= 6
    assert tighter >= 1                     # the bound's candidates are used, not only the global one
    assert exact >= checked                 # at least half of the searches exactly Dijkstra's
