"""The collision checker of a map's search graph (compiled): no edge passes through a blocked cell.

Nav2's inscribed-radius convention: every blocked cell is a square, grown by ``robot_radius``. A cell
is *unsafe* when its square may come within robot_radius + margin of a blocked square: the distance
between the centres (Euclidean distance transform) is at most that plus √2 resolution, so no cell
that is really within reach is missed (a conservative test; it may also mark cells up to 1.4 cells
farther). An edge is removed when the segment passes through an unsafe cell: the cells it visits are
enumerated exactly (a grid traversal that also takes both cells at a corner). The returned path is
then checked against the exact geometry (``world.grid_geometry``), which has the last word.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit
from ..world.cover_kernel import squared_edt
from .lattice import Lattice


def unsafe_cells(blocked: np.ndarray, resolution: float, clearance: float) -> np.ndarray:
    """bool (H, W): cells whose square may lie within ``clearance`` metres of a blocked square (blocked ones too).
    The distance between centres is ``world.cover_kernel.squared_edt`` (compiled; the values of scipy's
    ``distance_transform_edt``, which this used before, at a fifth of its time)."""
    if not blocked.any():
        return np.zeros(blocked.shape, dtype=bool)
    return _within(squared_edt(np.array(blocked, dtype=bool, order="C")), float(resolution),   # one signature
                   float(clearance) + math.sqrt(2.0) * float(resolution))


@njit
def _within(d2, res, limit):
    """sqrt(d2) * res <= limit per cell (d2 >= 0), with the float operations of the numpy expression."""
    H, W = d2.shape
    out = np.empty((H, W), dtype=np.bool_)
    for i in range(H):
        for j in range(W):
            out[i, j] = d2[i, j] >= 0 and math.sqrt(float(d2[i, j])) * res <= limit
    return out


@njit
def _segment_hits(unsafe, x0, y0, x1, y1):
    """True when the segment (cell coordinates: cell (i, j) is [j, j+1) x [i, i+1)) meets an unsafe cell or
    leaves the grid."""
    H, W = unsafe.shape
    # a point on the grid's far edge belongs to the last cell (the map rectangle is closed)
    j, i = min(int(math.floor(x0)), W - 1) if x0 <= W else W, min(int(math.floor(y0)), H - 1) if y0 <= H else H
    jt, it = min(int(math.floor(x1)), W - 1) if x1 <= W else W, min(int(math.floor(y1)), H - 1) if y1 <= H else H
    dx, dy = x1 - x0, y1 - y0
    sj = 1 if dx > 0 else -1
    si = 1 if dy > 0 else -1
    tdx = abs(1.0 / dx) if dx != 0 else np.inf
    tdy = abs(1.0 / dy) if dy != 0 else np.inf
    tx = ((j + 1 - x0) if dx > 0 else (x0 - j)) * tdx if dx != 0 else np.inf
    ty = ((i + 1 - y0) if dy > 0 else (y0 - i)) * tdy if dy != 0 else np.inf
    steps = abs(jt - j) + abs(it - i) + 2
    for _ in range(steps):
        if i < 0 or i >= H or j < 0 or j >= W or unsafe[i, j]:
            return True
        if j == jt and i == it:
            return False
        if abs(tx - ty) < 1e-12:              # through a corner: both side cells count
            for ci, cj in ((i + si, j), (i, j + sj)):
                if 0 <= ci < H and 0 <= cj < W and unsafe[ci, cj]:
                    return True
            i += si
            j += sj
            tx += tdx
            ty += tdy
        elif tx < ty:
            j += sj
            tx += tdx
        else:
            i += si
            ty += tdy
    return False


@njit
def _raster_guard(unsafe, res, ox, oy, nx, ny, xmin, ymin, hx, hy, dj, di, mirror, positive):
    """(ny*nx, D) True where the edge's segment meets an unsafe cell (both directions of each edge)."""
    D = dj.shape[0]
    H, W = unsafe.shape
    bad = np.zeros((nx * ny, D), dtype=np.bool_)
    # a node whose edges' bounding box, grown by a cell, lies in the grid and holds no unsafe cell keeps every
    # edge (the traversal visits only cells of that box): one look-up in the prefix sums instead of D traversals
    dj_lo, dj_hi, di_lo, di_hi = 0, 0, 0, 0
    for k in positive:
        dj_lo, dj_hi = min(dj_lo, dj[k]), max(dj_hi, dj[k])
        di_lo, di_hi = min(di_lo, di[k]), max(di_hi, di[k])
    # prefix sums over the cells round the lattice only (rows q0.., columns p0..); boxes outside: no fast path
    q0 = min(max(int(math.floor((ymin - oy) / res)) - 2, 0), H)
    q1 = min(max(int(math.floor((ymin + (ny - 1) * hy - oy) / res)) + 3, q0), H)
    p0 = min(max(int(math.floor((xmin - ox) / res)) - 2, 0), W)
    p1 = min(max(int(math.floor((xmin + (nx - 1) * hx - ox) / res)) + 3, p0), W)
    csum = np.zeros((q1 - q0 + 1, p1 - p0 + 1), dtype=np.int32)
    for ci in range(q1 - q0):
        for cj in range(p1 - p0):
            csum[ci + 1, cj + 1] = csum[ci, cj + 1] + csum[ci + 1, cj] - csum[ci, cj] + \
                (1 if unsafe[q0 + ci, p0 + cj] else 0)
    for i in range(ny):
        for j in range(nx):
            ax, ay = (xmin + j * hx - ox) / res, (ymin + i * hy - oy) / res
            c0 = int(math.floor((xmin + (j + dj_lo) * hx - ox) / res)) - 1
            c1 = int(math.floor((xmin + (j + dj_hi) * hx - ox) / res)) + 1
            r0 = int(math.floor((ymin + (i + di_lo) * hy - oy) / res)) - 1
            r1 = int(math.floor((ymin + (i + di_hi) * hy - oy) / res)) + 1
            if c0 >= p0 and r0 >= q0 and c1 < p1 and r1 < q1:
                r0, r1, c0, c1 = r0 - q0, r1 - q0, c0 - p0, c1 - p0
                if csum[r1 + 1, c1 + 1] - csum[r0, c1 + 1] - csum[r1 + 1, c0] + csum[r0, c0] == 0:
                    continue
            for k in positive:
                ti, tj = i + di[k], j + dj[k]
                if ti < 0 or ti >= ny or tj < 0 or tj >= nx:
                    continue
                bx, by = (xmin + tj * hx - ox) / res, (ymin + ti * hy - oy) / res
                if _segment_hits(unsafe, ax, ay, bx, by):
                    bad[i * nx + j, k] = True
                    bad[ti * nx + tj, mirror[k]] = True
    return bad


