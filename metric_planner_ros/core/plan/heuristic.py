"""The map search's A* heuristic: the lattice's own free-space distance, scaled by sqrt(λ_min) (compiled).

On a lattice whose edges are the 8- or 16-neighbourhood offsets (and their doubles), the shortest free-space
path to a displacement t uses at most two move directions, the two that bracket t's direction: t = a u + b v with
a, b >= 0, of length a |u| + b |v| (an integer path is no shorter). That length is a norm, the gauge of the polygon
whose vertices are the unit moves, and so the largest of one linear form per facet (4 with 16 neighbours, a few
flops, cheaper than the Euclidean square root); every move lies on the unit circle, so each move's gauge is its
Euclidean length. Every edge costs at least sqrt(λ_min)·|δ| under G (``plan.search``: λ_min bounds G's
eigenvalues, the costs' conformal factors are >= 1), so h(n) = sqrt(λ_min)·gauge(target − n) is admissible and
consistent (the triangle inequality of a norm), and it is exact in open space under G = I, where the Euclidean
bound falls short by up to 2.7 % (16 neighbours) or 8 % (8).

The gauge is only a bound for moves along the lattice's directions; the disc search's gate edges (any direction)
keep the Euclidean bound.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit

GAUGE_FORMS = 4          # facets of the unit ball in the first quadrant: 4 with 16 neighbours, 2 with 8 (padded)


def gauge_forms(offsets, hx: float, hy: float) -> tuple[np.ndarray, np.ndarray]:
    """(p, q), ``GAUGE_FORMS`` each: the gauge of a mirror-symmetric offset set (dj, di) at lattice spacings hx, hy
    as the largest of the linear forms p_k |dx| + q_k |dy|, one per pair of neighbouring first-quadrant move
    directions u_k, u_k+1 (the form that is 1 on the segment u_k / |u_k| .. u_k+1 / |u_k+1|, a facet of the unit
    ball)."""
    offs = {(int(dj), int(di)) for dj, di in offsets}
    if not {(1, 0), (0, 1)} <= offs or any((-dj, di) not in offs or (dj, -di) not in offs for dj, di in offs):
        raise ValueError(f"the offsets {sorted(offs)} are not a mirror-symmetric neighbourhood with both axes")
    dirs = {}
    for dj, di in offs:
        if dj >= 0 and di >= 0 and (dj, di) != (0, 0):
            g = math.gcd(dj, di)
            dirs[(dj // g, di // g)] = (dj // g * hx, di // g * hy)
    v = sorted(dirs.values(), key=lambda p: math.atan2(p[1], p[0]))
    ux, uy = np.array([p[0] for p in v]), np.array([p[1] for p in v])
    un = np.hypot(ux, uy)
    # t = a u_k + b u_k+1: a = (t_x uy_k+1 - t_y ux_k+1) / det, b = (ux_k t_y - uy_k t_x) / det
    det = ux[:-1] * uy[1:] - uy[:-1] * ux[1:]
    p = (uy[1:] * un[:-1] - uy[:-1] * un[1:]) / det
    q = (ux[:-1] * un[1:] - ux[1:] * un[:-1]) / det
    if len(p) > GAUGE_FORMS:
        raise ValueError(f"{len(p)} facets: the search's bound takes at most {GAUGE_FORMS}")
    pad = GAUGE_FORMS - len(p)                         # repeated forms change no max; the search unrolls four
    return np.concatenate([p, np.repeat(p[-1:], pad)]), np.concatenate([q, np.repeat(q[-1:], pad)])


def lattice_gauge(dx, dy, p, q):
    """The lattice's free-space distance to the displacement (dx, dy) (scalars or arrays): a |u_k| + b |u_k+1| with
    (|dx|, |dy|) = a u_k + b u_k+1, a, b >= 0, over the two first-quadrant moves that bracket it, which is the
    largest of the forms p_k |dx| + q_k |dy| (``gauge_forms``: a convex polygon's gauge is the max over its
    facets). The reference; the map search unrolls the same four forms (``map_graph._astar``)."""
    ax, ay = np.abs(np.asarray(dx, float))[..., None], np.abs(np.asarray(dy, float))[..., None]
    return np.max(ax * p + ay * q, axis=-1)


@njit
def gauge_at(ax, ay, p, q):
    """``lattice_gauge`` of one displacement with |dx|, |dy| = ax, ay, compiled (``map_graph._astar`` unrolls the
    same four forms)."""
    h = 0.0
    for f in range(p.shape[0]):
        h = max(h, p[f] * ax + q[f] * ay)
    return h


# ---------------------------------------------------------------------------- the bound's scale
# sqrt(λ_out) candidates: where G's smallest eigenvalue is below a candidate, the bound pays the deficit instead
SQRT_LAMBDA_CANDIDATES = np.array([0.95, 0.97, 0.98, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9998, 0.9999, 1.0])


@njit
def sqrt_lambda_min(gxx, gxy, gyy):
    """sqrt of the smaller eigenvalue of [[gxx, gxy], [gxy, gyy]]."""
    half = 0.5 * (gxx + gyy)
    d = 0.5 * (gxx - gyy)
    return math.sqrt(max(half - math.sqrt(d * d + gxy * gxy), 0.0))


@njit
def _deficits(gxx, gxy, gyy, usable, cands):
    out = np.zeros(len(cands))
    for n in range(len(gxx)):
        if usable[n]:
            s = sqrt_lambda_min(gxx[n], gxy[n], gyy[n])
            for k in range(len(cands) - 1, -1, -1):   # ascending candidates: stop at the first one below s
                if cands[k] <= s:
                    break
                out[k] += cands[k] - s
    return out


def deficits(g: tuple, usable: np.ndarray, cands: np.ndarray = SQRT_LAMBDA_CANDIDATES) -> np.ndarray:
    """Per candidate c (ascending): Σ over the usable nodes of max(0, c − sqrt(λ_min(G_n))), the prepared field's
    deficits."""
    return _deficits(g[0], g[1], g[2], np.ascontiguousarray(usable, dtype=np.bool_), cands)


def goal_bound(start, goal, graph, s_min: float, deficit_sums=None, window=None):
    """(s_out, s_in, r, B) of the A* bound h(n) = max(0, s_out D − (s_out − s_in) min(D, 2 r) − B), D =
    gauge(n − the search's target), for a search between ``start`` and ``goal`` in either direction: the
    candidate s_out that makes h largest at the search's other end.

    Every edge's cost is a weighted mean of its points' w sqrt(δᵀGδ) >= sqrt(λ_min(G)) |δ| (weights summing to
    one, w >= 1). A node n of a path carries at most e_node of the path's length (``graph.e_node``, a
    ``MapGraph``: its gauge forms, longest edge e_max and e_node), so a path whose nodes reach s_out but for
    deficits d_n costs at least s_out · gauge − e_node Σ d_n (``deficit_sums``: Σ d_n of the prepared field per
    ``SQRT_LAMBDA_CANDIDATES``, from ``deficits``). The goal's windowed term (``window`` = (points, sqrt λ_min) of its
    nodes) lowers G near the goal only: its nodes below s_out lie in the gauge ball of radius r − e_max round the
    goal, so a path is at s_out or more but for a length L_in inside the ball (at s_in, the least sqrt λ_min
    there; the other nodes in it are among the deficits). Its cost is at least s_in (L_in + L_out) + (s_out −
    s_in) L_out − B, and L_out >= d_n + d_t (its gauge distances to the ball) when it enters the ball: so at least
    s_out D − (s_out − s_in) max(0, D − d_n − d_t) − B, and D − d_n − d_t <= 2 r. Without the sums: the
    global bound (s_min, s_min, 0, 0), the scaled distance of ``plan.search``."""
    forms = graph.gauge_forms
    D_s = float(lattice_gauge(start[0] - goal[0], start[1] - goal[1], *forms))      # numpy: no kernel to load
    best = (s_min, s_min, 0.0, 0.0)
    if deficit_sums is None:
        return best
    c = SQRT_LAMBDA_CANDIDATES
    b = graph.e_node * np.asarray(deficit_sums, float)
    if window is not None and len(window[1]):      # per candidate: the farthest window node below it, and the least
        reach, s_low = _window_reach(window[0], window[1], float(goal[0]), float(goal[1]), *forms, c)
        low = reach >= 0
        r = np.where(low, reach + graph.e_max, 0.0)
        s_in = np.where(low, np.minimum(c, s_low), c)
    else:
        r, s_in = np.zeros(len(c)), c
    h = c * D_s - (c - s_in) * np.minimum(D_s, 2.0 * r) - b
    k = int(np.argmax(h))                # the first of the largest: a scan that keeps only a strict gain
    if h[k] > s_min * D_s:
        best = (float(c[k]), float(s_in[k]), float(r[k]), float(b[k]))
    return best


@njit
def _window_reach(pts, s_win, gx, gy, p, q, cands):
    """Per candidate c (ascending): the largest gauge distance from (gx, gy) of the window nodes with sqrt λ_min
    below c (-1 when there is none), and the least sqrt λ_min of the window."""
    reach = np.full(cands.shape[0], -1.0)
    s_low = np.inf
    for i in range(pts.shape[0]):
        s = s_win[i]
        s_low = min(s_low, s)
        D = gauge_at(abs(pts[i, 0] - gx), abs(pts[i, 1] - gy), p, q)
        for k in range(cands.shape[0] - 1, -1, -1):
            if cands[k] <= s:
                break
            reach[k] = max(reach[k], D)
    return reach, s_low
