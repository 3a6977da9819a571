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
(ratio ~1.3: 13, 9, 5, 3 for a 10-cell radius cap), in 4 shifted tilings each, a tile holding uncovered blocked cells gets a disc at its
centre cell, or else at its uncovered cell of largest allowed radius (which follows walls the
tiling misses), when that radius reaches all the tile's uncovered blocked cells. A disc marks the
blocked cells it fully contains (row spans, exact corner test) and is credited with those it
covered first. Last, every still uncovered cell picks the blocked cell within 2 cells whose allowed
disc holds it with the largest radius (itself at worst: r >= sqrt(2)/2 from d >= 1/2, hence the
minimum max_overshoot (sqrt(2) - 1)/2 cell), and the distinct picks become discs. So a 1-cell wall
is a chain of one small disc per cell, a thick region a few large discs, and the unknown ring of
a SLAM map (``outside_blocked``) a handful of discs reaching outside the map. The distance
transform, the exact d(c), the tiling and the final pass are compiled (``world.cover_kernel``; no
Python loop per cell or per disc).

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
(That table predates the compiled kernels and the tile ratio 1.3; the planner's figures follow.)

The map planner's cover (``plan.map_planner``: the crop of the bench maps, max_overshoot 1.5 cells,
radius cap 0.5 m, ``area=False``; CPU ms per cover, load average ~1-2), numpy passes with tile
sizes 13, 7, 3 (ratio 1.5) against the compiled kernels with 13, 9, 5, 3. The kernels alone give
bit-identical discs (checked on every bench map and 1 900 random masks); the ratio removes the
fringe of small discs that misaligned 7-tiles left along 8-cell walls (corridors: 3 601 -> 1 920
discs; the Router's time follows the disc count) and costs a few percent more discs on maps whose
thick blocks the 7-tiles fitted:

=================================  =====  =====  =====  ======  =====
map (crop)                         old    discs  new    +area   discs
=================================  =====  =====  =====  ======  =====
tb3_sandbox (150x142)              5.0    212    1.3    2.1     218
rooms s0 (400x300)                 18.7   1705   6.4    8.4     987
rooms s2 (700x450 @ 0.04)          41.7   3304   14.0   22.5    2405
corridors s0 (400x400)             36.1   3601   10.2   14.7    1920
corridors s2 (600x260 @ 0.04)      26.0   1285   10.7   14.6    1427
warehouse s2 (900x500 @ 0.03)      56.3   1365   19.4   32.2    1481
blobs s0 (400x376)                 17.5   824    5.8    8.2     816
warehouse_large (1000x1700)        314.6  4977   94.8   134.3   5194
=================================  =====  =====  =====  ======  =====
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .cover_kernel import _cover, _nearest_free, squared_edt
from .occupancy import MapError, OccupancyMap, Problem

__all__ = ["MIN_OVERSHOOT_CELLS", "DEFAULT_OVERSHOOT_CELLS", "DiscCover", "cover_with_discs", "cover_map",
           "squared_edt"]

MIN_OVERSHOOT_CELLS = (math.sqrt(2.0) - 1.0) / 2.0 + 1e-9   # an isolated cell needs r = sqrt(2)/2 from d = 1/2
DEFAULT_OVERSHOOT_CELLS = 0.5
_EXACT_UPTO = 3.0          # exact d(c) where the centre EDT <= this; lower bound beyond
_LEVEL_RATIO = 1.3        # tile sizes 13, 9, 5, 3, 1 (1.5: 13, 7, 3, 1 missed 5, and gave 8-cell walls 1.9x the discs)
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
    D = np.sqrt(squared_edt(~grid))                  # = ndimage.distance_transform_edt(grid), compiled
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
        val = _nearest_free(free, rows.astype(np.int64) + pad, cols.astype(np.int64) + pad,
                            oy[order].astype(np.int64), ox[order].astype(np.int64), g[order])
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
                     area_samples: int = 8, area: bool = True) -> DiscCover:
    """Discs (world x, y, r) covering every blocked cell's square, each within max_overshoot of the blocked cells.

    ``max_overshoot`` (m, default 0.5 cell, minimum (sqrt(2) - 1)/2 cell) trades disc count against
    how far discs reach into free space; ``max_radius`` (m, >= sqrt(2)/2 cell) caps the radius;
    ``outside_blocked`` counts the outside of the map as blocked when sizing discs; ``area=False`` skips the
    area bookkeeping (``covered_extra_area`` is then NaN; the planner does not need it).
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
    a_max = int(min(math.sqrt(2.0) * float(rad.max()), max(H, W) + 1))
    cen, credit, left = _cover(np.array(b, dtype=bool, order="C").ravel(), rad, H, W,   # writable: one signature
                               np.array(_levels(max(a_max, 1)), np.int64), _REACH)
    if left:   # pragma: no cover - the a = 1 pass covers every remaining cell
        raise RuntimeError(f"internal error: {left} blocked cells left uncovered")
    keep = credit > 0
    cr, cc, credit = cen[keep] // W, cen[keep] % W, credit[keep]
    extra = _extra_area(cr, cc, credit, b, area_samples) * s * s if area else math.nan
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