def raster_guarded_edges(lat: Lattice, unsafe: np.ndarray, resolution: float, origin) -> np.ndarray:
    """(nodes, D) mask of the edges whose segment meets an unsafe cell."""
    xmin, _, ymin, _ = lat.bounds
    return _raster_guard(unsafe, float(resolution), float(origin[0]), float(origin[1]), lat.nx, lat.ny, float(xmin),
                         float(ymin), lat.hx, lat.hy, lat.dj, lat.di, lat.mirror, lat.positive)


# ---------------------------------------------------------------------------- exact clearance (compiled)
# The same quantity as ``world.grid_geometry.GridGeometry.polyline_clearance`` (exact distance from a polyline
# to the blocked squares, minus the robot radius; test/core/test_map_collision.py compares the two), computed in
# one compiled call instead of a numpy call per segment piece.

@njit
def _box_distance(px, py, x0, x1, y0, y1):
    dx = max(max(x0 - px, px - x1), 0.0)
    dy = max(max(y0 - py, py - y1), 0.0)
    return math.sqrt(dx * dx + dy * dy)


@njit
def _point_segment(px, py, ax, ay, bx, by):
    vx, vy = bx - ax, by - ay
    L2 = vx * vx + vy * vy
    t = 0.0
    if L2 > 0.0:
        t = min(max(((px - ax) * vx + (py - ay) * vy) / L2, 0.0), 1.0)
    ex, ey = ax + t * vx - px, ay + t * vy - py
    return math.sqrt(ex * ex + ey * ey)


@njit
def _segment_box(ax, ay, bx, by, x0, x1, y0, y1):
    """Exact distance from segment [a, b] to the closed box: 0 if they meet (slab test), else the least of the
    endpoint-to-box and corner-to-segment distances (attained at a vertex of one of two disjoint convex sets)."""
    lo, hi = 0.0, 1.0
    meet = True
    for p, q, l, h in ((ax, bx - ax, x0, x1), (ay, by - ay, y0, y1)):
        if q == 0.0:
            if p < l or p > h:
                meet = False
        else:
            t1, t2 = (l - p) / q, (h - p) / q
            lo = max(lo, min(t1, t2))
            hi = min(hi, max(t1, t2))
    if meet and lo <= hi:
        return 0.0
    d = min(_box_distance(ax, ay, x0, x1, y0, y1), _box_distance(bx, by, x0, x1, y0, y1))
    d = min(d, _point_segment(x0, y0, ax, ay, bx, by))
    d = min(d, _point_segment(x1, y0, ax, ay, bx, by))
    d = min(d, _point_segment(x0, y1, ax, ay, bx, by))
    d = min(d, _point_segment(x1, y1, ax, ay, bx, by))
    return d


