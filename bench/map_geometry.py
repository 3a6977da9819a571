"""Grid geometry of the map bench (``bench.maps``), written apart from the planner's own code.

Nav2's inscribed-radius convention: every blocked cell is a closed square, the robot a disc of radius r;
a point is in collision when it is within r of a blocked square. Nothing here imports the planner's
collision code (``plan.map_collision``, ``world.grid_geometry``): the bench's verdicts on paths are an
independent check of the planner's claims.

* :func:`centre_clearance`: exact distance from every cell centre to the nearest blocked square (0 in a
  blocked cell; +inf beyond ``reach``).
* :func:`dense_check`: a polyline sampled every ``delta`` (1 mm) with the exact point-to-square distance at
  every sample that could be the closest (an EDT lower bound prunes the others). The distance to a convex
  set is 1-Lipschitz along a segment, so a polyline whose samples (spacing <= delta) are all farther than
  r + delta/2 is collision-free (certified), one with a sample within r collides, and the rare case in
  between is resampled at delta/100 (twice) before it is called "uncertain" (counted as not free).
* :func:`reference_graph` / :func:`grid_graph`: scipy CSR graphs over the safe cells (centre clearance > r):
  16 neighbours whose segments stay in safe cells (the length reference), 8 neighbours (the speed baseline).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix

OFFSETS_8 = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
KNIGHT = ((1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1))
OFFSETS_16 = OFFSETS_8 + KNIGHT           # (dj, di): columns, rows


def boundary_cells(blocked: np.ndarray) -> np.ndarray:
    """Blocked cells with a non-blocked 4-neighbour (the outside counts as non-blocked)."""
    p = np.pad(blocked, 1, constant_values=False)
    interior = p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    return blocked & ~interior


@numba.njit(cache=True)
def _paint(bi, bj, H, W, res, K, reach, out):
    for n in range(bi.shape[0]):
        i0, j0 = bi[n], bj[n]
        for di in range(-K, K + 1):
            i = i0 + di
            if i < 0 or i >= H:
                continue
            ey = max(abs(di) - 0.5, 0.0)
            for dj in range(-K, K + 1):
                j = j0 + dj
                if j < 0 or j >= W:
                    continue
                ex = max(abs(dj) - 0.5, 0.0)
                d = res * math.sqrt(ex * ex + ey * ey)
                if d <= reach and d < out[i, j]:
                    out[i, j] = d


def centre_clearance(blocked: np.ndarray, resolution: float, reach: float) -> np.ndarray:
    """(H, W) exact distance (m) from each cell centre to the nearest blocked square, +inf beyond ``reach``."""
    H, W = blocked.shape
    out = np.full((H, W), np.inf)
    bi, bj = np.nonzero(boundary_cells(blocked))
    K = int(math.ceil(reach / resolution)) + 1
    _paint(bi.astype(np.int64), bj.astype(np.int64), H, W, float(resolution), K, float(reach), out)
    out[blocked] = 0.0
    return out


@numba.njit(cache=True)
def _point_distance(blocked, res, ox, oy, x, y, K):
    """Exact distance from (x, y) to the blocked squares within K cells of its cell (+inf if none)."""
    H, W = blocked.shape
    ci = int(math.floor((y - oy) / res))
    cj = int(math.floor((x - ox) / res))
    best = np.inf
    for i in range(max(ci - K, 0), min(ci + K + 1, H)):
        y0 = oy + i * res
        dy = max(max(y0 - y, y - (y0 + res)), 0.0)
        if dy >= best:
            continue
        for j in range(max(cj - K, 0), min(cj + K + 1, W)):
            if blocked[i, j]:
                x0 = ox + j * res
                dx = max(max(x0 - x, x - (x0 + res)), 0.0)
                d = math.sqrt(dx * dx + dy * dy)
                if d < best:
                    best = d
    return best


@numba.njit(cache=True)
def _polyline_min_distance(path, blocked, lower, res, ox, oy, delta, K):
    """Min over samples (spacing <= delta, both ends of every segment included) of the exact distance to the
    blocked squares; ``lower`` (H, W) is a lower bound of that distance for any point of a cell (prunes)."""
    H, W = blocked.shape
    best = np.inf
    for s in range(path.shape[0] - 1):
        ax, ay = path[s, 0], path[s, 1]
        bx, by = path[s + 1, 0], path[s + 1, 1]
        L = math.sqrt((bx - ax) ** 2 + (by - ay) ** 2)
        n = max(1, int(math.ceil(L / delta)))
        for t in range(n + 1):
            f = t / n
            x, y = ax + (bx - ax) * f, ay + (by - ay) * f
            i = int(math.floor((y - oy) / res))
            j = int(math.floor((x - ox) / res))
            if 0 <= i < H and 0 <= j < W and lower[i, j] >= best:
                continue
            d = _point_distance(blocked, res, ox, oy, x, y, K)
            if d < best:
                best = d
    return best


class DenseChecker:
    """The bench's own collision test of polylines against a map's blocked squares grown by ``robot_radius``."""

    def __init__(self, blocked: np.ndarray, resolution: float, origin, robot_radius: float, delta: float = 1e-3,
                 window: float = 0.6):
        self.blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
        self.res, self.ox, self.oy = float(resolution), float(origin[0]), float(origin[1])
        self.r, self.delta = float(robot_radius), float(delta)
        H, W = blocked.shape
        self.bounds = (self.ox, self.ox + W * self.res, self.oy, self.oy + H * self.res)
        # exact search window: every square within `window` m of a sample is examined (clearances are exact
        # up to window; farther ones are reported as >= window - r)
        self.K = int(math.ceil(max(window, self.r + 4 * delta) / self.res)) + 1
        self.window = (self.K - 1) * self.res
        if blocked.any():    # centre-to-centre EDT minus a cell diagonal: a lower bound for any point of the cell
            edt = ndimage.distance_transform_edt(~self.blocked) * self.res
            self.lower = np.maximum(edt - math.sqrt(2.0) * self.res, 0.0)
        else:
            self.lower = np.full(blocked.shape, np.inf)

    def min_distance(self, path: np.ndarray, delta: float) -> float:
        p = np.ascontiguousarray(np.asarray(path, float).reshape(-1, 2))
        if len(p) == 1:
            p = np.vstack([p, p])
        d = _polyline_min_distance(p, self.blocked, self.lower, self.res, self.ox, self.oy, float(delta), self.K)
        return min(d, self.window)

    def check(self, path, start=None, goal=None) -> dict:
        """{returned, free, status, clearance, inside, ends, length}: status "free" (certified), "collision",
        "uncertain" (within 1e-7 m of the limit after resampling; not free), or "none" (no path)."""
        path = np.asarray(path, float).reshape(-1, 2)
        if len(path) < 2:
            return {"returned": False, "free": False, "status": "none", "clearance": None, "inside": None,
                    "ends": None, "length": None}
        xmin, xmax, ymin, ymax = self.bounds
        tol = 1e-9
        inside = bool(np.all((path[:, 0] >= xmin - tol) & (path[:, 0] <= xmax + tol)
                             & (path[:, 1] >= ymin - tol) & (path[:, 1] <= ymax + tol)))
        ends = True
        if start is not None and goal is not None:
            ends = bool(np.allclose(path[0], start, atol=1e-6) and np.allclose(path[-1], goal, atol=1e-6))
        delta, status, d = self.delta, "uncertain", math.inf
        for _ in range(3):
            d = self.min_distance(path, delta)
            if d - delta / 2 > self.r:
                status = "free"
                break
            if d <= self.r:
                status = "collision"
                break
            delta /= 100.0
        length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
        free = status == "free" and inside and ends
        return {"returned": True, "free": free, "status": status, "clearance": float(d - self.r), "inside": inside,
                "ends": ends, "length": length}


def _edges(safe: np.ndarray, offsets, through: bool):
    """(src, dst, dj, di) of the edges between safe cells (flat indices); with ``through`` a knight move also
    needs the two cells its segment crosses (a diagonal touches its side cells only at the shared corner,
    which belongs to the closed end squares)."""
    H, W = safe.shape
    out = []
    for dj, di in offsets:
        i0, i1 = max(0, -di), H - max(0, di)
        j0, j1 = max(0, -dj), W - max(0, dj)
        ok = safe[i0:i1, j0:j1] & safe[i0 + di:i1 + di, j0 + dj:j1 + dj]
        if through and abs(di) + abs(dj) == 3:
            if abs(di) == 2:        # crosses (i + di/2, j) and (i + di/2, j + dj)
                h = di // 2
                ok &= safe[i0 + h:i1 + h, j0:j1] & safe[i0 + h:i1 + h, j0 + dj:j1 + dj]
            else:                   # crosses (i, j + dj/2) and (i + di, j + dj/2)
                h = dj // 2
                ok &= safe[i0:i1, j0 + h:j1 + h] & safe[i0 + di:i1 + di, j0 + h:j1 + h]
        ii, jj = np.nonzero(ok)
        src = (ii + i0) * W + (jj + j0)
        out.append((src, src + di * W + dj, math.hypot(dj, di)))
    return out


def grid_graph(safe: np.ndarray, resolution: float, offsets, through: bool) -> csr_matrix:
    """Euclidean graph over the safe cells (nodes: every cell, row-major), edge weight = centre distance (m)."""
    parts = _edges(safe, offsets, through)
    src = np.concatenate([p[0] for p in parts])
    dst = np.concatenate([p[1] for p in parts])
    w = np.concatenate([np.full(len(p[0]), p[2] * resolution) for p in parts])
    n = safe.size
    return csr_matrix((w, (src, dst)), shape=(n, n))


def reference_graph(safe: np.ndarray, resolution: float) -> csr_matrix:
    """The length reference: 16 neighbours whose segments stay in safe cells."""
    return grid_graph(safe, resolution, OFFSETS_16, through=True)


def chain(pred: np.ndarray, s: int, t: int) -> list[int]:
    """Nodes s -> t of a scipy predecessor array rooted at s."""
    out = [t]
    while out[-1] != s:
        out.append(int(pred[out[-1]]))
    return out[::-1]
