"""The map search's block corridor (``plan.route``): the block graph joins exactly the blocks the search graph's
edges join, its distances are the shortest block walks, and the search restricted to the corridor returns the
unrestricted search's cost (or falls back to the whole graph where the corridor has no path)."""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from metric_planner_ros.core import MetricPlanner
from metric_planner_ros.core.plan import map_planner
from metric_planner_ros.core.plan.heuristic import goal_bound
from metric_planner_ros.core.plan.map_field import field_for
from metric_planner_ros.core.plan.route import _DIR_OF, _EVERY_BLOCK, _MOVES, _block_moves, _block_search
from metric_planner_ros.core.research import maps
from metric_planner_ros.core.world.occupancy import OccupancyMap, load_map

SANDBOX = Path(__file__).resolve().parents[2] / "config" / "maps" / "tb3_sandbox.yaml"


def test_block_moves_are_the_knight_moves_of_joined_block_pairs():
    rng = np.random.default_rng(0)
    nbx, nby = 9, 7
    rbits = rng.integers(0, 256, nbx * nby).astype(np.uint8)
    out = np.zeros(nbx * nby, dtype=np.uint16)
    _block_moves(rbits, nbx, nby, out, 0, nby, 0, nbx)
    joined = lambda c, r, dc, dr: bool(rbits[r * nbx + c] >> _DIR_OF[(dr + 1) * 3 + dc + 1] & 1)
    knights = 0
    for r in range(nby):
        for c in range(nbx):
            assert out[r * nbx + c] & 0xFF == rbits[r * nbx + c]
            for k in range(8, 16):
                tc, tr = (int(v) for v in _MOVES[k])
                want = False
                if 0 <= c + tc < nbx and 0 <= r + tr < nby:
                    axis = (int(math.copysign(1, tc)), 0) if abs(tc) == 2 else (0, int(math.copysign(1, tr)))
                    diag = (tc - axis[0], tr - axis[1])
                    for (fc, fr), (sc, sr) in ((axis, diag), (diag, axis)):
                        want |= joined(c, r, fc, fr) and joined(c + fc, r + fr, sc, sr)
                assert bool(out[r * nbx + c] >> k & 1) == want, (r, c, k)
                knights += want
    assert 0 < knights < 8 * nbx * nby


@pytest.fixture(scope="module")
def prepared():
    pl = MetricPlanner.load(cost_weight=4.0)
    m = maps.generate("doorways", 7, width=260, height=200, resolution=0.05)
    return pl, pl.prepare_map(m, robot_radius=0.2)