@njit
def _cell_lo(v, origin, res, n):
    return max(int(math.floor((v - origin) / res)) - 1, 0)


@njit
def _cell_hi(v, origin, res, n):
    return min(int(math.floor((v - origin) / res)) + 1, n - 1)


@njit
def _piece_distance(boundary, res, ox, oy, ax, ay, bx, by, limit):
    """Exact distance from [a, b] to the boundary squares when it is < limit, else some value >= limit. The
    search box (the segment's bounding box grown by R, one cell of slack) grows until the nearest square found
    lies within R, R reaches ``limit`` or the box covers the grid (as ``GridGeometry._piece``)."""
    H, W = boundary.shape
    R = 2.0 * res
    xlo, xhi, ylo, yhi = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
    while True:
        Rq = min(R, limit)
        i0, i1 = _cell_lo(ylo - Rq, oy, res, H), _cell_hi(yhi + Rq, oy, res, H)
        j0, j1 = _cell_lo(xlo - Rq, ox, res, W), _cell_hi(xhi + Rq, ox, res, W)
        whole = i0 == 0 and j0 == 0 and i1 == H - 1 and j1 == W - 1
        dmin = np.inf
        for i in range(i0, i1 + 1):
            y0 = oy + i * res
            for j in range(j0, j1 + 1):
                if boundary[i, j]:
                    x0 = ox + j * res
                    d = _segment_box(ax, ay, bx, by, x0, x0 + res, y0, y0 + res)
                    if d < dmin:
                        dmin = d
        if dmin <= Rq or whole or Rq >= limit:
            return dmin
        R = dmin if dmin < np.inf else R * 4.0


@njit
def _piece_within(boundary, res, ox, oy, ax, ay, bx, by, r):
    """Whether a boundary square lies within r of [a, b]: ``_piece_distance(...) <= r``, in one box (the
    segment's bounding box grown by r, one cell of slack) with an early exit; a square is measured exactly only
    when its centre lies within r + res/sqrt(2) of the segment (else no point of it is within r)."""
    H, W = boundary.shape
    i0, i1 = _cell_lo(min(ay, by) - r, oy, res, H), _cell_hi(max(ay, by) + r, oy, res, H)
    j0, j1 = _cell_lo(min(ax, bx) - r, ox, res, W), _cell_hi(max(ax, bx) + r, ox, res, W)
    vx, vy = bx - ax, by - ay
    L2 = vx * vx + vy * vy
    inv = 1.0 / L2 if L2 > 0.0 else 0.0
    half = 0.5 * res
    reach = (r + half * math.sqrt(2.0)) * (1.0 + 1e-9) + 1e-12 * res    # conservative under rounding
    reach2 = reach * reach
    for i in range(i0, i1 + 1):
        y0 = oy + i * res
        for j in range(j0, j1 + 1):
            if boundary[i, j]:
                x0 = ox + j * res
                cx, cy = x0 + half, y0 + half
                t = min(max(((cx - ax) * vx + (cy - ay) * vy) * inv, 0.0), 1.0)
                dx, dy = ax + t * vx - cx, ay + t * vy - cy
                if dx * dx + dy * dy <= reach2 and _segment_box(ax, ay, bx, by, x0, x0 + res, y0, y0 + res) <= r:
                    return True
    return False


@njit
def _in_blocked(blocked, res, ox, oy, px, py):
    """The point lies on or inside a blocked square (the 3 x 3 cells round the one it falls in)."""
    H, W = blocked.shape
    fi, fj = (py - oy) / res, (px - ox) / res
    if not (-2.0 <= fi <= H + 2.0 and -2.0 <= fj <= W + 2.0):
        return False
    ci, cj = int(math.floor(fi)), int(math.floor(fj))
    for i in range(ci - 1, ci + 2):
        for j in range(cj - 1, cj + 2):
            if 0 <= i < H and 0 <= j < W and blocked[i, j]:
                x0, y0 = ox + j * res, oy + i * res
                if x0 <= px <= x0 + res and y0 <= py <= y0 + res:
                    return True
    return False


