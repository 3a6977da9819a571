"""Exact collision geometry against an occupancy grid itself (Nav2's inscribed-radius convention).

Every blocked cell is the closed axis-aligned square ``[ox + j*s, ox + (j+1)*s] x [oy + i*s, ...]``
(row i, column j, resolution s); the robot is a disc of ``robot_radius``, so a configuration is in
collision when it lies in a square inflated by the radius (a rounded square). Clearances are the
exact Euclidean distance to the nearest blocked square minus ``robot_radius``; the distance is 0 on
or inside a square (no penetration depth), so a clearance is >= -robot_radius, and +inf when
nothing is blocked. The outside of the map is not an obstacle here (bounds are the planner's
business); :func:`point_blocked` reports it separately (closed map rectangle, like Scene bounds).

Exactness with pruning: a segment's distance is attained at a *boundary* blocked cell (one with a
non-blocked 4-neighbour, the outside counting as non-blocked) unless an endpoint lies in a blocked
square (then it is 0). Each segment is cut into pieces of at most ``_PIECE`` cells; for a piece the
boundary cells in its bounding box grown by R are examined exactly (segment-to-square distance:
0 if they intersect (slab test), else the minimum of the endpoints-to-square and the
corners-to-segment distances); R grows until a square within R is found (or R reaches the best
distance so far, or the box covers the map), so the answer is exact, never sampled.

Measured on the 2-core machine (``python -m metric_planner_ros.core.world.grid_geometry MAP.yaml``;
a collision-free random walk of 200 segments, robot_radius 0.2 m): building GridGeometry 0.2 ms
(tb3_sandbox) to 4 ms (2000x2000); ``polyline_clearance`` 10-28 ms, ``segments_clearance`` (exact
per segment, no early exit) 39-80 ms, on tb3_sandbox, warehouse_large and 2000x2000 rooms /
warehouse maps (segments of ~10 and ~60 cells). Paths that collide return early (~1 ms).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .geometry import segment_point_distance
from .occupancy import MapError, OccupancyMap, Problem

__all__ = ["GridGeometry", "PointCheck", "polyline_grid_clearance", "segments_grid_clearance", "point_blocked",
           "points_grid_clearance", "segment_square_distance"]

_PIECE = 32          # cells per piece of a long segment
_R0 = 2.0            # first search margin (cells)


class PointCheck(NamedTuple):
    """Per point: inside an inflated blocked square; outside the (closed) map rectangle."""

    blocked: np.ndarray | bool
    outside: np.ndarray | bool


def segment_square_distance(a: np.ndarray, b: np.ndarray, x0, x1, y0, y1) -> np.ndarray:
    """Exact distance from segment [a, b] (2,) to the closed boxes [x0, x1] x [y0, y1] (arrays (K,))."""
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])

    def box_dist(px, py):
        return np.hypot(np.maximum(np.maximum(x0 - px, px - x1), 0.0), np.maximum(np.maximum(y0 - py, py - y1), 0.0))

    d = np.minimum(box_dist(ax, ay), box_dist(bx, by))
    if ax == bx and ay == by:
        return d
    seg_a, seg_b = np.array([ax, ay]), np.array([bx, by])
    for cx, cy in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
        d = np.minimum(d, segment_point_distance(seg_a, seg_b, np.stack([cx, cy], -1)))
    lo, hi = np.zeros_like(d), np.ones_like(d)
    for p, q, lo_b, hi_b in ((ax, bx - ax, x0, x1), (ay, by - ay, y0, y1)):
        if q == 0.0:
            out = (p < lo_b) | (p > hi_b)
            lo = np.where(out, np.inf, lo)
        else:
            with np.errstate(over="ignore"):            # a tiny q: +-inf bounds are the right answer
                t1, t2 = (lo_b - p) / q, (hi_b - p) / q
            lo, hi = np.maximum(lo, np.minimum(t1, t2)), np.minimum(hi, np.maximum(t1, t2))
    return np.where(lo <= hi, 0.0, d)


def _as_points(p, fld: str) -> np.ndarray:
    try:
        arr = np.asarray(p, dtype=float)
    except (TypeError, ValueError):
        raise MapError([Problem(fld, "BAD_TYPE", f"expected (N, 2) numbers, got {type(p).__name__}")]) from None
    if arr.ndim == 1 and arr.size == 2:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise MapError([Problem(fld, "BAD_TYPE", f"expected (N, 2) points, got shape {arr.shape}")])
    if not np.isfinite(arr).all():
        raise MapError([Problem(fld, "NON_FINITE", "non-finite coordinate")])
    return arr


def _radius(robot_radius) -> float:
    r = float(robot_radius)
    if not (math.isfinite(r) and r >= 0):
        raise MapError([Problem("robot_radius", "BAD_VALUE", f"must be finite and >= 0, got {robot_radius!r}")])
    return r


class GridGeometry:
    """Prepared exact geometry of a blocked grid (boundary cells); build once per map, query many times."""

    def __init__(self, blocked: np.ndarray, resolution: float, origin_xy=(0.0, 0.0)):
        problems = []
        b = np.asarray(blocked)
        if b.ndim != 2 or b.size == 0 or b.dtype != bool:
            problems.append(Problem("blocked", "BAD_TYPE", f"expected a non-empty 2-D bool array, got {b.dtype} {b.shape}"))
        try:
            s = float(resolution)
        except (TypeError, ValueError):
            s = math.nan
        if isinstance(resolution, bool) or not (math.isfinite(s) and s > 0):
            problems.append(Problem("resolution", "BAD_VALUE", f"must be a finite number > 0, got {resolution!r}"))
        o = np.asarray(origin_xy, dtype=float).reshape(-1)
        if o.shape != (2,) or not np.isfinite(o).all():
            problems.append(Problem("origin_xy", "BAD_VALUE", f"expected 2 finite numbers, got {origin_xy!r}"))
        if problems:
            raise MapError(problems, context="grid")
        self.blocked = b.copy()
        self.blocked.setflags(write=False)
        self.resolution, self.origin = s, (float(o[0]), float(o[1]))
        self.height, self.width = b.shape
        p = np.pad(b, 1, constant_values=False)
        interior = p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
        self.boundary = b & ~interior
        self.boundary.setflags(write=False)
        self.any_blocked = bool(b.any())

    @classmethod
    def from_map(cls, occupancy_map: OccupancyMap) -> "GridGeometry":
        """The geometry of a map's blocked cells."""
        return cls(occupancy_map.blocked, occupancy_map.resolution, occupancy_map.origin[:2])

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        ox, oy = self.origin
        return ox, ox + self.width * self.resolution, oy, oy + self.height * self.resolution

    # ------------------------------------------------------------------ internals
    def _cell_range(self, lo: float, hi: float, origin: float, n: int) -> tuple[int, int]:
        """Inclusive index range of cells whose closed extent meets [lo, hi] (one cell of slack), clipped."""
        s = self.resolution
        i0 = max(math.floor((lo - origin) / s) - 1, 0) if math.isfinite(lo) else 0
        i1 = min(math.floor((hi - origin) / s) + 1, n - 1) if math.isfinite(hi) else n - 1
        return i0, i1

    def _squares(self, rows: np.ndarray, cols: np.ndarray):
        s, (ox, oy) = self.resolution, self.origin
        return ox + cols * s, ox + (cols + 1) * s, oy + rows * s, oy + (rows + 1) * s

    def _in_blocked(self, pts: np.ndarray) -> np.ndarray:
        """(N,) points on or inside a blocked square."""
        s, (ox, oy) = self.resolution, self.origin
        out = np.zeros(len(pts), bool)
        ju = np.floor(np.clip((pts[:, 0] - ox) / s, -2.0, self.width + 2.0)).astype(np.int64)
        iu = np.floor(np.clip((pts[:, 1] - oy) / s, -2.0, self.height + 2.0)).astype(np.int64)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                i, j = iu + di, ju + dj
                ok = (i >= 0) & (i < self.height) & (j >= 0) & (j < self.width)
                ok[ok] = self.blocked[i[ok], j[ok]]
                if ok.any():
                    x0, x1, y0, y1 = self._squares(i[ok], j[ok])
                    px, py = pts[ok, 0], pts[ok, 1]
                    out[np.flatnonzero(ok)[(px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)]] = True
        return out

    def _piece(self, a: np.ndarray, b: np.ndarray, limit: float) -> float:
        """Exact distance from [a, b] to the blocked squares when < limit; otherwise some value >= limit."""
        s = self.resolution
        R = _R0 * s
        xlo, xhi, ylo, yhi = min(a[0], b[0]), max(a[0], b[0]), min(a[1], b[1]), max(a[1], b[1])
        while True:
            Rq = min(R, limit)
            i0, i1 = self._cell_range(ylo - Rq, yhi + Rq, self.origin[1], self.height)
            j0, j1 = self._cell_range(xlo - Rq, xhi + Rq, self.origin[0], self.width)
            whole = i0 == 0 and j0 == 0 and i1 == self.height - 1 and j1 == self.width - 1
            dmin = math.inf
            if i0 <= i1 and j0 <= j1:
                rows, cols = np.nonzero(self.boundary[i0:i1 + 1, j0:j1 + 1])
                if rows.size:
                    dmin = float(segment_square_distance(a, b, *self._squares(rows + i0, cols + j0)).min())
            if dmin <= Rq or whole or Rq >= limit:
                return dmin
            R = dmin if math.isfinite(dmin) else R * 4.0

    def _segment(self, a: np.ndarray, b: np.ndarray, limit: float) -> float:
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (_PIECE * self.resolution)))
        pts = a + (b - a) * (np.arange(n + 1) / n)[:, None]
        pts[-1] = b
        best = limit
        for k in range(n):
            best = min(best, self._piece(pts[k], pts[k + 1], best))
            if best == 0.0:
                break
        return best

    # ------------------------------------------------------------------ queries
    def segments_clearance(self, a, b, robot_radius: float = 0.0) -> np.ndarray:
        """Per segment (E,): exact distance from [a_e, b_e] to the blocked squares minus robot_radius."""
        A, B, r = _as_points(a, "a"), _as_points(b, "b"), _radius(robot_radius)
        if A.shape != B.shape:
            raise MapError([Problem("b", "BAD_TYPE", f"a and b differ in shape: {A.shape} vs {B.shape}")])
        out = np.full(len(A), math.inf)
        if self.any_blocked and len(A):
            hit = self._in_blocked(A) | self._in_blocked(B)
            for e in range(len(A)):
                out[e] = 0.0 if hit[e] else self._segment(A[e], B[e], math.inf)
        return out - r

    def polyline_clearance(self, path, robot_radius: float = 0.0) -> float:
        """Exact minimum distance from a polyline (N, 2) to the blocked squares minus robot_radius."""
        P, r = _as_points(path, "path"), _radius(robot_radius)
        if not self.any_blocked or len(P) == 0:
            return math.inf
        if self._in_blocked(P).any():
            return -r
        if len(P) == 1:
            return self._piece(P[0], P[0], math.inf) - r
        best = math.inf
        for k in range(len(P) - 1):
            best = min(best, self._segment(P[k], P[k + 1], best))
            if best == 0.0:
                break
        return best - r

    def point_clearance(self, points, robot_radius: float = 0.0) -> np.ndarray:
        """Per point (N,): exact distance to the blocked squares minus robot_radius."""
        P, r = _as_points(points, "points"), _radius(robot_radius)
        out = np.full(len(P), math.inf)
        if self.any_blocked and len(P):
            inside = self._in_blocked(P)
            out[inside] = 0.0
            for k in np.flatnonzero(~inside):
                out[k] = self._piece(P[k], P[k], math.inf)
        return out - r

    def point_blocked(self, points, robot_radius: float = 0.0) -> PointCheck:
        """Blocked (within robot_radius of a blocked square) and outside (the closed map rectangle) per point.

        A single point (2,) gives two bools; (N, 2) points give two (N,) arrays.
        """
        single = np.ndim(points) == 1
        P, r = _as_points(points, "p"), _radius(robot_radius)
        xmin, xmax, ymin, ymax = self.bounds
        outside = (P[:, 0] < xmin) | (P[:, 0] > xmax) | (P[:, 1] < ymin) | (P[:, 1] > ymax)
        blocked = self._in_blocked(P) if self.any_blocked else np.zeros(len(P), bool)
        if r > 0 and self.any_blocked:
            for k in np.flatnonzero(~blocked):
                blocked[k] = self._piece(P[k], P[k], math.nextafter(r, math.inf)) <= r
        if single:
            return PointCheck(bool(blocked[0]), bool(outside[0]))
        return PointCheck(blocked, outside)