def test_the_block_graph_joins_the_blocks_of_the_search_graphs_edges(prepared):
    _, prep = prepared
    gr, br = prep.graph, prep.graph.routes
    u = np.arange(gr.mx * gr.my)
    block = lambda n: (n // gr.mx) // br.B * br.nbx + (n % gr.mx) // br.B
    want = np.zeros(br.nbx * br.nby, dtype=np.uint8)
    for k, step in enumerate(gr.step):
        has = (gr.bits >> np.uint32(k)) & 1 == 1
        a, b = block(u[has]), block(u[has] + step)
        cross = a != b
        dc = (b % br.nbx - a % br.nbx)[cross]
        dr = (b // br.nbx - a // br.nbx)[cross]
        np.bitwise_or.at(want, a[cross], (1 << _DIR_OF[(dr + 1) * 3 + dc + 1]).astype(np.uint8))
    assert np.array_equal(br.rbits, want)
    assert want.any()


def test_block_distances_are_shortest_block_walks(prepared):
    _, prep = prepared
    br = prep.graph.routes
    n = br.nbx * br.nby
    rows, cols, w = [], [], []
    for u in range(n):
        for k in range(16):
            if br.moves[u] >> k & 1:
                dc, dr = (int(v) for v in _MOVES[k])
                v = u + dr * br.nbx + dc
                rows.append(u)
                cols.append(v)
                w.append(math.hypot(dc * br.wx, dr * br.wy))
    g = csr_matrix((w, (rows, cols)), shape=(n, n))
    rng = np.random.default_rng(1)
    roots = rng.choice(np.flatnonzero(br.moves != 0), 4, replace=False)
    for root in roots:
        ref = dijkstra(g, indices=int(root))
        dist = np.empty(n)
        # towards no block (-1): no stop, every block the walks reach
        d, _ = _block_search(br.moves, br.nbx, br.nby, int(root), -1, 0.0, 0.0, 1.0, float(br.wx), float(br.wy),
                             *br._forms, _EVERY_BLOCK, dist, br._pos, br._heap, br._key)
        assert np.allclose(dist, ref, rtol=1e-12, atol=1e-12) and d == np.inf
        assert np.isfinite(ref).sum() > 0.5 * n
        # towards another block: exact wherever dist + gauge <= (1 + eps) d + extra, +inf elsewhere
        other = int(roots[0]) if root != roots[0] else int(roots[1])
        d, _ = _block_search(br.moves, br.nbx, br.nby, int(root), other, 0.05, 1.0, -1.0, float(br.wx), float(br.wy),
                             *br._forms, _EVERY_BLOCK, dist, br._pos, br._heap, br._key)
        assert d == pytest.approx(ref[other], rel=1e-12)
        c, r = np.arange(n) % br.nbx, np.arange(n) // br.nbx
        ax, ay = np.abs(c - other % br.nbx) * br.wx, np.abs(r - other // br.nbx) * br.wy
        gauge = np.max(ax[:, None] * br._forms[0] + ay[:, None] * br._forms[1], axis=1)
        inside = ref + gauge <= 1.05 * d + 1.0 - 1e-9
        assert np.allclose(dist[inside], ref[inside], rtol=1e-12) and inside.sum() < np.isfinite(ref).sum()
        assert np.all(np.isinf(dist[~(ref + gauge <= 1.05 * d + 1.0 + 1e-9)]))


def _searched_as_plan_map(pl, prep, a, b, corridor):
    """(whole graph's (cost, expanded), the corridor's (cost, expanded, chain)) of start a, goal b, searched as
    ``plan_map`` searches: from the goal, on the field with the goal's windowed term, with the goal bound."""
    gr, lat = prep.graph, prep.lattice
    _, _, g, lam, window, undo = field_for(pl, prep, lat.half_points[b])
    try:
        bound = goal_bound(lat.half_points[a], lat.half_points[b], gr, math.sqrt(max(lam, 0.0)), prep.deficits,
                           window)
        return gr.search(g, prep.weight, b, a, lam, bound)[:2], gr.search(g, prep.weight, b, a, lam, bound, corridor)
    finally:
        undo()


@pytest.mark.parametrize("kind, seed, res, used", [("doorways", 1, 0.05, 5), ("corridors", 2, 0.05, 5),
                                                   ("rooms", 3, 0.025, 5), ("warehouse", 4, 0.05, 5),
                                                   ("tb3_sandbox", 5, 0.05, 0)])    # short detours: little use
def test_the_corridor_search_returns_the_whole_graphs_cost(kind, seed, res, used):
    pl = MetricPlanner.load(cost_weight=0.0)
    m = load_map(SANDBOX) if kind == "tb3_sandbox" else maps.generate(kind, seed, width=300, height=240,
                                                                      resolution=res)
    prep = pl.prepare_map(m, robot_radius=0.2)
    gr = prep.graph
    assert prep.lnrho is None                               # no costs: the planner's corridor
    rng = np.random.default_rng(seed)
    nodes = np.flatnonzero(gr.bits != 0)
    checked = fewer = 0
    while checked < 25:
        a, b = (int(x) for x in rng.choice(nodes, 2))
        if gr.components[a] != gr.components[b] or a == b:
            continue
        (ref, ref_expanded), (cost, expanded, chain) = _searched_as_plan_map(pl, prep, a, b, map_planner.MAP_CORRIDOR)
        assert cost == pytest.approx(ref, rel=1e-12), (a, b, cost / ref)
        assert chain[0] == a and chain[-1] == b
        checked += 1
        fewer += expanded < ref_expanded
    assert fewer >= used                # the corridor is used, not only the fallback or the skip


def test_with_costs_the_planner_searches_the_whole_graph():
    # the blocks know lengths only: on Nav2's cramped sandbox with its inflation costs (cost_weight 4), a corridor
    # weighted by the blocks' least conformal factors gave paths up to 15 % dearer (docs/DESIGN.md); plan_map runs
    # none there
    pl = MetricPlanner.load(cost_weight=4.0)
    prep = pl.prepare_map(load_map(SANDBOX), robot_radius=0.2)
    assert prep.lnrho is not None
    lat, rng = prep.lattice, np.random.default_rng(11)
    nodes = np.flatnonzero(prep.graph.bits != 0)
    checked = 0
    while checked < 8:
        a, b = (int(x) for x in rng.choice(nodes, 2))
        if prep.graph.components[a] != prep.graph.components[b] or a == b:
            continue
        r = pl.plan_map(prep, lat.half_points[a], lat.half_points[b])
        (_, ref_expanded), _ = _searched_as_plan_map(pl, prep, a, b, None)
        assert r.success and r.expanded == ref_expanded
        checked += 1


def test_a_wall_inside_blocks_falls_back_to_the_whole_graph():
    # a one-cell wall at y = 2.5 m with a gap at its far end, a box below its left end that the route must go round
    # (so the route is a detour and the corridor is used), a robot of 1 cm: the blocks that straddle the thin wall
    # hold nodes of both sides, so the block route goes through it and the corridor holds no path
    occ = np.zeros((100, 200), dtype=np.int8)
    occ[50, :190] = 100
    occ[32:49, :40] = 100
    m = OccupancyMap(occ, 0.05, (0.0, 0.0, 0.0))
    pl = MetricPlanner.load(cost_weight=0.0)
    prep = pl.prepare_map(m, robot_radius=0.01)
    gr, lat = prep.graph, prep.lattice
    node = lambda p: int(np.argmin(np.sum((lat.half_points - np.asarray(p)) ** 2, axis=1)))
    a, b = node((1.0, 4.0)), node((1.0, 1.0))
    allowed = gr.routes.corridor(a, b, *map_planner.MAP_CORRIDOR)
    assert allowed is not None and not allowed[gr.routes.block_of(node((9.75, 2.6)))]    # not the gap's block
    ref, ref_expanded, _ = gr.search(prep.g, prep.weight, a, b, prep.lambda_min)
    cost, expanded, chain = gr.search(prep.g, prep.weight, a, b, prep.lambda_min, None, map_planner.MAP_CORRIDOR)
    assert cost == pytest.approx(ref, rel=1e-12) and cost > 15.0       # round the thin wall's far end
    assert expanded > ref_expanded                                      # the corridor's search, then the whole
    r = pl.plan_map(prep, (1.0, 1.0), (1.0, 4.0))
    assert r.success and r.clearance > 0 and r.length > 15.0


def test_no_corridor_where_the_route_is_straight():
    m = OccupancyMap(np.zeros((120, 160), dtype=np.int8), 0.05, (0.0, 0.0, 0.0))
    pl = MetricPlanner.load(cost_weight=0.0)
    prep = pl.prepare_map(m, robot_radius=0.2)
    lat = prep.lattice
    node = lambda p: int(np.argmin(np.sum((lat.half_points - np.asarray(p)) ** 2, axis=1)))
    assert prep.graph.routes.corridor(node((1.0, 1.0)), node((7.0, 5.0))) is None