@njit
def _polyline_distance(blocked, boundary, res, ox, oy, path, piece):
    """Exact distance from the polyline (N, 2) to the blocked squares (0 when it touches one), +inf if none."""
    N = path.shape[0]
    for k in range(N):
        if _in_blocked(blocked, res, ox, oy, path[k, 0], path[k, 1]):
            return 0.0
    best = np.inf
    if N == 1:
        return _piece_distance(boundary, res, ox, oy, path[0, 0], path[0, 1], path[0, 0], path[0, 1], np.inf)
    for k in range(N - 1):
        ax, ay, bx, by = path[k, 0], path[k, 1], path[k + 1, 0], path[k + 1, 1]
        n = max(1, int(math.ceil(math.sqrt((bx - ax) ** 2 + (by - ay) ** 2) / piece)))
        for p in range(n):
            f0, f1 = p / n, (p + 1) / n
            px0, py0 = ax + (bx - ax) * f0, ay + (by - ay) * f0
            px1, py1 = (ax + (bx - ax) * f1, ay + (by - ay) * f1) if p + 1 < n else (bx, by)
            best = min(best, _piece_distance(boundary, res, ox, oy, px0, py0, px1, py1, best))
            if best == 0.0:
                return 0.0
    return best


def polyline_clearance(grid, path, robot_radius: float) -> float:
    """Exact clearance of a polyline (N, 2) against ``grid`` (a ``world.grid_geometry.GridGeometry``): the
    distance to the nearest blocked square minus ``robot_radius`` (-robot_radius when it touches one, +inf when
    nothing is blocked), the value of ``grid.polyline_clearance``, compiled."""
    P = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    if not grid.any_blocked or len(P) == 0:
        return math.inf
    ox, oy = grid.origin
    d = _polyline_distance(grid.blocked, grid.boundary, float(grid.resolution), float(ox), float(oy), P,
                           32.0 * float(grid.resolution))
    return float(d) - float(robot_radius)


@njit
def _segments_within(blocked, boundary, res, ox, oy, path, r, out):
    for k in range(path.shape[0] - 1):
        ax, ay, bx, by = path[k, 0], path[k, 1], path[k + 1, 0], path[k + 1, 1]
        out[k] = _in_blocked(blocked, res, ox, oy, ax, ay) or _in_blocked(blocked, res, ox, oy, bx, by) or \
            _piece_within(boundary, res, ox, oy, ax, ay, bx, by, r)


def segments_within(grid, path, robot_radius: float) -> np.ndarray:
    """(N - 1,) bool: segment k of the polyline (N, 2) comes within ``robot_radius`` of a blocked square of
    ``grid`` or touches one, i.e. its ``polyline_clearance`` as a two-point path is <= 0; compiled."""
    P = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    out = np.zeros(max(len(P) - 1, 0), dtype=np.bool_)
    if grid.any_blocked and len(P) > 1:
        ox, oy = grid.origin
        _segments_within(grid.blocked, grid.boundary, float(grid.resolution), float(ox), float(oy), P,
                         float(robot_radius), out)
    return out


@njit
def _points_within(blocked, boundary, res, ox, oy, pts, r, out):
    for k in range(pts.shape[0]):
        px, py = pts[k, 0], pts[k, 1]
        out[k] = _in_blocked(blocked, res, ox, oy, px, py) or \
            _piece_distance(boundary, res, ox, oy, px, py, px, py, r + res) <= r


def points_within(grid, points, robot_radius: float) -> np.ndarray:
    """(N,) bool: each point lies within ``robot_radius`` of a blocked square of ``grid`` or on one, i.e. its
    ``polyline_clearance`` as a one-point path is <= 0; vectorised over the points (the search stops once the
    answer is known)."""
    P = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    out = np.zeros(len(P), dtype=np.bool_)
    if grid.any_blocked and len(P):
        ox, oy = grid.origin
        _points_within(grid.blocked, grid.boundary, float(grid.resolution), float(ox), float(oy), P,
                       float(robot_radius), out)
    return out


# ---------------------------------------------------------------------------- graph components (compiled)
@njit
def _components(removed, nx, ny, dj, di):
    N, D = removed.shape
    label = np.full(N, -1, dtype=np.int32)
    stack = np.empty(N, dtype=np.int64)
    c = 0
    for s in range(N):
        if label[s] >= 0:
            continue
        label[s] = c
        stack[0] = s
        top = 1
        while top > 0:
            top -= 1
            u = stack[top]
            i, j = u // nx, u % nx
            for k in range(D):
                ti, tj = i + di[k], j + dj[k]
                if removed[u, k] or ti < 0 or ti >= ny or tj < 0 or tj >= nx:
                    continue
                v = ti * nx + tj
                if label[v] < 0:
                    label[v] = c
                    stack[top] = v
                    top += 1
        c += 1
    return label


def graph_components(lat: Lattice, removed: np.ndarray) -> np.ndarray:
    """(nodes,) int32 connected-component label of every node of the graph whose edges are the lattice offsets
    inside the grid minus ``removed`` (symmetric). A node without edges is a component of its own."""
    return _components(removed, lat.nx, lat.ny, lat.dj, lat.di)
