"""Exact shortest collision-free path for a point robot among discs in the plane.

This is the reference every planner path is measured against (length ratio = path length /
exact length).  The method is the *tangent visibility graph*: a shortest path among discs
consists of straight segments that are tangent to the discs they touch, joined by arcs along
disc rims.  So the graph has

* nodes: the start, the goal and the tangent points on disc rims;
* segment edges: start-goal, point-disc tangents, disc-disc outer and inner (cross) tangents,
  kept when the segment does not enter any disc interior and stays inside the bounds;
* arc edges: along each rim, between angularly consecutive tangent points, kept when the arc
  is not inside another (overlapping) disc and stays inside the bounds.

Dijkstra on that graph gives the exact length (up to floating point).  Because the bounds
rectangle is convex, restricting edges/arcs to it is exact as well: a shortest path never
bends at the rectangle's boundary, it can only run straight along it.

Conventions: a disc is the *open* set ``|p - c| < r`` (touching a rim is allowed, with a
tolerance of ``TOL`` = 1e-9); start or goal strictly inside a disc, or outside the bounds,
means no path.  Discs with radius <= 0 are ignored.
"""
from __future__ import annotations

import heapq
import math
from typing import Sequence

import numpy as np

__all__ = ["shortest_path", "shortest_path_length", "TOL"]

TOL = 1e-9          # geometric tolerance (world units) for touching a rim / a bound
_ANG_TOL = 1e-9     # angular tolerance (radians) for arc overlap tests
_TWO_PI = 2.0 * math.pi


def _empty() -> np.ndarray:
    return np.zeros((0, 2))


