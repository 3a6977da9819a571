"""The map planner's compiled collision helpers against their references: the exact clearance of a polyline
against world.grid_geometry (the same quantity, there in numpy), graph components against scipy; and the
map-planning behaviours built on them (entry nodes in one component, near-wall endpoints, a field scaled by a
constant)."""
import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from metric_planner_ros.core.plan.lattice import OFFSETS_16, Lattice
from metric_planner_ros.core.plan.map_collision import (graph_components, points_within, polyline_clearance,
                                                        segments_within)
from metric_planner_ros.core.research import maps
from metric_planner_ros.core.world.grid_geometry import GridGeometry
from metric_planner_ros.core.world.occupancy import OccupancyMap


def random_grid(rng, h=40, w=56, density=0.08):
    b = rng.random((h, w)) < density
    b[rng.integers(h), :] |= rng.random(w) < 0.7           # a wall with gaps
    return b


def random_geometry(rng):
    """A random grid's GridGeometry at a random resolution and origin, its resolution and origin, and a box
    (lo, hi) two cells round it."""
    res, origin = rng.choice([0.03, 0.05, 0.1]), tuple(rng.uniform(-500, 500, 2))
    b = random_grid(rng)
    H, W = b.shape
    lo, hi = np.array(origin) - 2 * res, np.array(origin) + np.array([W, H]) * res + 2 * res
    return GridGeometry(b, res, origin), res, origin, lo, hi


@pytest.mark.parametrize("seed", range(6))
def test_clearance_equals_grid_geometry(seed):
    rng = np.random.default_rng(seed)
    g, res, origin, lo, hi = random_geometry(rng)
    for n in (1, 2, 3, 8, 30):
        for _ in range(8):
            path = rng.uniform(lo, hi, (n, 2))
            if rng.random() < 0.3:            # points on cell corners and edges (the closed squares' boundary)
                path = np.array(origin) + np.round((path - np.array(origin)) / res * 2) / 2 * res
            for r in (0.0, 0.2):
                want = g.polyline_clearance(path, r)
                got = polyline_clearance(g, path, r)
                assert got == pytest.approx(want, abs=1e-12), (path, r)


@pytest.mark.parametrize("seed", range(4))
def test_piece_within_is_the_piece_distance_thresholded(seed):
    """The graph's edge test (``_piece_within``: one box, an early exit, a centre prefilter) decides exactly as
    the exact distance does, on short and long segments, ends on cell corners, radii round the distances met."""
    from metric_planner_ros.core.plan.map_collision import _piece_distance, _piece_within
    rng = np.random.default_rng(seed)
    g, res, origin, lo, hi = random_geometry(rng)
    bnd = g.boundary
    hits = misses = 0
    for _ in range(400):
        a = rng.uniform(lo, hi)
        b = a + rng.normal(0.0, rng.choice([0.5, 2.0, 6.0]) * res, 2)
        if rng.random() < 0.3:
            a, b = (np.array(origin) + np.round((q - np.array(origin)) / res * 2) / 2 * res for q in (a, b))
        d = _piece_distance(bnd, res, origin[0], origin[1], a[0], a[1], b[0], b[1], np.inf)
        for r in (0.0, d, d * (1 + 1e-12), max(d - 1e-12, 0.0), rng.uniform(0, 6 * res), 0.22):
            got = _piece_within(bnd, res, origin[0], origin[1], a[0], a[1], b[0], b[1], r)
            assert got == (d <= r), (a, b, r, d)
            hits, misses = hits + got, misses + (not got)
    assert hits > 100 and misses > 100


@pytest.mark.parametrize("seed", range(4))
def test_points_within_is_each_points_clearance_at_most_zero(seed):
    rng = np.random.default_rng(seed)
    g, res, origin, lo, hi = random_geometry(rng)
    pts = rng.uniform(lo, hi, (300, 2))
    pts[:100] = np.array(origin) + np.round((pts[:100] - np.array(origin)) / res * 2) / 2 * res   # corners, edges
    for r in (0.0, 0.2, 3.0):
        want = [polyline_clearance(g, p[None], r) <= 0 for p in pts]
        np.testing.assert_array_equal(points_within(g, pts, r), want)
        assert 0 < sum(want) < len(pts) or r == 3.0
    assert not points_within(GridGeometry(np.zeros((5, 5), bool), 0.1), pts, 0.2).any()