def segments_grid_clearance(a, b, blocked, resolution, origin_xy=(0.0, 0.0), robot_radius=0.0) -> np.ndarray:
    """Per segment (E,): exact distance to the blocked squares minus robot_radius (+inf if none blocked)."""
    return GridGeometry(blocked, resolution, origin_xy).segments_clearance(a, b, robot_radius)


def polyline_grid_clearance(path, blocked, resolution, origin_xy=(0.0, 0.0), robot_radius=0.0) -> float:
    """Exact minimum distance from a polyline (N, 2) to the blocked squares minus robot_radius."""
    return GridGeometry(blocked, resolution, origin_xy).polyline_clearance(path, robot_radius)


def points_grid_clearance(points, blocked, resolution, origin_xy=(0.0, 0.0), robot_radius=0.0) -> np.ndarray:
    """Per point (N,): exact distance to the blocked squares minus robot_radius."""
    return GridGeometry(blocked, resolution, origin_xy).point_clearance(points, robot_radius)


def point_blocked(p, blocked, resolution, origin_xy=(0.0, 0.0), robot_radius=0.0) -> PointCheck:
    """(blocked, outside) for a point (2,) or points (N, 2); see GridGeometry.point_blocked."""
    return GridGeometry(blocked, resolution, origin_xy).point_blocked(p, robot_radius)


