"""Tests for the exact tangent-visibility-graph shortest path (metric_planner_ros.core.world.exact)."""
import math
import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from metric_planner_ros.core.world.exact import shortest_path, shortest_path_length

BOUNDS = (-1.5, 1.5, -1.5, 1.5)
START, GOAL = (-1.0, -1.0), (1.0, 1.0)


# ---------------------------------------------------------------------------- helpers
def clearance(path, discs):
    """Min over polyline segments and discs of (distance to centre - radius)."""
    discs = np.asarray(discs, dtype=float).reshape(-1, 3)
    if len(discs) == 0:
        return math.inf
    a, b = path[:-1], path[1:]
    best = math.inf
    for x, y, r in discs:
        c = np.array([x, y])
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        t = np.where(L2 > 0, np.einsum("ij,ij->i", c - a, ab) / np.where(L2 > 0, L2, 1), 0.0)
        q = a + np.clip(t, 0, 1)[:, None] * ab
        best = min(best, float(np.min(np.hypot(*(q - c).T)) - r))
    return best


def polyline_length(path):
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def in_bounds(path, bounds, tol=1e-9):
    xmin, xmax, ymin, ymax = bounds
    return bool(np.all(path[:, 0] >= xmin - tol) and np.all(path[:, 0] <= xmax + tol)
                and np.all(path[:, 1] >= ymin - tol) and np.all(path[:, 1] <= ymax + tol))