@pytest.mark.parametrize("seed", range(4))
def test_segments_within_is_each_segments_clearance_at_most_zero(seed):
    """The repair's per-segment test (``segments_within``) flags exactly the segments whose own clearance, as a
    two-point path, is <= 0: segments of many lengths, ends on cell corners and inside blocked squares."""
    rng = np.random.default_rng(seed)
    g, res, origin, lo, hi = random_geometry(rng)
    steps = rng.normal(0.0, 1.0, (200, 2)) * rng.choice([0.3, 2.0, 8.0], (200, 1)) * res
    path = np.array(rng.uniform(lo, hi)) + np.cumsum(steps, axis=0)
    path[::7] = np.array(origin) + np.round((path[::7] - np.array(origin)) / res * 2) / 2 * res   # corners, edges
    for r in (0.0, 0.2, rng.uniform(0, 3 * res)):
        want = [polyline_clearance(g, path[k:k + 2], r) <= 0 for k in range(len(path) - 1)]
        np.testing.assert_array_equal(segments_within(g, path, r), want)
        assert 0 < sum(want) < len(want)
    assert segments_within(g, path[:1], 0.2).shape == (0,)
    assert not segments_within(GridGeometry(np.zeros((5, 5), bool), 0.1), path, 0.2).any()


def test_clearance_of_touching_inside_and_empty():
    b = np.zeros((10, 10), bool)
    b[4, 4] = True                                # the square [0.4, 0.5] x [0.4, 0.5]
    g = GridGeometry(b, 0.1)
    assert polyline_clearance(g, [[0.0, 0.45], [1.0, 0.45]], 0.2) == -0.2          # straight through
    assert polyline_clearance(g, [[0.5, 0.0], [0.5, 1.0]], 0.0) == 0.0             # along its edge
    assert polyline_clearance(g, [[0.45, 0.45]], 0.1) == -0.1                       # a point inside
    assert polyline_clearance(g, [[0.8, 0.45], [0.8, 0.9]], 0.0) == pytest.approx(0.3)
    assert polyline_clearance(GridGeometry(np.zeros((5, 5), bool), 0.1), [[0, 0], [1, 1]], 0.2) == math.inf
    thick = np.zeros((20, 20), bool)
    thick[5:15, 5:15] = True                      # a segment that starts deep inside a thick block
    assert polyline_clearance(GridGeometry(thick, 0.1), [[1.0, 1.0], [1.0, 1.9]], 0.0) == 0.0


def test_components_match_scipy():
    rng = np.random.default_rng(3)
    lat = Lattice((0.0, 3.0, 0.0, 2.0), 16, 11, OFFSETS_16)
    step = lat.di * lat.nx + lat.dj
    i, j = np.divmod(np.arange(lat.size), lat.nx)
    removed = np.zeros((lat.size, len(lat.offsets)), bool)
    rows, cols = [], []
    for k in lat.positive:                        # one random flag per undirected edge, set at both ends
        ok = (i + lat.di[k] >= 0) & (i + lat.di[k] < lat.ny) & (j + lat.dj[k] >= 0) & (j + lat.dj[k] < lat.nx)
        u = np.flatnonzero(ok)
        cut = rng.random(len(u)) < 0.88
        removed[u[cut], k] = removed[u[cut] + step[k], lat.mirror[k]] = True
        rows.append(u[~cut]), cols.append(u[~cut] + step[k])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    n, want = connected_components(csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(lat.size,) * 2),
                                   directed=False)
    got = graph_components(lat, removed)
    assert n > 3 and len(np.unique(got)) == n
    assert len(set(zip(got.tolist(), want.tolist()))) == n                # the same partition


# ---------------------------------------------------------------------------- behaviours on maps
@pytest.fixture(scope="module")
def planner():
    from test_map_planner import invariant_planner
    return invariant_planner()


def test_a_query_whose_nearest_node_is_cut_off_is_answered(planner):
    # bench.maps found it: the goal's nearest safe node had every edge removed by the guard (a component of its
    # own), so the query (feasible: OMPL and pyastar2d solved it) failed with NO_VALID_PATH
    from test_map_planner import dense_clearance_ok
    m = maps.generate("warehouse", 1, width=380, height=720, resolution=0.05).with_(origin=(10000.0, -50.5, 0.0))
    prep = planner.prepare_map(m, robot_radius=0.2)
    a, b = np.array([10002.275, -48.925]), np.array([10015.875, -15.525])
    r = planner.plan_map(prep, a, b)
    assert r.success, r.message
    assert dense_clearance_ok(r.path, m, 0.2)


