"""The search graph of a map at the map's own resolution (compiled): every lattice point a node, implicit edges.

Nodes are the points of the map's field lattice (``plan.map_planner``: by default exactly the cell centres).
Nav2's inscribed-radius rule decides what the robot's centre may use, with the exact distance of the verification
(``plan.map_collision.polyline_clearance``):

* a node is *usable* when its distance to every blocked square (and extra disc) is greater than the robot radius
  r: at the cell centres this is the connectivity NavFn and Smac 2D search, so no passage they pass is missed;
* an edge (8 or 16 neighbours) is kept when both ends are usable and its segment is clear. The distance to a
  convex set along a segment of length L is at least sqrt(d² − L²/4) with d the smaller of its values at the
  ends (the closest pair of points has its foot within L/2 of an end), so an edge whose ends' distances satisfy
  d² > r² + L²/4 is clear without a test; the others (a thin band where the values fall just above r) are tested
  exactly (``map_collision._piece_within``). Axis edges between cell centres need no test at all: a square's
  distance along them is least at an end.

Distances come from ``cell_distance2``: the squared distance from each cell centre to the nearest blocked square,
exact within a band of K cells (a separable transform: per column the nearest blocked cell, then per row the
nearest square within K columns). Edge costs are not stored: the search (``astar``) computes each from G at its
two ends (trapezoid rule of Eq. (path_cost)) times the ends' conformal factors, so a new goal's windowed term
changes no graph array. The heuristic is the lattice's own free-space distance scaled like the Euclidean bound
of ``plan.search`` (``plan.heuristic``).
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit
from .heuristic import gauge_forms
from .map_collision import _piece_distance, _piece_within
from .route import BlockRoutes
from .search import _pop_root, _push_or_decrease, low_bit_index

_ALL_BLOCKS = np.zeros(0, dtype=np.bool_)
EXACT = 1.0 + 1e-9          # a distance must exceed r by this factor (the verification then sees clearance > 0)


@njit
def _cell_distance2(blocked, K):
    H, W = blocked.shape
    far = float(K + 1)
    col = np.empty((H, W))                    # per column: (distance to the nearest blocked cell - 1/2)², 0 inside
    for j in range(W):
        last = -1.0e9
        for i in range(H):
            if blocked[i, j]:
                last = float(i)
            col[i, j] = float(i) - last
        last = 1.0e9
        for i in range(H - 1, -1, -1):
            if blocked[i, j]:
                last = float(i)
            t = min(col[i, j], last - float(i), far)
            col[i, j] = 0.0 if t == 0.0 else (t - 0.5) * (t - 0.5)
    out = np.empty((H, W))
    lim = (K - 0.5) * (K - 0.5)
    for i in range(H):
        for j in range(W):
            best = col[i, j]
            for dj in range(1, K + 1):
                e = (dj - 0.5) * (dj - 0.5)
                if e >= best:
                    break
                if j - dj >= 0:
                    best = min(best, e + col[i, j - dj])
                if j + dj < W:
                    best = min(best, e + col[i, j + dj])
            out[i, j] = best if best <= lim else np.inf
    return out


def cell_distance2(blocked: np.ndarray, K: int) -> np.ndarray:
    """(H, W) float64: squared distance (in cells²) from each cell centre to the nearest blocked square, exact when
    it is at most (K − 1/2)², else +inf (0 in a blocked cell)."""
    return _cell_distance2(np.ascontiguousarray(blocked, dtype=np.bool_), int(K))


@njit
def _node_clearance(d2, i0, j0, res, mx, my, xmin, ymin, hx, hy, ox, oy, blocked, boundary, discs, band, out,
                    a0, a1, b0, b1):
    """Per lattice point (row-major my x mx) of rows a0..a1-1, columns b0..b1-1, its distance to the nearest blocked
    square and extra disc when below ``band``, else ``band`` (a lower bound); 0 outside the map. ``d2`` is
    ``cell_distance2`` of the cells from row i0, column j0 on (covering those points and a band round them)."""
    H, W = d2.shape
    MH, MW = blocked.shape
    for a in range(a0, a1):
        y = ymin + a * hy
        ci = int(math.floor((y - oy) / res)) - i0
        for b in range(b0, b1):
            x = xmin + b * hx
            cj = int(math.floor((x - ox) / res)) - j0
            if not (0 <= ci + i0 < MH and 0 <= cj + j0 < MW):     # outside the map: not for the robot
                out[a * mx + b] = 0.0
                continue
            ci_ = min(max(ci, 0), H - 1)
            cj_ = min(max(cj, 0), W - 1)
            cx, cy = ox + (cj_ + j0 + 0.5) * res, oy + (ci_ + i0 + 0.5) * res
            off = math.sqrt((x - cx) ** 2 + (y - cy) ** 2)
            v = d2[ci_, cj_]
            lb = (math.sqrt(v) * res if v < np.inf else band + off) - off     # 1-Lipschitz from the cell centre
            if lb < band and off > 1e-9 * res:          # off the centre (not by rounding): the exact distance
                lb = _piece_distance(boundary, res, ox, oy, x, y, x, y, np.inf)
                if _inside_blocked(blocked, res, ox, oy, x, y):
                    lb = 0.0
            out[a * mx + b] = min(lb, band)
    for k in range(discs.shape[0]):
        dx0, dy0, rho = discs[k, 0], discs[k, 1], discs[k, 2]
        reach = rho + band
        c0 = max(int(math.floor((dx0 - reach - xmin) / hx)), b0)
        c1 = min(int(math.ceil((dx0 + reach - xmin) / hx)), b1 - 1)
        r0 = max(int(math.floor((dy0 - reach - ymin) / hy)), a0)
        r1 = min(int(math.ceil((dy0 + reach - ymin) / hy)), a1 - 1)
        for a in range(r0, r1 + 1):
            y = ymin + a * hy
            for b in range(c0, c1 + 1):
                x = xmin + b * hx
                d = max(math.sqrt((x - dx0) ** 2 + (y - dy0) ** 2) - rho, 0.0)
                if d < out[a * mx + b]:
                    out[a * mx + b] = d


@njit
def _inside_blocked(blocked, res, ox, oy, x, y):
    H, W = blocked.shape
    i, j = int(math.floor((y - oy) / res)), int(math.floor((x - ox) / res))
    return 0 <= i < H and 0 <= j < W and blocked[i, j]


def graph_band(lat, robot_radius: float) -> float:
    """The distance below which ``node_clearance`` must be exact for ``MapGraph`` (its open-space threshold and the
    edge bound of its longest fine edge), plus a cell."""
    xmin, xmax, ymin, ymax = lat.bounds
    s = max((xmax - xmin) / (lat.mx - 1), (ymax - ymin) / (lat.my - 1))
    far = math.sqrt((robot_radius * EXACT) ** 2 + 2 * s * s) + math.sqrt(2.0) * s
    edge = math.sqrt((robot_radius * EXACT) ** 2 + 0.25 * (0.5 * lat.max_edge) ** 2)
    return max(far, edge) + s


def node_clearance(lat, d2, i0: int, j0: int, grid, discs: np.ndarray, band: float, out=None,
                   window=None) -> np.ndarray:
    """(my*mx,) float64, lattice order: each lattice point's distance to the blocked squares of ``grid`` (a
    ``world.grid_geometry.GridGeometry``) and to ``discs`` (M, 3), exact below ``band``, else ``band``; with
    ``window`` (rows a0..a1-1, columns b0..b1-1) only those points of ``out`` are written."""
    xmin, _, ymin, _ = lat.bounds
    ox, oy = grid.origin
    out = np.empty(lat.mx * lat.my) if out is None else out
    a0, a1, b0, b1 = (0, lat.my, 0, lat.mx) if window is None else window
    hx, hy = (lat.bounds[1] - xmin) / (lat.mx - 1), (lat.bounds[3] - ymin) / (lat.my - 1)
    _node_clearance(d2, int(i0), int(j0), float(grid.resolution), lat.mx, lat.my, float(xmin), float(ymin), hx, hy,
                    float(ox), float(oy), grid.blocked, grid.boundary,
                    np.ascontiguousarray(np.asarray(discs, float).reshape(-1, 3)), float(band), out,
                    int(a0), int(a1), int(b0), int(b1))
    return out


@njit
def _segment_disc_distance(ax, ay, bx, by, cx, cy):
    vx, vy = bx - ax, by - ay
    L2 = vx * vx + vy * vy
    t = 0.0
    if L2 > 0.0:
        t = min(max(((cx - ax) * vx + (cy - ay) * vy) / L2, 0.0), 1.0)
    return math.sqrt((ax + t * vx - cx) ** 2 + (ay + t * vy - cy) ** 2)


@njit
def _edge_bits(clear, r, mx, my, xmin, ymin, hx, hy, dj, di, res, ox, oy, boundary, discs, bits, a0, a1, b0, b1):
    """Write into ``bits`` (uint32 per node) the fine edges of the nodes of rows a0..a1-1, columns b0..b1-1: bit k
    set when the edge along offset k is kept (module docstring). Each end sets its own bit, so the graph is
    symmetric wherever both ends are written."""
    rr = r * EXACT
    D = dj.shape[0]
    L2 = np.empty(D)
    for k in range(D):
        L2[k] = (dj[k] * hx) ** 2 + (di[k] * hy) ** 2
    for a in range(a0, a1):
        for b in range(b0, b1):
            u = a * mx + b
            out = np.uint32(0)
            cu = clear[u]
            if cu > rr:
                for k in range(D):
                    ta, tb = a + di[k], b + dj[k]
                    if ta < 0 or ta >= my or tb < 0 or tb >= mx:
                        continue
                    cv = clear[ta * mx + tb]
                    if not cv > rr:
                        continue
                    m = min(cu, cv)
                    ok = m * m > rr * rr + 0.25 * L2[k]
                    if not ok:
                        ax, ay = xmin + b * hx, ymin + a * hy
                        bx, by = xmin + tb * hx, ymin + ta * hy
                        ok = not _piece_within(boundary, res, ox, oy, ax, ay, bx, by, rr)
                        for q in range(discs.shape[0]):
                            if not ok:
                                break
                            ok = _segment_disc_distance(ax, ay, bx, by, discs[q, 0], discs[q, 1]) - discs[q, 2] > rr
                    if ok:
                        out |= np.uint32(1) << np.uint32(k)
            bits[u] = out


@njit
def _multiresolution(fine, clear, far, mx, my, dj, di, D, out, a0, a1, b0, b1):
    """Write into ``out`` the edges the search runs on for the nodes of rows a0..a1-1, columns b0..b1-1, from the
    fine edges ``fine`` (offsets 0..D-1): in open space (clearance > ``far``) the nodes of even row and column
    joined by jumps of twice each offset (bits D..2D-1), elsewhere every node with its fine edges; a far node next
    to a near one keeps its fine edges too (the interface). ``near`` is read 4 nodes and ``keep`` 2 nodes round
    the window (an edge's far end, two nodes away)."""
    pad = 4
    r0, r1, c0, c1 = max(a0 - pad, 0), min(a1 + pad, my), max(b0 - pad, 0), min(b1 + pad, mx)
    w = c1 - c0
    near = np.zeros((r1 - r0) * w, dtype=np.bool_)
    for a in range(r0, r1):
        for b in range(c0, c1):
            u = a * mx + b
            near[(a - r0) * w + b - c0] = fine[u] != 0 and not clear[u] > far
    keep = near.copy()               # and the interface: far nodes with a fine edge to a near one, found from the
    k0, k1, l0, l1 = max(a0 - 2, 0), min(a1 + 2, my), max(b0 - 2, 0), min(b1 + 2, mx)    # near ends (fewer)
    for va in range(r0, r1):
        for vb in range(c0, c1):
            if not near[(va - r0) * w + vb - c0]:
                continue
            for k in range(D):                   # u = v - offset k, whose edge k would end at v
                a, b = va - di[k], vb - dj[k]
                if k0 <= a < k1 and l0 <= b < l1 and fine[a * mx + b] & (np.uint32(1) << np.uint32(k)):
                    keep[(a - r0) * w + b - c0] = True
    for a in range(a0, a1):
        for b in range(b0, b1):
            u = a * mx + b
            f = fine[u]
            res = np.uint32(0)
            if f != 0:
                i = (a - r0) * w + b - c0
                if keep[i]:
                    res = f
                else:
                    for k in range(D):
                        if f & (np.uint32(1) << np.uint32(k)) and keep[(a + di[k] - r0) * w + b + dj[k] - c0]:
                            res |= np.uint32(1) << np.uint32(k)
                if a % 2 == 0 and b % 2 == 0 and clear[u] > far:
                    for k in range(D):
                        ta, tb = a + 2 * di[k], b + 2 * dj[k]
                        if 0 <= ta < my and 0 <= tb < mx and clear[ta * mx + tb] > far and fine[ta * mx + tb] != 0:
                            res |= np.uint32(1) << np.uint32(D + k)
            out[u] = res


@njit
def _components(bits, mx, my, step):
    P = mx * my
    label = np.full(P, -1, dtype=np.int32)
    stack = np.empty(P, dtype=np.int64)
    c = 0
    for s in range(P):
        if label[s] >= 0:
            continue
        label[s] = c
        if bits[s] == 0:
            c += 1
            continue
        stack[0] = s
        top = 1
        while top > 0:
            top -= 1
            u = stack[top]
            b = np.uint64(bits[u])
            while b:                                 # the set bits only (as the search)
                low = b & (~b + np.uint64(1))
                v = u + step[low_bit_index(low)]
                b ^= low
                if label[v] < 0:
                    label[v] = c
                    stack[top] = v
                    top += 1
        c += 1
    return label



@njit
def _astar(gxx, gxy, gyy, w, bits, mx, ex, ey, step, oj, oi, mid, hx, hy, source, target, s_out, s_in, r_in, b_off,
           gp, gq, allowed, rshift, rnbx, dist, key, pred, pos, heap, touched):
    """A* from ``source`` to ``target`` on the graph ``bits`` (offset k: node step ``step[k]``, vector (ex, ey)[k]);
    returns (cost, expanded nodes, chain target -> source). A fine edge costs (w f)(u) / 2 + (w f)(v) / 2, a jump
    (whose midpoint is the node u + mid[k]) Simpson's (w f)(u) / 6 + 4 (w f)(m) / 6 + (w f)(v) / 6, with
    f = sqrt(δᵀ G δ); the heuristic is (1 + 1e-9)·max(0, s_out D − (s_out − s_in) min(D, 2 r_in) − b_off)
    with D = gauge(n − target), the lattice's free-space distance (the largest of the forms gp_k |dx| + gq_k |dy|,
    ``plan.heuristic``; the factor breaks ties towards the target). It is admissible, but not consistent where an
    edge costs less than s_out |δ| (the deficit nodes b_off pays for, the goal's ball); closed nodes are not opened
    again (that cost 10-15 % per expansion), so the path's cost is within b_off + (s_out − s_in) 2 r_in of the
    shortest (test/core/test_map_heuristic.py; most searches are exact).
    dist, pred and pos are reset before return; key holds the heap's keys per slot (scratch)."""
    tx, ty = (target % mx) * hx, (target // mx) * hy
    tie = 1.0 + 1e-9
    restrict = allowed.shape[0] > 0
    p0, p1, p2, p3, q0, q1, q2, q3 = gp[0], gp[1], gp[2], gp[3], gq[0], gq[1], gq[2], gq[3]
    n_touched = 1
    touched[0] = source
    size = 1
    heap[0] = source
    pos[source] = 0
    dist[source] = 0.0
    key[0] = 0.0
    expanded = 0
    found = False
    while size > 0:
        u = heap[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            size = _pop_root(heap, key, pos, size)
        if u == target:
            found = True
            break
        expanded += 1
        b = np.uint64(bits[u])
        du = dist[u]
        ua = u // mx
        ub = u - ua * mx
        au, bu, cu, wu = gxx[u], gxy[u], gyy[u], w[u]
        while b:
            low = b & (~b + np.uint64(1))            # the lowest set bit, and its index by a de Bruijn table
            k = low_bit_index(low)
            b ^= low
            v = u + step[k]
            if pos[v] == -2:
                continue
            va, vb = ua + oi[k], ub + oj[k]
            if restrict and not allowed[(va >> rshift) * rnbx + (vb >> rshift)]:
                continue
            dx, dy = ex[k], ey[k]
            fu = wu * math.sqrt(au * dx * dx + 2.0 * bu * dx * dy + cu * dy * dy)
            fv = w[v] * math.sqrt(gxx[v] * dx * dx + 2.0 * gxy[v] * dx * dy + gyy[v] * dy * dy)
            if mid[k] == 0:
                c = 0.5 * (fu + fv)
            else:
                q = u + mid[k]
                fm = w[q] * math.sqrt(gxx[q] * dx * dx + 2.0 * gxy[q] * dx * dy + gyy[q] * dy * dy)
                c = (fu + 4.0 * fm + fv) / 6.0
            nd = du + c
            if nd < dist[v]:
                if pos[v] == -1:
                    touched[n_touched] = v
                    n_touched += 1
                dist[v] = nd
                pred[v] = u
                ax, ay = abs(vb * hx - tx), abs(va * hy - ty)     # lattice_gauge, unrolled
                D = max(max(p0 * ax + q0 * ay, p1 * ax + q1 * ay), max(p2 * ax + q2 * ay, p3 * ax + q3 * ay))
                hv = s_out * D - (s_out - s_in) * min(D, 2.0 * r_in) - b_off
                size = _push_or_decrease(heap, key, pos, v, nd + tie * max(hv, 0.0), size)
    cost = dist[target] if found else np.inf
    n = 0
    if found:
        n = 1
        u = target
        while u != source:
            u = pred[u]
            n += 1
    chain = np.empty(n, dtype=np.int64)
    if found:
        u = target
        for q in range(n):
            chain[q] = u
            if u != source:
                u = pred[u]
    for q in range(n_touched):
        v = touched[q]
        dist[v] = np.inf
        pred[v] = -1
        pos[v] = -1
    return cost, expanded, chain


class MapGraph:
    """The search graph of a map's lattice (module docstring) and the search's per-node arrays.

    ``bits`` holds per node its edges: bit k < D the fine offset k of ``lat.offsets`` (D = 8 or 16), bit D + k the
    jump of twice that offset between two nodes of even row and column in open space. Open space is where the
    clearance exceeds ``far`` = sqrt(r² + 2 s²) + sqrt(2) s (s: the spacing): every jump between two such nodes is
    clear (the bound of the module docstring), and any fine path through it is followed by jumps between the
    even nodes next to its nodes, so the graph connects exactly what the fine graph connects, with a quarter of
    its nodes in open space. The arrays of the search are allocated once and reset after each search (only the
    nodes it touched), so a query on a large map does not pay for filling millions of entries."""

    def __init__(self, lat, clear: np.ndarray, robot_radius: float, grid, discs: np.ndarray, guard: bool = True,
                 multiresolution: bool = True):
        xmin, xmax, ymin, ymax = lat.bounds
        self.mx, self.my = lat.mx, lat.my
        self.hx, self.hy = (xmax - xmin) / (lat.mx - 1), (ymax - ymin) / (lat.my - 1)
        D = len(lat.offsets)
        offs = list(lat.offsets) + [(2 * dj, 2 * di) for dj, di in lat.offsets]
        self.offsets = offs
        dj = np.array([o[0] for o in offs], dtype=np.int64)
        di = np.array([o[1] for o in offs], dtype=np.int64)
        self.step = di * self.mx + dj
        self.oj, self.oi = dj, di
        self.ex, self.ey = dj * self.hx, di * self.hy
        self.gauge_forms = gauge_forms(lat.offsets, self.hx, self.hy)  # the heuristic's (p, q)
        lengths = np.hypot(self.ex, self.ey)
        self.e_max = float(lengths.max())                               # the longest edge (a jump)
        # the most of a path's length one node's G can carry: (|δ_in| + |δ_out|) / 2 as a path node, 4/6 of a jump
        # as its Simpson midpoint (a shortest path does not cross itself, so once each)
        self.e_node = float(lengths[:D].max() + 2.0 / 3.0 * lengths[D:].max())
        self.mid = np.concatenate([np.zeros(D, dtype=np.int64), lat.di * self.mx + lat.dj])
        s = max(self.hx, self.hy)
        self.far = math.sqrt((robot_radius * EXACT) ** 2 + 2 * s * s) + math.sqrt(2.0) * s
        d = np.ascontiguousarray(np.asarray(discs, float).reshape(-1, 3)) if guard else np.zeros((0, 3))
        self._lat, self._r, self._grid, self._discs, self._guard = lat, float(robot_radius), grid, d, guard
        self.multiresolution = multiresolution   # metric only (guard off): every edge inside the lattice
        n = self.mx * self.my
        self.fine = np.zeros(n, dtype=np.uint32)
        self.bits = np.zeros(n, dtype=np.uint32) if multiresolution else self.fine
        self._edges(clear, (0, self.my, 0, self.mx))
        self.routes = BlockRoutes(self.bits, self.mx, self.my, self.offsets, self.hx, self.hy)
        self.components = _components(self.bits, self.mx, self.my, self.step)
        self.dist, self.key = np.full(n, np.inf), np.empty(n)     # key: per heap slot (plan.search)
        self.pred, self.pos = np.full(n, -1, dtype=np.int32), np.full(n, -1, dtype=np.int32)
        self.heap, self.touched = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int32)

    def update(self, clear: np.ndarray, window) -> None:
        """Recompute the edges of the nodes in ``window`` (rows a0..a1-1, columns b0..b1-1) from ``clear``: the fine
        edges of the window grown by 2 nodes (an edge's far end) and the search's edges of it grown by 6 (a jump's
        far end and its interface), and the block routes there; the components are the caller's to relabel
        (``relabel``)."""
        a0, a1, b0, b1 = window
        self._edges(clear, window)
        self.routes.update((max(a0 - 6, 0), min(a1 + 6, self.my), max(b0 - 6, 0), min(b1 + 6, self.mx)))

    def _edges(self, clear: np.ndarray, window) -> None:
        lat, (a0, a1, b0, b1) = self._lat, window
        c = clear if self._guard else np.full(len(clear), np.inf)
        xmin, _, ymin, _ = lat.bounds
        ox, oy = self._grid.origin
        f0, f1, g0, g1 = max(a0 - 2, 0), min(a1 + 2, self.my), max(b0 - 2, 0), min(b1 + 2, self.mx)
        _edge_bits(c, self._r if self._guard else 0.0, self.mx, self.my, float(xmin), float(ymin), self.hx, self.hy,
                   lat.dj, lat.di, float(self._grid.resolution), float(ox), float(oy), self._grid.boundary,
                   self._discs, self.fine, f0, f1, g0, g1)
        if self.multiresolution:
            _multiresolution(self.fine, c, self.far, self.mx, self.my, lat.dj, lat.di, len(lat.offsets), self.bits,
                             max(f0 - 4, 0), min(f1 + 4, self.my), max(g0 - 4, 0), min(g1 + 4, self.mx))

    def set_grid(self, grid) -> None:
        """The blocked cells the exact edge tests read from now on (a map update)."""
        self._grid = grid

    def relabel(self) -> None:
        """Label the connected components again (after ``update``)."""
        self.components = _components(self.bits, self.mx, self.my, self.step)

    def search(self, g: tuple, w: np.ndarray, source: int, target: int, lambda_min: float, bound=None,
               corridor: tuple | None = None):
        """(cost, expanded, nodes target -> source) of A* under G = ``g`` (three arrays in lattice order) and the
        conformal factors ``w`` (>= 1); nodes empty when the two are not connected. ``bound`` = (s_out, s_in, r, B)
        of ``heuristic.goal_bound``; by default the global sqrt(``lambda_min``) times the gauge. ``corridor`` =
        (eps, slack): first within the block corridor of ``plan.route`` (``BlockRoutes.corridor``), then, if that
        finds no path, on the whole graph; ``expanded`` counts both. Not for concurrent calls."""
        s = math.sqrt(max(lambda_min, 0.0))
        s_out, s_in, r_in, b_off = (s, s, 0.0, 0.0) if bound is None else bound
        allowed = None if corridor is None else self.routes.corridor(source, target, *corridor)
        masks = [_ALL_BLOCKS] if allowed is None else [allowed, _ALL_BLOCKS]
        total = 0
        for allowed in masks:
            cost, expanded, chain = _astar(g[0], g[1], g[2], w, self.bits, self.mx, self.ex, self.ey, self.step,
                                           self.oj, self.oi, self.mid, self.hx, self.hy, int(source), int(target),
                                           float(s_out), float(s_in), float(r_in), float(b_off), *self.gauge_forms,
                                           allowed, self.routes.shift, self.routes.nbx, self.dist, self.key, self.pred,
                                           self.pos, self.heap, self.touched)
            total += int(expanded)
            if len(chain):
                break
        return float(cost), total, chain


@njit
def nodes_near(px, py, xmin, ymin, sx, sy, rad, mx, my, usable, bits, points):
    """The usable nodes with edges among the half-lattice points (spacings sx, sy from xmin, ymin) within the
    box of half-width ``rad`` (plus a point) round (px, py), nearest first (ties in lattice order)."""
    c0, c1 = max(0, int((px - rad - xmin) // sx)), min(mx, int((px + rad - xmin) // sx) + 2)
    r0, r1 = max(0, int((py - rad - ymin) // sy)), min(my, int((py + rad - ymin) // sy) + 2)
    nodes = np.empty(max(r1 - r0, 0) * max(c1 - c0, 0), dtype=np.int64)
    n = 0
    for a in range(r0, r1):
        for b in range(c0, c1):
            u = a * mx + b
            if usable[u] and bits[u] != 0:
                nodes[n] = u
                n += 1
    d = np.empty(n)
    for i in range(n):
        d[i] = math.hypot(points[nodes[i], 0] - px, points[nodes[i], 1] - py)
    return nodes[:n][np.argsort(d, kind="mergesort")]