def grid_path_length(start, goal, discs, bounds, h=0.02):
    """16-connected grid Dijkstra with discs inflated by a margin that makes every grid edge
    between free nodes collision-free for the *original* discs (each point of an edge of length
    L lies within L/2 of an endpoint; the longest edge is h*sqrt(5)).  The result is therefore
    the length of a genuinely feasible path: an upper bound on the exact length."""
    xmin, xmax, ymin, ymax = bounds
    nx = int(round((xmax - xmin) / h)) + 1
    ny = int(round((ymax - ymin) / h)) + 1
    xs = xmin + h * np.arange(nx)
    ys = ymin + h * np.arange(ny)
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    margin = 0.5 * h * math.sqrt(5.0) + 1e-6
    free = np.ones_like(X, dtype=bool)
    for x, y, r in np.asarray(discs, dtype=float).reshape(-1, 3):
        free &= np.hypot(X - x, Y - y) >= r + margin
    idx = np.arange(nx * ny).reshape(ny, nx)
    rows, cols, wts = [], [], []
    for di, dj in [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]:
        i0, i1 = max(0, -di), ny - max(0, di)
        j0, j1 = max(0, -dj), nx - max(0, dj)
        a = idx[i0:i1, j0:j1]
        b = idx[i0 + di:i1 + di, j0 + dj:j1 + dj]
        ok = free[i0:i1, j0:j1] & free[i0 + di:i1 + di, j0 + dj:j1 + dj]
        rows.append(a[ok])
        cols.append(b[ok])
        wts.append(np.full(int(ok.sum()), h * math.hypot(di, dj)))
    rows, cols, wts = map(np.concatenate, (rows, cols, wts))
    g = coo_matrix((wts, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    s = idx[int(round((start[1] - ymin) / h)), int(round((start[0] - xmin) / h))]
    t = idx[int(round((goal[1] - ymin) / h)), int(round((goal[0] - xmin) / h))]
    assert abs(xs[s % nx] - start[0]) < 1e-9 and abs(ys[t // nx] - goal[1]) < 1e-9
    d = dijkstra(g, directed=False, indices=s)
    return float(d[t])


def check_path(L, path, start, goal, discs, bounds=None):
    assert math.isfinite(L)
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2
    np.testing.assert_allclose(path[0], start, atol=1e-12)
    np.testing.assert_allclose(path[-1], goal, atol=1e-12)
    assert clearance(path, discs) >= -1e-6
    assert polyline_length(path) == pytest.approx(L, rel=1e-5, abs=1e-6)
    assert polyline_length(path) <= L + 1e-9  # vertices lie on the exact path: chords are shorter
    assert L >= math.dist(start, goal) - 1e-12
    if bounds is not None:
        assert in_bounds(path, bounds)


# ---------------------------------------------------------------------------- fixed cases
def test_training_scene_length():
    discs = [(0.0, 0.0, 0.3), (0.5, 0.5, 0.3)]
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    assert L == pytest.approx(2.9250, abs=1e-3)
    check_path(L, path, START, GOAL, discs, BOUNDS)
    assert shortest_path_length(START, GOAL, discs, BOUNDS) == L
    assert shortest_path(START, GOAL, discs)[0] == pytest.approx(L, abs=1e-12)  # bounds not active


@pytest.mark.parametrize("discs", [[], [(0.0, 1.0, 0.3)], [(-1.0, 1.0, 0.3), (1.0, -1.0, 0.4)]])
def test_unobstructed_is_straight_line(discs):
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    assert L == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)
    np.testing.assert_allclose(path, [START, GOAL])


@pytest.mark.parametrize("a,r", [(1.0, 0.3), (1.0, 0.9), (2.5, 1.0), (0.31, 0.3)])
def test_single_disc_formula(a, r):
    # two tangent segments of length sqrt(a^2 - r^2) plus the arc between the tangent points,
    # which sit at angle acos(r / a) from the start/goal directions: arc = r (pi - 2 acos(r / a)).
    expected = 2.0 * math.sqrt(a * a - r * r) + r * (math.pi - 2.0 * math.acos(r / a))
    discs = [(0.0, 0.0, r)]
    L, path = shortest_path((-a, 0.0), (a, 0.0), discs)
    assert L == pytest.approx(expected, rel=1e-12)
    check_path(L, path, (-a, 0.0), (a, 0.0), discs)


def test_start_on_rim():
    r = 0.3
    L, path = shortest_path((r, 0.0), (-1.0, 0.0), [(0.0, 0.0, r)])
    expected = r * (math.pi - math.acos(r)) + math.sqrt(1.0 - r * r)
    assert L == pytest.approx(expected, rel=1e-12)
    check_path(L, path, (r, 0.0), (-1.0, 0.0), [(0.0, 0.0, r)])


def test_two_discs_cross_tangent_corridor():
    # a gap between two discs straddling the diagonal: the path threads it, passing both rims
    r, gap = 0.3, 0.1
    off = (r + gap / 2) / math.sqrt(2.0)
    discs = [(-off, off, r), (off, -off, r)]
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    assert L == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)  # the gap contains the diagonal
    sh = 0.1 / math.sqrt(2.0)  # shift 0.1 across the diagonal: it now cuts disc 0
    discs = [(-off + sh, off - sh, r), (off + sh, -off - sh, r)]
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    check_path(L, path, START, GOAL, discs, BOUNDS)
    assert L > 2.0 * math.sqrt(2.0)
    assert L <= grid_path_length(START, GOAL, discs, BOUNDS, h=0.01) + 1e-9


@pytest.mark.parametrize("point", ["start", "goal"])
def test_terminal_inside_disc_is_inf(point):
    disc = (-1.0, -1.0, 0.2) if point == "start" else (1.0, 1.0, 0.2)
    L, path = shortest_path(START, GOAL, [disc, (0.0, 0.0, 0.3)], BOUNDS)
    assert L == math.inf and path.shape == (0, 2)


def test_terminal_outside_bounds_is_inf():
    L, path = shortest_path((-2.0, -1.0), GOAL, [], BOUNDS)
    assert L == math.inf and path.shape == (0, 2)


def test_wall_blocks_with_bounds():
    # overlapping discs along x = 0 spanning the bottom to the top edge of the bounds
    wall = [(0.0, y, 0.3) for y in np.arange(-1.5, 1.51, 0.5)]
    L, path = shortest_path(START, GOAL, wall, BOUNDS)
    assert L == math.inf and path.shape == (0, 2)
    L_free, path_free = shortest_path(START, GOAL, wall)  # without bounds: go round an end
    check_path(L_free, path_free, START, GOAL, wall)
    assert path_free[:, 1].max() > 1.5 or path_free[:, 1].min() < -1.5


def test_wall_with_gap_and_bounds():
    wall = [(0.0, y, 0.3) for y in (-1.5, -1.0, -0.5, 0.5, 1.0, 1.5)]  # a gap around y = 0
    L, path = shortest_path(START, GOAL, wall, BOUNDS)
    check_path(L, path, START, GOAL, wall, BOUNDS)
    assert L <= grid_path_length(START, GOAL, wall, BOUNDS) + 1e-9


def test_bounds_reject_edges_and_arcs():
    # disc straddles the bottom edge: the lower route (shorter without bounds) is forbidden
    disc = [(0.0, 0.2, 0.5)]
    b = (-1.5, 1.5, -0.2, 1.5)
    L_free, p_free = shortest_path((-1.0, 0.0), (1.0, 0.0), disc)
    assert p_free[:, 1].min() < -0.2
    L, path = shortest_path((-1.0, 0.0), (1.0, 0.0), disc, b)
    check_path(L, path, (-1.0, 0.0), (1.0, 0.0), disc, b)
    assert L > L_free
    # same as blocking the lower route with a second, overlapping disc instead of the bound
    blocker = disc + [(0.0, -0.8, 0.65)]
    assert L == pytest.approx(shortest_path((-1.0, 0.0), (1.0, 0.0), blocker)[0], abs=1e-9)
    # mirror image of going over (long side): reflect the scene
    L_mirror = shortest_path((-1.0, 0.0), (1.0, 0.0), [(0.0, -0.2, 0.5)], (-1.5, 1.5, -1.5, 0.2))[0]
    assert L == pytest.approx(L_mirror, abs=1e-12)


def test_arc_leaving_bounds_is_rejected():
    # bound cuts through the top of the disc only where an arc would go: the path must go below
    disc = [(0.0, 0.0, 0.5)]
    b = (-1.5, 1.5, -1.5, 0.45)
    L, path = shortest_path((-1.0, 0.1), (1.0, 0.1), disc, b)
    check_path(L, path, (-1.0, 0.1), (1.0, 0.1), disc, b)
    assert path[:, 1].min() < -0.45


@pytest.mark.parametrize("sep", [0.5, 0.25, 0.05])
def test_overlapping_discs(sep):
    # two r=0.3 discs across the diagonal overlapping: the arcs inside the lens are blocked
    u = np.array([1.0, -1.0]) / math.sqrt(2.0)
    discs = [(*(u * sep / 2), 0.3), (*(-u * sep / 2), 0.3)]
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    check_path(L, path, START, GOAL, discs, BOUNDS)
    assert L <= grid_path_length(START, GOAL, discs, BOUNDS, h=0.01) + 1e-9
    # the union is symmetric about the diagonal: path goes round one end, about as long as the
    # single-disc detour for a disc of the union's half-extent
    assert L > shortest_path(START, GOAL, [(0.0, 0.0, 0.3)])[0] - 1e-12


def test_contained_and_duplicate_discs():
    base = [(0.0, 0.0, 0.4)]
    L0 = shortest_path(START, GOAL, base)[0]
    assert shortest_path(START, GOAL, base + [(0.05, 0.0, 0.2)])[0] == pytest.approx(L0, abs=1e-12)
    assert shortest_path(START, GOAL, base + base)[0] == pytest.approx(L0, abs=1e-12)
    assert shortest_path(START, GOAL, base + [(0.1, 0.0, 0.3)])[0] == pytest.approx(L0, abs=1e-12)


def test_symmetry_and_rigid_invariance():
    rng = np.random.default_rng(3)
    discs = np.column_stack([rng.uniform(-0.8, 0.8, (4, 2)), rng.uniform(0.2, 0.35, 4)])
    s, g = np.array(START), np.array(GOAL)
    keep = [d for d in discs if math.dist(d[:2], s) > d[2] and math.dist(d[:2], g) > d[2]]
    L = shortest_path(s, g, keep)[0]
    assert shortest_path(g, s, keep)[0] == pytest.approx(L, abs=1e-9)
    th = 0.7
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    moved = [(*(R @ d[:2] + [3.0, -2.0]), d[2]) for d in keep]
    L2 = shortest_path(R @ s + [3.0, -2.0], R @ g + [3.0, -2.0], moved)[0]
    assert L2 == pytest.approx(L, abs=1e-9)


# ---------------------------------------------------------------------------- random scenes
def _random_scenes(count, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        k = int(rng.integers(1, 7))
        discs = []
        while len(discs) < k:
            x, y = rng.uniform(-0.8, 0.8, 2)
            r = rng.uniform(0.15, 0.4)
            if math.dist((x, y), START) > r + 0.05 and math.dist((x, y), GOAL) > r + 0.05:
                discs.append((float(x), float(y), float(r)))
        out.append(discs)
    return out


@pytest.mark.parametrize("discs", _random_scenes(24, seed=11))
def test_random_scene_against_grid(discs):
    L, path = shortest_path(START, GOAL, discs, BOUNDS)
    grid = grid_path_length(START, GOAL, discs, BOUNDS)
    if math.isfinite(grid):
        assert math.isfinite(L)
        assert L <= grid + 1e-9
        # a 16-connected grid path is at most a few percent longer than a continuous one; the
        # inflation margin can close narrow gaps, so only a loose consistency bound here
        assert grid <= 1.5 * L
    if math.isfinite(L):
        check_path(L, path, START, GOAL, discs, BOUNDS)
    else:
        assert not math.isfinite(grid)


def test_random_scenes_unbounded_waypoints_valid():
    for discs in _random_scenes(40, seed=5):
        L, path = shortest_path(START, GOAL, discs)
        check_path(L, path, START, GOAL, discs)


def test_speed_six_discs():
    discs = [(-0.5, -0.4, 0.3), (0.1, -0.6, 0.3), (0.6, -0.1, 0.3),
             (-0.6, 0.4, 0.3), (0.0, 0.1, 0.3), (0.4, 0.6, 0.3)]
    shortest_path(START, GOAL, discs, BOUNDS)
    times = []
    for _ in range(10):
        t0 = time.perf_counter()
        L, _ = shortest_path(START, GOAL, discs, BOUNDS)
        times.append(time.perf_counter() - t0)
    assert math.isfinite(L)
    assert float(np.median(times)) < 0.05