def test_an_endpoint_closer_to_a_wall_than_the_margin_is_usable(planner):
    from test_map_planner import dense_clearance_ok
    occ = np.zeros((40, 80), np.int8)
    occ[20:, 30:32] = 100                               # a wall from the top down to y = 1.0
    m = OccupancyMap(occ, 0.05, (0.0, 0.0, 0.0))
    prep = planner.prepare_map(m, robot_radius=0.2)
    goal = np.array([1.5 - 0.2 - 0.0005, 1.5])           # 0.5 mm outside the inflated wall (margin 2 mm)
    r = planner.plan_map(prep, [3.5, 1.5], goal)
    assert r.success, r.message
    assert 0 < r.clearance <= 0.0005 + 1e-12 and dense_clearance_ok(r.path, m, 0.2)


def test_a_field_scaled_by_a_constant_is_refined_alike(planner):
    # G and e^c G have the same geodesics; the smoother's fixed spring and penalty weights must not change that
    # (a uniformly saturated field once made every refined path cut through walls and be rejected)
    m = maps.generate("rooms", 2, width=200, height=140, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=0.2)
    from test_map_planner import free_points
    a, b = free_points(prep, np.random.default_rng(8), 2)
    plain = planner.plan_map(prep, a, b)
    prep.h[:, 0] += 25.0
    prep.h[:, 2] += 25.0
    try:
        scaled = planner.plan_map(prep, a, b)
    finally:
        prep.h[:, 0] -= 25.0
        prep.h[:, 2] -= 25.0
    assert plain.success and scaled.success and plain.refined and scaled.refined
    assert scaled.length == pytest.approx(plain.length, rel=1e-2)


@pytest.mark.parametrize("seed", range(4))
def test_unsafe_cells_match_scipy_distance_transform(seed):
    from scipy import ndimage
    from metric_planner_ros.core.plan.map_collision import unsafe_cells
    from metric_planner_ros.core.world.decompose import squared_edt
    rng = np.random.default_rng(seed)
    for _ in range(40):
        h, w = rng.integers(1, 45, 2)
        b = rng.random((h, w)) < rng.random() ** 2
        res, c = float(rng.choice([0.03, 0.05, 0.1])), float(rng.random() * 0.4)
        d2 = squared_edt(b)
        if b.any():
            ref = ndimage.distance_transform_edt(~b)
            assert np.array_equal(np.sqrt(d2.astype(float)), ref)
            assert np.array_equal(unsafe_cells(b, res, c), ref * res <= c + math.sqrt(2.0) * res)
        else:
            assert (d2 == -1).all() and not unsafe_cells(b, res, c).any()


@pytest.mark.parametrize("seed", range(4))
def test_raster_guard_removes_every_edge_through_an_unsafe_cell(seed):
    """Dense samples of every kept edge lie in safe cells inside the grid; the node fast path (a box of safe
    cells round a node keeps all its edges) never keeps an edge the traversal would remove for an unsafe cell."""
    from metric_planner_ros.core.plan.lattice import graph_shape
    from metric_planner_ros.core.plan.map_collision import raster_guarded_edges, unsafe_cells
    rng = np.random.default_rng(seed)
    for _ in range(6):
        h, w = rng.integers(8, 50, 2)
        res = float(rng.choice([0.03, 0.05]))
        ox, oy = rng.normal(0.0, 500.0, 2)
        b = rng.random((h, w)) < rng.random() * 0.05
        unsafe = unsafe_cells(b, res, 0.05)
        bounds = (ox, ox + w * res, oy, oy + h * res)
        nx, ny = graph_shape(bounds, 2 * res)
        lat = Lattice(bounds, nx, ny, OFFSETS_16)
        removed = raster_guarded_edges(lat, unsafe, res, (ox, oy))
        t = np.linspace(0.0, 1.0, 41)[1:-1]
        for k, (dj, di) in enumerate(lat.offsets):
            i, j = np.divmod(np.arange(lat.size), nx)
            ok = (i + di >= 0) & (i + di < ny) & (j + dj >= 0) & (j + dj < nx) & ~removed[:, k]
            a, c = lat.nodes[ok], lat.nodes[((i + di) * nx + (j + dj))[ok]]
            p = a[:, None] + t[None, :, None] * (c - a)[:, None]
            fi, fj = (p[..., 1] - oy) / res, (p[..., 0] - ox) / res
            assert ((fi > -1e-6) & (fi < h + 1e-6) & (fj > -1e-6) & (fj < w + 1e-6)).all()
            clear = (np.abs(fi - np.rint(fi)) > 1e-6) & (np.abs(fj - np.rint(fj)) > 1e-6)   # not on a grid line
            ci, cj = np.clip(np.floor(fi).astype(int), 0, h - 1), np.clip(np.floor(fj).astype(int), 0, w - 1)
            assert not (unsafe[ci, cj] & clear).any()
