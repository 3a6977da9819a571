"""The learned field on a map's lattice: the obstacles' H once per preparation, the goal's windowed term per query.

``obstacle_field`` composes the obstacle keypoints (the disc cover of the blocked cells and the discs on top) at
the field lattice's nodes and interpolates between; ``lattice_field`` bounds it and takes G = ExpSym(H);
``GoalTerm`` adds the goal keypoint's windowed term in place where it reaches and ``restore`` undoes it;
``field_for`` gives a query its field (in place for a goal-free model, computed afresh otherwise).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import math

import numpy as np

from ..compile import njit
from ..metric.composer_kernel import SceneTables, compose_rows
from ..metric.expsym_kernel import lattice_metric
from ..metric.field import FIELD_CUTOFF, TILE
from .heuristic import sqrt_lambda_min
from .lattice import Lattice

if TYPE_CHECKING:                     # the prepared map is map_planner's, which imports this module
    from .map_planner import PreparedMap

MAP_FIELD_CUTOFF = 1e-5      # the Composer's per-term cut-off on the map lattice (H moves by <= 18x it per keypoint)


def obstacle_field(planner, prep: PreparedMap):
    """Unbounded obstacle H rows (3, P) in tile order and the live tiles.

    The network is evaluated at the field lattice's nodes (every second cell centre along each axis) and the
    other points get the mean of their two or four nodes' H (log-Euclidean interpolation, as the disc planner's
    ``field_resolution="node"``): a quarter of the network's work on a map, where the lattice is the map's
    resolution. With the guard on, only the usable nodes next to a usable point are evaluated: a kept edge joins
    two usable points, so G elsewhere never enters a cost. The other nodes get a neutral isotropic H, the median
    of the evaluated ones' isotropic part (0 when most of free space has no live term): they only enter the
    interpolation and the smoother's bilinear field, which must not rise (or fall) towards the walls -- a
    saturated value pushed refined paths a lattice spacing off the walls and the exact cost then rejected them.
    The smoother's distance penalty and the exact verification keep paths out of the walls. Without the guard
    every node is evaluated."""
    lat = prep.lattice
    node_perm, node_ranges = lat.tile_order(False, TILE)
    node_pts = lat.nodes[node_perm]
    if planner.guard:                                # usable nodes with a usable point among their 3 x 3 points
        u = np.pad(prep.usable.reshape(lat.my, lat.mx), 1)
        near = np.zeros((lat.ny, lat.nx), dtype=bool)
        for di in range(3):
            for dj in range(3):
                near |= u[di:di + lat.my:2, dj:dj + lat.mx:2]
        need = (near & prep.usable.reshape(lat.my, lat.mx)[::2, ::2]).ravel()[node_perm]
    else:
        need = np.ones(lat.size, dtype=bool)
    hn = np.zeros((lat.size, 3), np.float32)          # node lattice order
    if prep.obstacles.K and need.any():
        starts = np.array([a for a, _ in node_ranges], dtype=np.int64)
        counts = np.add.reduceat(need, starts)
        tiles = np.flatnonzero(counts)
        ends = np.cumsum(counts[tiles])
        sel = np.flatnonzero(need)
        sub, sub_live = compose_rows(prep.obstacles, node_pts[sel], np.float32,
                                     ranges=list(zip(ends - counts[tiles], ends)), cutoff=MAP_FIELD_CUTOFF,
                                     return_live=True)
        hn[node_perm[sel]] = sub.T
        fill = float(np.median(0.5 * (sub[0, ::7] + sub[2, ::7]))) if sub_live.any() else 0.0
        if fill != 0.0:
            rest = node_perm[~need]
            hn[rest, 0] = hn[rest, 2] = fill
    perm = lat.tile_order(True, TILE)[0]
    hc = lat.node_to_half_rows(hn, perm)
    live = np.logical_or.reduceat(np.any(hc != 0, axis=0), prep.tile_ranges[0])
    return hc, live


def lattice_field(planner, lat: Lattice, hc: np.ndarray, live: np.ndarray):
    """Bounded H, G and the eigenvalue floor of unbounded tile-order rows ``hc`` on the whole lattice."""
    perm, ranges = lat.tile_order(True, TILE)
    P = len(perm)
    h, g = np.empty((P, 3)), (np.empty(P), np.empty(P), np.empty(P))
    starts, ends = (np.array(v, dtype=np.int64) for v in zip(*ranges))
    h_min = lattice_metric(hc, perm, planner.field.h_max, h, *g, starts, ends, live)
    return h, g, math.exp(h_min) * (1.0 - 1e-9)


# ---------------------------------------------------------------------------- queries
class GoalTerm:
    """The goal's windowed term added to the prepared field where it reaches; ``restore`` undoes it."""

    def __init__(self, planner, prep: PreparedMap, tab: SceneTables):
        lat = prep.lattice
        perm = lat.tile_order(True, TILE)[0]
        self.prep, self.saved = prep, ()
        goal = tab.goal
        reach = tab.reach if tab.reach > 0 else math.inf
        lo, hi = prep.tile_box
        tiles = _tiles_within(lo, hi, float(goal[0]), float(goal[1]), reach)
        self.lambda_min = prep.lambda_min
        self.window = None               # (points, sqrt λ_min) of the usable nodes the term changed
        if not len(tiles):
            return
        lo_t, hi_t = prep.tile_ranges[0][tiles], prep.tile_ranges[1][tiles]
        sizes = hi_t - lo_t
        sel = np.arange(int(sizes.sum())) + np.repeat(lo_t - np.cumsum(sizes) + sizes, sizes)   # the tiles' points
        sub = np.concatenate([[0], np.cumsum(sizes)])
        sub_ranges = list(zip(sub[:-1], sub[1:]))
        idx = perm[sel]
        hc_goal, live_goal = compose_rows(tab.goal_row(), lat.half_points[idx], np.float32, ranges=sub_ranges,
                                          cutoff=FIELD_CUTOFF, return_live=True)
        n = len(sel)
        h, g = np.empty((n, 3)), (np.empty(n), np.empty(n), np.empty(n))
        _add_rows(prep.hc, sel, hc_goal)                 # hc_goal += the obstacles' rows there
        h_min = lattice_metric(hc_goal, np.arange(n), planner.field.h_max, h, *g, sub[:-1].astype(np.int64),
                               sub[1:].astype(np.int64), prep.live[tiles] | live_goal)
        self.saved = (idx, np.empty((n, 6)))
        pts, s_win = np.empty((n, 2)), np.empty(n)
        k = _swap_in(idx, h, *g, prep.h, *prep.g, self.saved[1], prep.usable, lat.half_points, pts, s_win)
        self.lambda_min = min(prep.lambda_min, math.exp(h_min) * (1.0 - 1e-9))
        self.window = (pts[:k], s_win[:k])

    def restore(self) -> None:
        if self.saved:
            _swap_out(*self.saved, self.prep.h, *self.prep.g)
        self.saved = ()


