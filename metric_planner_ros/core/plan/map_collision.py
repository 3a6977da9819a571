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
from scipy import ndimage

from ..compile import njit
from .lattice import Lattice


def unsafe_cells(blocked: np.ndarray, resolution: float, clearance: float) -> np.ndarray:
    """bool (H, W): cells whose square may lie within ``clearance`` metres of a blocked square (blocked ones too)."""
    if not blocked.any():
        return np.zeros(blocked.shape, dtype=bool)
    d = ndimage.distance_transform_edt(~blocked) * resolution          # centre to the nearest blocked centre
    return d <= clearance + math.sqrt(2.0) * resolution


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
    bad = np.zeros((nx * ny, D), dtype=np.bool_)
    for i in range(ny):
        for j in range(nx):
            ax, ay = (xmin + j * hx - ox) / res, (ymin + i * hy - oy) / res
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
