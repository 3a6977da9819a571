"""Blocked grid cells -> discs (x, y, r), the paper's obstacle primitive; deterministic, vectorised.

Guarantees of :func:`cover_with_discs` (tested with hypothesis against brute force):

* **cover**: every blocked cell's closed square lies inside one disc (checked by its 4 corners);
* **tightness**: every point of every disc is within ``max_overshoot`` of a blocked cell (or of the
  outside of the map when ``outside_blocked``): a disc centred at c has r <= d(c) + max_overshoot,
  d(c) the distance from c to the nearest free cell's square, and is then shrunk to the farthest
  corner of the cells credited to it;
* **determinism**: the output depends only on the input (no randomness, no hash order).

Method (cell units). d(c) at cell centres: exact (nearest free *square*, by a local search over
offsets in increasing distance) where the Euclidean distance transform D of the blocked cells is
<= 3, the lower bound D - sqrt(2)/2 elsewhere (at most 0.21 cells short), so r never exceeds the
bound above. Then largest discs first, a multi-scale tiling: for odd tile sizes a = a_max ... 5, 3
(ratio ~1.5), in 4 shifted tilings each, a tile holding uncovered blocked cells gets a disc at its
centre cell, or else at its uncovered cell of largest allowed radius (which follows walls the
tiling misses), when that radius reaches all the tile's uncovered blocked cells. A disc marks the
blocked cells it fully contains (row spans, exact corner test) and is credited with those it
covered first. Last, every still uncovered cell picks the blocked cell within 2 cells whose allowed
disc holds it with the largest radius (itself at worst: r >= sqrt(2)/2 from d >= 1/2, hence the
minimum max_overshoot (sqrt(2) - 1)/2 cell), and the distinct picks become discs. So a 1-cell wall
is a chain of one small disc per cell, a thick region a few large discs, and the unknown ring of
a SLAM map (``outside_blocked``) a handful of discs reaching outside the map.

``covered_extra_area`` is the area of the union of the discs over free cells *inside the map*:
free cells inside a disc count whole; a partly covered one by Simpson's rule over 2 * ``area_samples``
+ 1 lines (default 8: 17 lines), on each the union of the exact chords of its discs sampled at 64
points: an estimate, 2-3 % high against a 200 x 200-point-per-cell brute force on random masks and
on an isolated cell (the sqrt ends of the chords).

Measured on the 2-core machine, load average ~2.5 from other jobs, so times are upper-ish
(``python -m metric_planner_ros.core.world.decompose MAP.yaml ...``; maps from ``python -m
metric_planner_ros.core.research.maps``, seed 0; outside blocked): time, discs, discs per blocked
cell and extra area / blocked area at the default max_overshoot 0.5 cell, then discs, discs per
cell and extra area at max_overshoot = 1 cell (3-cell walls need it to take 3 x 3 cells per disc):

===============================================  ======  =======  =====  =====  =======  =====  =====
map (blocked cells)                              time    discs    /cell  extra  1 cell   /cell  extra
===============================================  ======  =======  =====  =====  =======  =====  =====
tb3_sandbox 384x384 @ 0.05 (139 553)             0.05 s  500      0.004  0.001  269      0.002  0.002
warehouse_large 1000x1700 @ 0.03 (427 482)       0.49 s  17 790   0.042  0.016  9 406    0.022  0.027
warehouse 2000x2000 @ 0.03 (1 021 363)           1.5 s   44 123   0.043  0.016  22 161   0.022  0.028
rooms 2000x2000 @ 0.05, 3-cell walls (371 199)   2.1 s   103 239  0.28   0.041  39 831   0.107  0.23
corridors 2000x2000 @ 0.05 (971 968)             3.2 s   184 715  0.19   0.077  104 279  0.107  0.088
blobs 2000x2000 @ 0.05 (1 590 445)               1.6 s   23 498   0.015  0.004  11 654   0.007  0.007
===============================================  ======  =======  =====  =====  =======  =====  =====

On 2000x2000 maps, 0.6-1 s of that is the area bookkeeping (``covered_extra_area``), 0.4 s the EDT.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .occupancy import MapError, OccupancyMap, Problem

__all__ = ["MIN_OVERSHOOT_CELLS", "DEFAULT_OVERSHOOT_CELLS", "DiscCover", "cover_with_discs", "cover_map"]

MIN_OVERSHOOT_CELLS = (math.sqrt(2.0) - 1.0) / 2.0 + 1e-9   # an isolated cell needs r = sqrt(2)/2 from d = 1/2
DEFAULT_OVERSHOOT_CELLS = 0.5
_EXACT_UPTO = 3.0          # exact d(c) where the centre EDT <= this; lower bound beyond
_LEVEL_RATIO = 1.5
_REACH = 2            # the final pass looks this many cells around each uncovered cell
_CHUNK = 1 << 22           # (disc, cell) pairs per vectorised chunk
_SQRT1_2 = math.sqrt(0.5)


@dataclass(frozen=True, eq=False)
class DiscCover:
    """Discs (N, 3) world (x, y, r) covering every blocked cell, with area bookkeeping (m^2)."""

    discs: np.ndarray
    blocked_area: float
    covered_extra_area: float
    n_blocked_cells: int
    resolution: float
    max_overshoot: float

    @property
    def n_discs(self) -> int:
        return int(len(self.discs))

    @property
    def discs_per_blocked_cell(self) -> float:
        return self.n_discs / self.n_blocked_cells if self.n_blocked_cells else 0.0


def _free_distance(blocked: np.ndarray, outside_blocked: bool) -> np.ndarray:
    """d(c) in cells from each blocked cell centre to the nearest free square (0 on free cells; see module doc)."""
    H, W = blocked.shape
    grid = blocked if outside_blocked else np.pad(blocked, 1, constant_values=False)
    if grid.all():
        return np.where(blocked, np.inf, 0.0)
    D = ndimage.distance_transform_edt(grid)
    if not outside_blocked:
        D = D[1:-1, 1:-1]
    d = np.where(blocked, D - _SQRT1_2, 0.0)
    rows, cols = np.nonzero(blocked & (D <= _EXACT_UPTO))
    if rows.size:
        k = int(math.ceil(_EXACT_UPTO + 0.25))
        pad = k + 1
        free = np.pad(~blocked, pad, constant_values=not outside_blocked)
        oy, ox = np.mgrid[-k:k + 1, -k:k + 1]
        oy, ox = oy.ravel(), ox.ravel()
        keep = (np.hypot(oy, ox) <= _EXACT_UPTO + 0.25) & ((oy != 0) | (ox != 0))
        oy, ox = oy[keep], ox[keep]
        g = np.hypot(np.maximum(np.abs(oy) - 0.5, 0.0), np.maximum(np.abs(ox) - 0.5, 0.0))
        order = np.lexsort((ox, oy, g))
        val = np.full(rows.size, np.inf)
        todo = np.arange(rows.size)
        for i in order:
            hit = free[rows[todo] + pad + oy[i], cols[todo] + pad + ox[i]]
            val[todo[hit]] = g[i]
            todo = todo[~hit]
            if todo.size == 0:
                break
        d[rows, cols] = np.where(np.isfinite(val), val, d[rows, cols])   # finite for every such cell (D <= 3)
    return d


def _spans(cr: np.ndarray, cc: np.ndarray, rad: np.ndarray, H: int, W: int, inside: bool):
    """Row spans of the cells fully inside (inside=True) or meeting (False) discs at cell centres (cells units).

    Returns (disc index, row, first col, last col) per span, clipped to the map (empty spans dropped).
    """
    if inside:
        R = np.floor(rad - 0.5).astype(np.int64)              # |di| + 1/2 <= rad
    else:
        R = np.ceil(rad + 0.5).astype(np.int64) - 1            # |di| - 1/2 < rad
    R = np.minimum(R, H)
    lo = np.maximum(-R, -cr)
    hi = np.minimum(R, H - 1 - cr)
    n = np.maximum(hi - lo + 1, 0)
    disc = np.repeat(np.arange(len(cr)), n)
    di = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + np.repeat(lo, n)
    r = rad[disc]
    if inside:
        h = np.abs(di) + 0.5
        w = np.floor(np.sqrt(np.maximum(r * r - h * h, 0.0)) - 0.5)
        w -= ((w + 0.5) ** 2 + h * h > r * r)                   # float fix-ups of the exact test
        w += ((w + 1.5) ** 2 + h * h <= r * r)
    else:
        h = np.maximum(np.abs(di) - 0.5, 0.0)
        w = np.ceil(np.sqrt(np.maximum(r * r - h * h, 0.0)) + 0.5) - 1
        w -= (np.maximum(w - 0.5, 0.0) ** 2 + h * h >= r * r) & (w > 0)
        w += (np.maximum(w + 0.5, 0.0) ** 2 + h * h < r * r)
    w = np.minimum(w, W).astype(np.int64)
    c0 = np.maximum(cc[disc] - w, 0)
    c1 = np.minimum(cc[disc] + w, W - 1)
    ok = (w >= 0) & (c1 >= c0)
    return disc[ok], (cr[disc] + di)[ok], c0[ok], c1[ok]


def _cells(spans, limit: int = _CHUNK):
    """Expand spans into (disc, row, col) chunks of at most ~limit cells."""
    disc, row, c0, c1 = spans
    n = c1 - c0 + 1
    ends = np.cumsum(n)
    start = 0
    while start < len(n):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + limit, "right")), start + 1)
        sl = slice(start, stop)
        m = n[sl]
        off = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
        yield np.repeat(disc[sl], m), np.repeat(row[sl], m), np.repeat(c0[sl], m) + off
        start = stop


_PREFIX = np.array([(1 << i) - 1 for i in range(64)] + [(1 << 64) - 1], dtype=np.uint64)   # low-i-bits masks


def _extra_area(cr, cc, rad, blocked: np.ndarray, rows: int) -> float:
    """Area (cells) of the union of the discs over free cells: fully covered cells whole, partly covered ones
    by Simpson's rule over 2 * rows + 1 lines, on each line the union of the discs' exact chords sampled at 64
    points (bit masks OR-ed over the discs)."""
    H, W = blocked.shape
    full = np.zeros(H * W, bool)
    yl = np.arange(2 * rows + 1) / (2 * rows)                      # line heights in the cell, from its bottom
    wl = np.where(np.arange(2 * rows + 1) % 2 == 1, 4.0, 2.0)
    wl[[0, -1]] = 1.0
    wl /= 6.0 * rows * 64                                           # Simpson weights per sampled point
    flats, masks = [], []
    for d, r, c in _cells(_spans(cr, cc, rad, H, W, inside=False), limit=1 << 20):
        flat = r * W + c
        free = ~blocked.ravel()[flat]
        d, flat = d[free], flat[free]
        dy, dx = (cr[d] - r[free]).astype(float), (cc[d] - c[free]).astype(float)   # disc centre - cell
        rd = rad[d]
        inside = (np.abs(dy) + 0.5) ** 2 + (np.abs(dx) + 0.5) ** 2 <= rd * rd
        full[flat[inside]] = True
        p = ~inside
        if not p.any():
            continue
        cy, cx, rd, flat = dy[p] + 0.5, dx[p] + 0.5, rd[p], flat[p]   # disc centre in cell-local units
        h2 = rd[:, None] ** 2 - (yl[None] - cy[:, None]) ** 2
        hw = np.sqrt(np.maximum(h2, 0.0))
        i0 = np.clip(np.ceil((cx[:, None] - hw) * 64 - 0.5), 0, 64).astype(np.int64)
        i1 = np.clip(np.floor((cx[:, None] + hw) * 64 - 0.5), -1, 63).astype(np.int64)
        m = np.where((h2 > 0) & (i1 >= i0), _PREFIX[i1 + 1] & ~_PREFIX[np.minimum(i0, 63)], np.uint64(0))
        flats.append(flat)
        masks.append(m)
    area = float(full.sum())
    if flats:
        uniq, inv = np.unique(np.concatenate(flats), return_inverse=True)
        L = len(yl)
        acc = np.zeros(len(uniq) * L, np.uint64)
        np.bitwise_or.at(acc, (inv[:, None] * L + np.arange(L)).ravel(), np.concatenate(masks).ravel())
        area += float(np.bitwise_count(acc.reshape(-1, L)[~full[uniq]]).sum(0) @ wl)
    return area


def _best_coverers(ur, uc, rad: np.ndarray, H: int, W: int):
    """The final pass: every uncovered cell picks, among the blocked cells within _REACH whose allowed disc holds
    it, the one of largest radius (then nearest, then first in row-major order); the distinct picks are the discs.
    Each cell is among its own candidates, so this never needs more discs than cells."""
    best_r = np.full(len(ur), -np.inf)
    best_d = np.full(len(ur), np.inf)
    best = (ur.astype(np.int64) * W + uc)
    k = _REACH
    offs = sorted(((dy, dx) for dy in range(-k, k + 1) for dx in range(-k, k + 1)), key=lambda o: (o[0], o[1]))
    for dy, dx in offs:
        r, c = ur + dy, uc + dx
        ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        flat = np.where(ok, r.astype(np.int64) * W + c, 0)
        rc = np.where(ok, rad[flat], -np.inf)
        fc2 = (abs(dy) + 0.5) ** 2 + (abs(dx) + 0.5) ** 2
        better = (rc > 0) & (rc * rc >= fc2) & ((rc > best_r) | ((rc == best_r) & (fc2 < best_d)))
        best_r[better], best_d[better], best[better] = rc[better], fc2, flat[better]
    centre = np.unique(best)
    return centre // W, centre % W


def _tile_discs(ur, uc, ru, a: int, sy: int, sx: int, rad: np.ndarray, H: int, W: int):
    """One tiling pass: a disc (centre row, col) per tile whose uncovered blocked cells (ur, uc) it can hold.

    Two centres are tried per tile: the tile's centre cell, then its uncovered cell of largest
    allowed radius (nearest the tile centre on a tie; this one follows walls the tiling misses);
    a disc is kept when its allowed radius reaches every uncovered blocked cell of the tile.
    """
    tr, tc = (ur - sy) // a, (uc - sx) // a
    ntc = (W - sx) // a + 2
    tid = (tr + 1) * ntc + (tc + 1)
    nt = int(tid.max()) + 1
    has = np.zeros(nt, bool)
    has[tid] = True
    tiles = np.flatnonzero(has)
    ttr, ttc = tiles // ntc - 1, tiles % ntc - 1
    tgr = np.zeros(nt, ur.dtype)
    tgc = np.zeros(nt, ur.dtype)
    tgr[tiles] = (np.maximum(sy + ttr * a, 0) + np.minimum(sy + (ttr + 1) * a, H) - 1) // 2   # centre cell of
    tgc[tiles] = (np.maximum(sx + ttc * a, 0) + np.minimum(sx + (ttc + 1) * a, W) - 1) // 2   # the clipped tile
    gr, gc = tgr[tid], tgc[tid]
    kv = ru - 1e-7 * ((ur - gr) ** 2 + (uc - gc) ** 2).astype(float) / (a * a)
    tmax = np.full(nt, -np.inf)
    np.maximum.at(tmax, tid, kv)
    sel = np.full(nt, len(ur))
    top = np.flatnonzero(kv == tmax[tid])
    np.minimum.at(sel, tid[top], top)
    ar, ac = ur[sel[tid]], uc[sel[tid]]
    need_a, need_g = np.zeros(nt), np.zeros(nt)
    np.maximum.at(need_g, tid, (np.abs(ur - gr) + 0.5) ** 2 + (np.abs(uc - gc) + 0.5) ** 2)
    np.maximum.at(need_a, tid, (np.abs(ur - ar) + 0.5) ** 2 + (np.abs(uc - ac) + 0.5) ** 2)
    cg = tgr[tiles].astype(np.int64) * W + tgc[tiles]
    ca = ur[sel[tiles]].astype(np.int64) * W + uc[sel[tiles]]
    rg, ra = rad[cg], rad[ca]                           # -inf on free cells: never a centre
    ok_g = (rg > 0) & (need_g[tiles] <= rg * rg)
    ok_a = ~ok_g & (ra > 0) & (need_a[tiles] <= ra * ra)
    centre = np.concatenate([cg[ok_g], ca[ok_a]])
    return centre // W, centre % W


def _levels(a_max: int) -> list[int]:
    out, a = [], a_max if a_max % 2 else a_max - 1
    while a >= 1:
        out.append(a)
        nxt = int(a / _LEVEL_RATIO)
        nxt = nxt if nxt % 2 else nxt - 1
        a = min(nxt, a - 2)
    return out


def cover_with_discs(blocked: np.ndarray, resolution: float, origin_xy=(0.0, 0.0), max_radius: float | None = None,
                     max_overshoot: float | None = None, outside_blocked: bool = True,
                     area_samples: int = 8) -> DiscCover:
    """Discs (world x, y, r) covering every blocked cell's square, each within max_overshoot of the blocked cells.

    ``max_overshoot`` (m, default 0.5 cell, minimum (sqrt(2) - 1)/2 cell) trades disc count against
    how far discs reach into free space; ``max_radius`` (m, >= sqrt(2)/2 cell) caps the radius;
    ``outside_blocked`` counts the outside of the map as blocked when sizing discs.
    """
    problems: list[Problem] = []
    b = np.asarray(blocked)
    if b.ndim != 2 or b.size == 0 or b.dtype != bool:
        problems.append(Problem("blocked", "BAD_TYPE", f"expected a non-empty 2-D bool array, got {b.dtype} {b.shape}"))
    s = float(resolution) if isinstance(resolution, numbers.Real) and not isinstance(resolution, bool) else math.nan
    if not (math.isfinite(s) and s > 0):
        problems.append(Problem("resolution", "BAD_VALUE", f"must be a finite number > 0, got {resolution!r}"))
    o = np.asarray(origin_xy, dtype=float).reshape(-1)
    if o.shape != (2,) or not np.isfinite(o).all():
        problems.append(Problem("origin_xy", "BAD_VALUE", f"expected 2 finite numbers, got {origin_xy!r}"))
    m = DEFAULT_OVERSHOOT_CELLS * s if max_overshoot is None else (
        float(max_overshoot) if isinstance(max_overshoot, numbers.Real) else math.nan)
    if math.isfinite(s) and not (math.isfinite(m) and m >= MIN_OVERSHOOT_CELLS * s):
        problems.append(Problem("max_overshoot", "BAD_VALUE", f"must be >= (sqrt(2) - 1)/2 cell = "
                                f"{MIN_OVERSHOOT_CELLS * s:.6g} m, got {max_overshoot!r}"))
    if max_radius is not None and math.isfinite(s) and not (isinstance(max_radius, numbers.Real)
                                                           and float(max_radius) >= _SQRT1_2 * s * (1 + 1e-9)):
        problems.append(Problem("max_radius", "BAD_VALUE", f"must be >= sqrt(2)/2 cell = {_SQRT1_2 * s:.6g} m "
                                f"(a disc must hold one cell), got {max_radius!r}"))
    if not isinstance(area_samples, int) or isinstance(area_samples, bool) or not 1 <= area_samples <= 64:
        problems.append(Problem("area_samples", "BAD_VALUE", f"expected an integer in 1..64, got {area_samples!r}"))
    if problems:
        raise MapError(problems, context="disc cover")
    H, W = b.shape
    n_blocked = int(b.sum())
    if n_blocked == 0:
        return DiscCover(np.zeros((0, 3)), 0.0, 0.0, 0, s, m)
    cap = math.hypot(H, W) if max_radius is None else min(float(max_radius) / s, math.hypot(H, W) + 1.0)
    d = _free_distance(b, outside_blocked)
    rad = np.where(b, np.minimum(d + m / s, cap), -np.inf).ravel()
    covered = np.zeros(H * W, bool)
    U = np.flatnonzero(b.ravel())
    ur, uc, ru = (U // W).astype(np.int32), (U % W).astype(np.int32), rad[U]
    out_r, out_c, out_credit = [], [], []
    a_max = int(min(math.sqrt(2.0) * float(rad.max()), max(H, W) + 1))
    for a in _levels(max(a_max, 1)):
        h = a // 2
        for sy, sx in ([(0, 0)] if a == 1 else [(0, 0), (h, h), (0, h), (h, 0)]):
            if U.size == 0:
                break
            if a == 1:
                tcr, tcc = _best_coverers(ur, uc, rad, H, W)
            else:
                tcr, tcc = _tile_discs(ur, uc, ru, a, sy, sx, rad, H, W)
            if tcr.size == 0:
                continue
            credit = np.zeros(len(tcr))
            new = []
            for dd, rr, cl in _cells(_spans(tcr, tcc, rad[tcr * W + tcc], H, W, inside=True)):
                flat = rr * W + cl
                fresh = b.ravel()[flat] & ~covered[flat]
                f_fc = np.hypot(np.abs(rr[fresh] - tcr[dd[fresh]]) + 0.5, np.abs(cl[fresh] - tcc[dd[fresh]]) + 0.5)
                np.maximum.at(credit, dd[fresh], f_fc)
                new.append(flat[fresh])
            for f in new:                                # after the pass: every disc is credited alike
                covered[f] = True
            out_r.append(tcr), out_c.append(tcc), out_credit.append(credit)
            left = ~covered[U]
            U, ur, uc, ru = U[left], ur[left], uc[left], ru[left]
    if U.size:   # pragma: no cover - the a = 1 pass covers every remaining cell
        raise RuntimeError(f"internal error: {U.size} blocked cells left uncovered")
    cr, cc, credit = np.concatenate(out_r), np.concatenate(out_c), np.concatenate(out_credit)
    keep = credit > 0
    cr, cc, credit = cr[keep], cc[keep], credit[keep]
    extra = _extra_area(cr, cc, credit, b, area_samples) * s * s
    pad = 1e-9 * s + 1e-12 * (float(np.abs(o).max()) + max(H, W) * s)   # world-coordinate rounding margin
    discs = np.stack([o[0] + (cc + 0.5) * s, o[1] + (cr + 0.5) * s, credit * s + pad], 1)
    discs.setflags(write=False)
    return DiscCover(discs, n_blocked * s * s, extra, n_blocked, s, m)


def cover_map(occupancy_map: OccupancyMap, **kwargs) -> DiscCover:
    """cover_with_discs of a map's blocked cells at its resolution and origin."""
    return cover_with_discs(occupancy_map.blocked, occupancy_map.resolution, occupancy_map.origin[:2], **kwargs)


def _main() -> None:  # pragma: no cover - the measurement in the module docstring
    import sys
    import time
    from .occupancy import load_map
    for p in sys.argv[1:]:
        m = load_map(p)
        for cells in (DEFAULT_OVERSHOOT_CELLS, 1.0):
            t = time.perf_counter()
            c = cover_map(m, max_overshoot=cells * m.resolution)
            dt = time.perf_counter() - t
            print(f"{p}: {m.width}x{m.height}, {c.n_blocked_cells} blocked, max_overshoot {cells} cell: {dt:.2f} s, "
                  f"{c.n_discs} discs ({c.discs_per_blocked_cell:.4f}/cell), extra/blocked area "
                  f"{c.covered_extra_area / c.blocked_area:.4f}")


if __name__ == "__main__":  # pragma: no cover
    _main()