def _segment_clear(ax, ay, bx, by, cx, cy, rr, skip=()) -> bool:
    """True when segment a-b does not enter the interior of any disc (cx, cy, rr arrays)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    px, py = cx - ax, cy - ay
    if L2 > 0.0:
        t = np.clip((px * dx + py * dy) / L2, 0.0, 1.0)
    else:
        t = np.zeros_like(px)
    qx, qy = px - t * dx, py - t * dy
    d = np.sqrt(qx * qx + qy * qy)
    bad = d < rr - TOL
    if skip:
        bad[list(skip)] = False
    return not bool(bad.any())


def _point_in_bounds(x, y, bounds) -> bool:
    if bounds is None:
        return True
    xmin, xmax, ymin, ymax = bounds
    return xmin - TOL <= x <= xmax + TOL and ymin - TOL <= y <= ymax + TOL


def _arc_in_bounds(cx, cy, r, theta0, span, bounds) -> bool:
    """Arc from theta0 counter-clockwise over span stays inside the bounds rectangle."""
    if bounds is None:
        return True
    xmin, xmax, ymin, ymax = bounds
    angles = [theta0, theta0 + span]
    for k in range(4):  # axis-extreme angles 0, pi/2, pi, 3pi/2 lying inside the arc
        a = k * 0.5 * math.pi
        rel = (a - theta0) % _TWO_PI
        if rel <= span:
            angles.append(a)
    for a in angles:
        x, y = cx + r * math.cos(a), cy + r * math.sin(a)
        if not (xmin - TOL <= x <= xmax + TOL and ymin - TOL <= y <= ymax + TOL):
            return False
    return True


def _tangents(c1, r1, c2, r2, inner):
    """Tangent segments between circle (c1, r1) and circle (c2, r2); r2 = 0 for a point.

    Returns a list of (T1, T2) with T1 on circle 1 and T2 on circle 2.  ``inner`` selects the
    cross tangents (the line separates the circles).  The tangent line is n.x = k with signed
    distances n.c1 - k = r1 and n.c2 - k = s r2 (s = -1 for inner), so n.(c2 - c1) = s r2 - r1.
    """
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    D = math.hypot(dx, dy)
    if D <= 0.0:
        return []
    s = -1.0 if inner else 1.0
    a = (s * r2 - r1) / D
    if a < -1.0 - 1e-7 or a > 1.0 + 1e-7:   # (slack: a terminal lying on a rim up to TOL)
        return []
    a = min(1.0, max(-1.0, a))
    b = math.sqrt(max(0.0, 1.0 - a * a))
    ux, uy = dx / D, dy / D            # unit c1 -> c2
    vx, vy = -uy, ux                   # its left normal
    out = []
    for sb in ((b, -b) if b > 0.0 else (b,)):
        nx, ny = a * ux + sb * vx, a * uy + sb * vy
        t1 = (c1[0] - r1 * nx, c1[1] - r1 * ny)
        t2 = (c2[0] - s * r2 * nx, c2[1] - s * r2 * ny)
        out.append((t1, t2))
    return out


def _blocked_intervals(discs, alive):
    """Per disc i: open angular intervals (centre, half-width) of its rim lying inside disc j.

    Discs whose rim lies inside another disc (contained, or internally tangent) are marked dead
    in ``alive``: a shortest path never touches them.  Of (near-)identical discs only the first
    is kept.
    """
    n = len(discs)
    blocked = [[] for _ in range(n)]
    for i in range(n):
        xi, yi, ri = discs[i]
        for j in range(n):
            if j == i:
                continue
            xj, yj, rj = discs[j]
            d = math.hypot(xj - xi, yj - yi)
            if d >= ri + rj - TOL:               # disjoint or externally tangent
                continue
            if d + ri <= rj + TOL:                # disc i inside (or internally tangent to) disc j
                same = d <= TOL and abs(ri - rj) <= TOL
                if not same or j < i:
                    alive[i] = False
                continue
            if d + rj <= ri + TOL:                # disc j inside disc i: does not reach i's rim
                continue
            cosv = (ri * ri + d * d - rj * rj) / (2.0 * ri * d)
            cosv = min(1.0, max(-1.0, cosv))
            blocked[i].append((math.atan2(yj - yi, xj - xi), math.acos(cosv)))
    return blocked


def _arc_clear(theta0, span, intervals) -> bool:
    """Arc [theta0, theta0 + span] (ccw) does not overlap any open blocked interval."""
    for phi, h in intervals:
        if h <= _ANG_TOL:
            continue
        u = (phi - h - theta0) % _TWO_PI  # blocked interval starts at u (arc coordinates)
        if u < span - _ANG_TOL or u + 2.0 * h > _TWO_PI + _ANG_TOL:
            return False
    return True


def _sample_arc(cx, cy, r, theta0, dtheta, max_sag):
    """Points on the rim from theta0 over signed dtheta (inclusive of both ends).

    The angular step keeps the chord sagitta r (1 - cos(step/2)) <= max_sag, so the polyline
    enters the disc by at most max_sag.
    """
    if r <= 0 or dtheta == 0.0:
        return [(cx + r * math.cos(theta0), cy + r * math.sin(theta0))]
    ratio = 1.0 - max_sag / r
    step = 2.0 * math.acos(ratio) if ratio > -1.0 else math.pi
    step = min(step, math.radians(5.0))
    m = max(1, int(math.ceil(abs(dtheta) / step)))
    ts = theta0 + dtheta * np.linspace(0.0, 1.0, m + 1)
    return list(zip(cx + r * np.cos(ts), cy + r * np.sin(ts)))


def shortest_path(start: Sequence[float], goal: Sequence[float], discs, bounds=None,
                  max_sag: float = 1e-7) -> tuple[float, np.ndarray]:
    """Exact shortest collision-free path from start to goal among discs.

    Parameters
    ----------
    start, goal : (2,) points.
    discs : (N, 3) array-like of (x, y, r); may be empty.
    bounds : optional (xmin, xmax, ymin, ymax); the path (segments *and* arcs) must stay inside.
    max_sag : arcs in the returned waypoints are sampled so that each chord dips at most this far
        inside its disc (default 1e-7, i.e. polyline clearance >= -1e-7).

    Returns
    -------
    (length, waypoints): the exact length and a (K, 2) polyline starting at ``start`` and ending at
    ``goal`` whose vertices lie on the exact path (arcs sampled finely).  ``(math.inf, (0, 2))``
    when start/goal is inside a disc or outside the bounds, or no path exists.
    """
    S = (float(start[0]), float(start[1]))
    G = (float(goal[0]), float(goal[1]))
    arr = np.asarray(discs if discs is not None else [], dtype=float)
    arr = arr.reshape(-1, 3) if arr.size else np.zeros((0, 3))
    arr = arr[arr[:, 2] > 0.0]
    if bounds is not None:
        bounds = tuple(float(v) for v in bounds)
    if not (all(map(math.isfinite, S + G)) and np.all(np.isfinite(arr))):
        return math.inf, _empty()
    if not (_point_in_bounds(*S, bounds) and _point_in_bounds(*G, bounds)):
        return math.inf, _empty()

    # identical duplicate discs would create duplicate nodes: drop repeats
    if len(arr) > 1:
        _, keep = np.unique(np.round(arr, 12), axis=0, return_index=True)
        arr = arr[np.sort(keep)]
    n = len(arr)
    cx, cy, rr = arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy()

    for P in (S, G):
        if n and bool(np.any(np.hypot(cx - P[0], cy - P[1]) < rr - TOL)):
            return math.inf, _empty()

    if _segment_clear(*S, *G, cx, cy, rr):
        return math.hypot(G[0] - S[0], G[1] - S[1]), np.array([S, G])

    alive = [True] * n
    blocked = _blocked_intervals([tuple(row) for row in arr], alive)

    # ---------------------------------------------------------------- nodes and segment edges
    nodes: list[tuple[float, float]] = [S, G]
    node_disc: list[int] = [-1, -1]
    node_ang: list[float] = [0.0, 0.0]
    rim_nodes: list[list[int]] = [[] for _ in range(n)]
    adj: list[list[tuple[int, float, int]]] = [[], []]
    edges: list[tuple] = []   # ("seg",) or ("arc", disc, theta_from, signed_span)

    def point_ok(p, own):
        if not _point_in_bounds(p[0], p[1], bounds):
            return False
        inside = np.hypot(cx - p[0], cy - p[1]) < rr - TOL
        if own >= 0:
            inside[own] = False
        return not bool(inside.any())

    def add_rim_node(p, i):
        nodes.append(p)
        node_disc.append(i)
        node_ang.append(math.atan2(p[1] - cy[i], p[0] - cx[i]))
        adj.append([])
        rim_nodes[i].append(len(nodes) - 1)
        return len(nodes) - 1

    def add_edge(u, v, w, info):
        edges.append(info)
        e = len(edges) - 1
        adj[u].append((v, w, e))
        adj[v].append((u, w, e))

    def try_segment(p, q, own_p, own_q):
        """Add the tangent segment p-q (p on disc own_p or a terminal, same for q) if free."""
        if not (point_ok(p, own_p) and point_ok(q, own_q)):
            return
        if not _segment_clear(p[0], p[1], q[0], q[1], cx, cy, rr):
            return
        u = add_rim_node(p, own_p) if own_p >= 0 else (0 if p is S else 1)
        v = add_rim_node(q, own_q) if own_q >= 0 else (0 if q is S else 1)
        add_edge(u, v, math.hypot(q[0] - p[0], q[1] - p[1]), ("seg",))

    for i in range(n):
        if not alive[i]:
            continue
        ci, ri = (cx[i], cy[i]), rr[i]
        for P in (S, G):
            for t1, _ in _tangents(ci, ri, P, 0.0, inner=False):
                try_segment(P, t1, -1, i)
        for j in range(i + 1, n):
            if not alive[j]:
                continue
            cj, rj = (cx[j], cy[j]), rr[j]
            for inner in (False, True):
                for t1, t2 in _tangents(ci, ri, cj, rj, inner):
                    try_segment(t1, t2, i, j)

    # ---------------------------------------------------------------- arc edges
    for i in range(n):
        ids = rim_nodes[i]
        if len(ids) < 2:
            continue
        ids = sorted(ids, key=lambda k: node_ang[k])
        m = len(ids)
        for k in range(m):
            a, b = ids[k], ids[(k + 1) % m]
            th0 = node_ang[a]
            span = (node_ang[b] - th0) % _TWO_PI
            if not _arc_clear(th0, span, blocked[i]):
                continue
            if not _arc_in_bounds(cx[i], cy[i], rr[i], th0, span, bounds):
                continue
            add_edge(a, b, rr[i] * span, ("arc", i, th0, span, a))

    # ---------------------------------------------------------------- Dijkstra
    N = len(nodes)
    dist = [math.inf] * N
    prev: list[tuple[int, int] | None] = [None] * N
    dist[0] = 0.0
    heap = [(0.0, 0)]
    done = [False] * N
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == 1:
            break
        for v, w, e in adj[u]:
            nd = d + w
            if nd < dist[v]:
                dist[v] = nd
                prev[v] = (u, e)
                heapq.heappush(heap, (nd, v))
    if not math.isfinite(dist[1]):
        return math.inf, _empty()

    # ---------------------------------------------------------------- waypoints
    chain = []
    v = 1
    while prev[v] is not None:
        u, e = prev[v]
        chain.append((u, v, e))
        v = u
    chain.reverse()
    pts: list[tuple[float, float]] = [S]
    for u, v, e in chain:
        info = edges[e]
        if info[0] == "seg":
            seg = [nodes[v]]
        else:
            _, i, th0, span, a = info
            if u == a:
                seg = _sample_arc(cx[i], cy[i], rr[i], th0, span, max_sag)
            else:
                seg = _sample_arc(cx[i], cy[i], rr[i], th0 + span, -span, max_sag)
            seg = seg[1:]
            if seg:
                seg[-1] = nodes[v]  # end exactly on the tangent point
        for p in seg:
            if p[0] != pts[-1][0] or p[1] != pts[-1][1]:
                pts.append((float(p[0]), float(p[1])))
    if len(pts) == 1:
        pts.append(G)
    return float(dist[1]), np.array(pts, dtype=float)


def shortest_path_length(start, goal, discs, bounds=None) -> float:
    """Length of the exact shortest path (``math.inf`` when none exists)."""
    return shortest_path(start, goal, discs, bounds)[0]