def _main() -> None:  # pragma: no cover - the measurement in the module docstring
    import sys
    import time
    from .occupancy import load_map
    rng = np.random.default_rng(0)
    for path in sys.argv[1:]:
        m = load_map(path)
        t = time.perf_counter()
        g = GridGeometry.from_map(m)
        t_init = time.perf_counter() - t
        free = np.argwhere(~m.blocked)
        for step in (10, 60):                      # a collision-free random walk of 200 segments, ~step cells
            while True:
                p0 = np.array(m.map_to_world(*free[rng.integers(len(free))][::-1]))
                if g.point_clearance(p0)[0] > 0.3:
                    break
            pts = [p0]
            while len(pts) < 201:
                q = pts[-1] + rng.normal(0.0, step * m.resolution, 2)
                if g.segments_clearance(pts[-1], q)[0] > 0.25:
                    pts.append(q)
            P = np.array(pts)
            t = time.perf_counter()
            c = g.polyline_clearance(P, 0.2)
            t1 = time.perf_counter() - t
            t = time.perf_counter()
            g.segments_clearance(P[:-1], P[1:], 0.2)
            t2 = time.perf_counter() - t
            print(f"{path}: GridGeometry {t_init * 1e3:.1f} ms; 200 free segments of ~{step} cells: polyline "
                  f"{t1 * 1e3:.1f} ms (clearance {c:.3f} m), per-segment {t2 * 1e3:.1f} ms")


if __name__ == "__main__":  # pragma: no cover
    _main()