@njit
def _tiles_within(lo, hi, gx, gy, reach):
    """The tiles whose box [lo, hi] comes closer to (gx, gy) than ``reach``."""
    out = np.empty(lo.shape[0], dtype=np.int64)
    n = 0
    for t in range(lo.shape[0]):
        dx = max(max(lo[t, 0] - gx, gx - hi[t, 0]), 0.0)
        dy = max(max(lo[t, 1] - gy, gy - hi[t, 1]), 0.0)
        if math.hypot(dx, dy) < reach:
            out[n] = t
            n += 1
    return out[:n]


@njit
def _add_rows(hc, sel, out):
    """out (3, n) += hc[:, sel] (float32)."""
    for i in range(sel.shape[0]):
        j = sel[i]
        out[0, i] += hc[0, j]
        out[1, i] += hc[1, j]
        out[2, i] += hc[2, j]


@njit
def _swap_in(idx, h_new, gxx_new, gxy_new, gyy_new, h, gxx, gxy, gyy, saved, usable, points, pts, s_win):
    """Write the goal window's H and G at the lattice points ``idx``, keeping the old values in ``saved`` (n, 6);
    the usable ones' points and sqrt λ_min go to ``pts`` and ``s_win`` (their count is returned)."""
    k = 0
    for i in range(idx.shape[0]):
        j = idx[i]
        saved[i, 0], saved[i, 1], saved[i, 2] = h[j, 0], h[j, 1], h[j, 2]
        saved[i, 3], saved[i, 4], saved[i, 5] = gxx[j], gxy[j], gyy[j]
        h[j, 0], h[j, 1], h[j, 2] = h_new[i, 0], h_new[i, 1], h_new[i, 2]
        gxx[j], gxy[j], gyy[j] = gxx_new[i], gxy_new[i], gyy_new[i]
        if usable[j]:
            pts[k, 0], pts[k, 1] = points[j, 0], points[j, 1]
            s_win[k] = sqrt_lambda_min(gxx_new[i], gxy_new[i], gyy_new[i])
            k += 1
    return k


@njit
def _swap_out(idx, saved, h, gxx, gxy, gyy):
    """Undo ``_swap_in``."""
    for i in range(idx.shape[0] - 1, -1, -1):
        j = idx[i]
        h[j, 0], h[j, 1], h[j, 2] = saved[i, 0], saved[i, 1], saved[i, 2]
        gxx[j], gxy[j], gyy[j] = saved[i, 3], saved[i, 4], saved[i, 5]


def field_for(planner, prep: PreparedMap, goal: np.ndarray):
    """(tables, h, G, lambda_min, window, undo): the field for this goal. A reusable preparation gets the goal's
    windowed term in place (``undo`` restores it; ``window``: its usable nodes' points and sqrt λ_min, for the
    search's bound); otherwise everything is computed for this goal (``window`` None)."""
    if prep.reusable:       # the goal row's constants do not depend on where the goal is: only its position moves
        tab = prep.tables.with_goal(goal)
        term = GoalTerm(planner, prep, tab)
        return tab, prep.h, prep.g, term.lambda_min, term.window, term.restore
    tab = planner.field.tables(prep.discs, goal)
    lat = prep.lattice
    perm, ranges, pts = lat.tiles(True, TILE)
    if tab is not None:
        hc, live = compose_rows(tab, pts, np.float32, ranges=ranges, cutoff=FIELD_CUTOFF, return_live=True)
        h, g, lam = lattice_field(planner, lat, hc, live)
    else:                                            # the torch reference field
        h, *g, lam = planner.field.lattice(None, prep.discs, goal, lat.half_points, None)
    return tab, h, tuple(g), lam, None, lambda: None
