import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from metric_planner_ros.core.world.grid_geometry import (GridGeometry, point_blocked, points_grid_clearance,
                                                         polyline_grid_clearance, segments_grid_clearance)
from metric_planner_ros.core.world.occupancy import MapError, OccupancyMap


def _point_segment(p, a, b):
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den == 0 else min(max(float((p - a) @ ab) / den, 0.0), 1.0)
    q = a + t * ab
    return math.hypot(p[0] - q[0], p[1] - q[1])


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _seg_seg(p1, p2, q1, q2):
    """Distance between two segments: 0 if they properly cross, else the endpoint-to-segment minimum."""
    d1, d2, d3, d4 = _cross(q1, q2, p1), _cross(q1, q2, p2), _cross(p1, p2, q1), _cross(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return 0.0
    return min(_point_segment(p1, q1, q2), _point_segment(p2, q1, q2), _point_segment(q1, p1, p2),
               _point_segment(q2, p1, p2))


def brute_distance(a, b, blocked, s, origin):
    """Distance from segment [a, b] to every blocked square, via its 4 edges (and containment of the endpoints)."""
    best = math.inf
    for i, j in zip(*np.nonzero(blocked)):
        x0, y0 = origin[0] + j * s, origin[1] + i * s
        x1, y1 = origin[0] + (j + 1) * s, origin[1] + (i + 1) * s
        if any(x0 <= p[0] <= x1 and y0 <= p[1] <= y1 for p in (a, b)):
            return 0.0
        c = [np.array(v) for v in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
        best = min(best, *(_seg_seg(a, b, c[k], c[(k + 1) % 4]) for k in range(4)))
    return best


def sampled_distance(a, b, blocked, s, origin, n=400):
    """Minimum over n points along the segment of the exact point-to-square distance (an upper bound)."""
    rows, cols = np.nonzero(blocked)
    x0, y0 = origin[0] + cols * s, origin[1] + rows * s
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = a + t * (b - a)
    dx = np.maximum(np.maximum(x0 - p[:, :1], p[:, :1] - (x0 + s)), 0.0)
    dy = np.maximum(np.maximum(y0 - p[:, 1:], p[:, 1:] - (y0 + s)), 0.0)
    return float(np.hypot(dx, dy).min())


grids = st.tuples(st.integers(0, 2 ** 32 - 1), st.integers(1, 16), st.integers(1, 16), st.floats(0.0, 0.6))


@settings(max_examples=300, deadline=None)
@given(grid=grids, s=st.sampled_from([1.0, 0.05, 0.3]), ox=st.floats(-20, 20).map(lambda v: round(v, 6)),
       oy=st.floats(-20, 20).map(lambda v: round(v, 6)), same=st.booleans(), rr=st.floats(0.0, 2.0),
       u=st.lists(st.floats(-0.3, 1.3).map(lambda v: round(v, 6)), min_size=4, max_size=4))
def test_segment_clearance_matches_brute_force(grid, s, ox, oy, u, same, rr):
    seed, h, w, p = grid
    blocked = np.random.default_rng(seed).random((h, w)) < p
    a = np.array([ox + u[0] * w * s, oy + u[1] * h * s])
    b = a.copy() if same else np.array([ox + u[2] * w * s, oy + u[3] * h * s])
    got = segments_grid_clearance(a[None], b[None], blocked, s, (ox, oy), robot_radius=rr * s)[0]
    if not blocked.any():
        assert got == math.inf
        return
    want = brute_distance(a, b, blocked, s, (ox, oy))
    assert got + rr * s == pytest.approx(want, abs=1e-9 * (1 + abs(ox) + abs(oy)))
    sampled = sampled_distance(a, b, blocked, s, (ox, oy))
    step = float(np.linalg.norm(b - a)) / 399
    assert got + rr * s <= sampled + 1e-9 and sampled <= got + rr * s + step / 2 + 1e-9


@settings(max_examples=60, deadline=None)
@given(grid=grids, n=st.integers(1, 8), data=st.data())
def test_polyline_is_the_minimum_over_its_segments(grid, n, data):
    seed, h, w, p = grid
    blocked = np.random.default_rng(seed).random((h, w)) < p
    coord = st.floats(-2, max(w, h) + 2).map(lambda v: round(v, 6))
    pts = np.array(data.draw(st.lists(st.tuples(coord, coord), min_size=n, max_size=n)))
    g = GridGeometry(blocked, 1.0, (0.0, 0.0))
    got = g.polyline_clearance(pts, 0.1)
    if not blocked.any():
        assert got == math.inf
    elif n == 1:
        assert got == pytest.approx(brute_distance(pts[0], pts[0], blocked, 1.0, (0, 0)) - 0.1, abs=1e-12)
        assert got == pytest.approx(g.point_clearance(pts, 0.1)[0], abs=1e-12)
    else:
        seg = g.segments_clearance(pts[:-1], pts[1:], 0.1)
        assert got == pytest.approx(seg.min(), abs=1e-12)
        assert got == pytest.approx(min(brute_distance(pts[k], pts[k + 1], blocked, 1.0, (0, 0))
                                        for k in range(n - 1)) - 0.1, abs=1e-9)


def one_cell(s=1.0, origin=(0.0, 0.0), shape=(3, 3), at=(1, 1)):
    b = np.zeros(shape, bool)
    b[at] = True
    return b, s, origin


def test_analytic_corner_and_edge_distances():
    b, s, o = one_cell()                                   # the square [1, 2] x [1, 2]
    # the line x + y = 6 passes the corner (2, 2) at 2 / sqrt(2); the foot (3, 3) is inside the segment
    d = segments_grid_clearance([[2.0, 4.0]], [[4.0, 2.0]], b, s, o)[0]
    assert d == pytest.approx(math.sqrt(2.0), abs=1e-12)
    # passing above the top edge at height 2.5
    assert segments_grid_clearance([[-5.0, 2.5]], [[5.0, 2.5]], b, s, o)[0] == pytest.approx(0.5, abs=1e-12)
    # through the square, touching only a corner, and along an edge: distance 0
    assert segments_grid_clearance([[0.0, 0.0], [1.0, 3.0], [0.0, 2.0]], [[3.0, 3.0], [3.0, 1.0], [5.0, 2.0]],
                                   b, s, o).tolist() == [0.0, 0.0, 0.0]
    # a corner is nearest, at an interior point of the segment: (2, 1) to [(3, 0), (0, -1)], foot (2.4, -0.2)
    a, e = np.array([3.0, 0.0]), np.array([0.0, -1.0])
    want = math.hypot(0.4, 1.2)
    assert want < min(_point_segment(c, a, e) for c in (np.array([1.0, 1.0]), np.array([1.0, 2.0]))) - 0.1
    assert segments_grid_clearance(a[None], e[None], b, s, o)[0] == pytest.approx(want, abs=1e-12)
    assert segments_grid_clearance([[-5.0, 2.5]], [[5.0, 2.5]], b, s, o, robot_radius=0.7)[0] == pytest.approx(-0.2)


def test_far_squares_and_long_segments_are_exact():
    b, s, o = one_cell(0.05, (-10.0, -10.0), (400, 400), (390, 7))   # one cell far from the path
    x0, y0 = -10.0 + 7 * 0.05, -10.0 + 390 * 0.05
    a, e = np.array([-9.0, -9.5]), np.array([9.9, -9.4])            # long: cut into pieces
    want = brute_distance(a, e, b, s, o)
    assert want > 15.0
    assert segments_grid_clearance(a[None], e[None], b, s, o)[0] == pytest.approx(want, abs=1e-9)
    mid = np.array([x0 + 0.025, y0 - 3.0])                            # nearest point in a middle piece
    a2, e2 = mid - [9.0, 0.0], mid + [9.0, 0.0]
    assert segments_grid_clearance(a2[None], e2[None], b, s, o)[0] == pytest.approx(3.0, abs=1e-9)


def test_segment_inside_a_solid_region_is_at_distance_zero():
    b = np.zeros((30, 30), bool)
    b[5:25, 5:25] = True                                   # interior cells are not boundary cells
    assert segments_grid_clearance([[12.0, 12.0]], [[18.0, 13.0]], b, 1.0, (0.0, 0.0))[0] == 0.0
    assert polyline_grid_clearance([[12.0, 12.0], [18.0, 13.0]], b, 1.0, (0.0, 0.0), robot_radius=0.3) == -0.3
    a, e = np.array([0.0, 0.0]), np.array([0.5, 29.0])                 # beside it: nearest at (5, 25)
    want = _point_segment(np.array([5.0, 25.0]), a, e)
    assert want < 5.0 - 0.5 * 25 / 29
    assert polyline_grid_clearance([a, e], b, 1.0, (0.0, 0.0)) == pytest.approx(want, abs=1e-12)


def test_empty_grid_and_empty_path():
    b = np.zeros((4, 4), bool)
    assert polyline_grid_clearance([[0.0, 0.0], [3.0, 3.0]], b, 1.0) == math.inf
    assert polyline_grid_clearance(np.zeros((0, 2)), np.ones((4, 4), bool), 1.0) == math.inf
    assert points_grid_clearance([[1.0, 1.0]], b, 1.0).tolist() == [math.inf]


def test_point_blocked_and_outside():
    b, s, o = one_cell(0.5, (1.0, 1.0), (4, 4), (0, 3))              # square [2.5, 3.0] x [1.0, 1.5]; map [1, 3]^2
    assert point_blocked([2.7, 1.2], b, s, o) == (True, False)
    assert point_blocked([2.5, 1.5], b, s, o) == (True, False)       # the closed square's corner
    assert point_blocked([2.75, 1.75], b, s, o, robot_radius=0.2) == (False, False)
    assert point_blocked([2.75, 1.75], b, s, o, robot_radius=0.25) == (True, False)  # closed: distance 0.25
    assert point_blocked([3.2, 1.2], b, s, o, robot_radius=0.25) == (True, True)     # off the map, near its edge
    assert point_blocked([0.0, 0.0], b, s, o) == (False, True)
    assert point_blocked([3.0, 3.0], b, s, o) == (False, False)      # the map rectangle is closed
    res = point_blocked(np.array([[2.7, 1.2], [1.2, 2.8], [5.0, 5.0]]), b, s, o, robot_radius=0.1)
    assert res.blocked.tolist() == [True, False, False] and res.outside.tolist() == [False, False, True]


@settings(max_examples=100, deadline=None)
@given(grid=grids, x=st.floats(-3, 19).map(lambda v: round(v, 6)), y=st.floats(-3, 19).map(lambda v: round(v, 6)),
       rr=st.floats(0.0, 3.0).map(lambda v: round(v, 6)))        # micro-metre inputs: the brute force stays exact
def test_point_blocked_agrees_with_brute_force(grid, x, y, rr):
    seed, h, w, p = grid
    blocked = np.random.default_rng(seed).random((h, w)) < p
    pt = np.array([x, y])
    d = brute_distance(pt, pt, blocked, 1.0, (0.0, 0.0))
    res = point_blocked(pt, blocked, 1.0, (0.0, 0.0), robot_radius=rr)
    assert res.blocked == (d <= rr)
    assert res.outside == (not (0 <= x <= w and 0 <= y <= h))


def test_from_map_and_validation():
    m = OccupancyMap(np.array([[0, 100], [-1, 0]], np.int8), 0.5, (1.0, 1.0, 0.0))
    g = GridGeometry.from_map(m)
    assert g.bounds == (1.0, 2.0, 1.0, 2.0)
    assert g.point_blocked([1.75, 1.25]).blocked and g.point_blocked([1.25, 1.75]).blocked   # unknown is blocked
    assert not g.point_blocked([1.25, 1.25]).blocked
    with pytest.raises(MapError) as e:
        g.polyline_clearance([[0.0, math.nan]])
    assert e.value.problems[0].field == "path"
    with pytest.raises(MapError):
        g.polyline_clearance([[0.0, 0.0]], robot_radius=-1.0)
    with pytest.raises(MapError):
        g.segments_clearance([[0.0, 0.0]], [[1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(MapError) as e:
        GridGeometry(np.zeros((2, 2), int), 0.0, (0.0, math.inf))
    assert {p.field for p in e.value.problems} == {"blocked", "resolution", "origin_xy"}
