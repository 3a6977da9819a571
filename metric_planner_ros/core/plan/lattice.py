"""The planning lattice: graph nodes, the half-spacing lattice that holds every edge midpoint, neighbour offsets.

The search graph has n x n nodes over the scene bounds (spacing hx, hy). The metric is needed at
every node and at every edge midpoint, which all lie on the half lattice of m = 2n - 1 points per
side (nodes at even indices). Edges are the 8- or 16-neighbourhood offsets (dj, di); a graph is a
dense (node, offset) array of costs (+inf: no edge), which ``plan.graph`` fills and
``plan.search`` reads.
"""
from __future__ import annotations

import numpy as np
import torch

from ..compile import njit
from ..metric.composer_kernel import lattice_tiles

OFFSETS_8 = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
OFFSETS_16 = OFFSETS_8 + [(1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)]


@njit
def _node_to_half_rows(hn, nx, mx, perm, out):
    """out[c, i] = the half-lattice value (``Lattice.node_to_half``'s, the same operations in the same order) of
    channel c at half point perm[i], from node values hn (ny*nx, C)."""
    C = hn.shape[1]
    for i in range(perm.shape[0]):
        a, b = divmod(perm[i], mx)
        r, c = a // 2, b // 2
        u = r * nx + c
        if a % 2 == 0:
            if b % 2 == 0:
                for q in range(C):
                    out[q, i] = hn[u, q]
            else:
                for q in range(C):
                    out[q, i] = 0.5 * (hn[u, q] + hn[u + 1, q])
        elif b % 2 == 0:
            for q in range(C):
                out[q, i] = 0.5 * (hn[u, q] + hn[u + nx, q])
        else:
            for q in range(C):
                out[q, i] = 0.25 * (hn[u, q] + hn[u + 1, q] + hn[u + nx, q] + hn[u + nx + 1, q])


class Lattice:
    """Nodes (ny*nx, 2) row-major in (y, x), the half lattice (my*mx, 2), and the offset tables of the kernels."""

    def __init__(self, bounds, nx: int, ny: int, offsets):
        xmin, xmax, ymin, ymax = bounds
        self.bounds, self.nx, self.ny = tuple(bounds), int(nx), int(ny)
        self.size = self.nx * self.ny
        self.hx, self.hy = (xmax - xmin) / (self.nx - 1), (ymax - ymin) / (self.ny - 1)
        self.mx, self.my = 2 * self.nx - 1, 2 * self.ny - 1
        hx, hy = np.meshgrid(np.linspace(xmin, xmax, self.mx), np.linspace(ymin, ymax, self.my), indexing="xy")
        self.half_points = np.stack([hx.ravel(), hy.ravel()], -1)
        ii, jj = np.meshgrid(np.arange(self.ny), np.arange(self.nx), indexing="ij")  # i: row (y), j: col (x)
        self.nodes = np.stack([xmin + jj.ravel() * self.hx, ymin + ii.ravel() * self.hy], -1)
        self.offsets = [tuple(int(v) for v in o) for o in offsets]   # (dj, di)
        off = np.array(self.offsets)
        self.dj, self.di = off[:, 0].astype(np.int64), off[:, 1].astype(np.int64)
        self.mirror = np.array([self.offsets.index((-dj, -di)) for dj, di in self.offsets], dtype=np.int64)
        # each undirected edge is computed once, from the end whose offset is "positive"
        self.positive = np.array([k for k, (dj, di) in enumerate(self.offsets) if (di, dj) > (0, 0)], dtype=np.int64)
        self.max_edge = float(np.max(np.hypot(off[:, 0] * self.hx, off[:, 1] * self.hy)))
        self._tiles: dict = {}

    def tile_order(self, half: bool, side: int):
        """Tile order of the half lattice (half=True) or of the nodes: (permutation, ranges), cached."""
        key = (half, side)
        if key not in self._tiles:
            self._tiles[key] = lattice_tiles(self.mx if half else self.nx, self.my if half else self.ny, side)
        return self._tiles[key]

    def tiles(self, half: bool, side: int):
        """(permutation, ranges, points in that order); the points are gathered anew (not cached: 64 MB on a
        2000x2000-cell map, kept only while a caller needs them)."""
        perm, ranges = self.tile_order(half, side)
        return perm, ranges, (self.half_points if half else self.nodes)[perm]

    def node_to_half(self, h: np.ndarray) -> np.ndarray:
        """Node-lattice field (ny*nx, C) -> half lattice (my*mx, C): midpoints get the mean of their nodes
        (log-Euclidean interpolation when h is H)."""
        hn = h.reshape(self.ny, self.nx, -1)
        out = np.empty((self.my, self.mx, hn.shape[-1]), dtype=h.dtype)
        out[0::2, 0::2] = hn
        out[0::2, 1::2] = 0.5 * (hn[:, :-1] + hn[:, 1:])
        out[1::2, 0::2] = 0.5 * (hn[:-1] + hn[1:])
        out[1::2, 1::2] = 0.25 * (hn[:-1, :-1] + hn[:-1, 1:] + hn[1:, :-1] + hn[1:, 1:])
        return out.reshape(self.my * self.mx, -1)

    def node_to_half_rows(self, h: np.ndarray, perm: np.ndarray) -> np.ndarray:
        """``node_to_half(h)[perm].T`` as a contiguous (C, len(perm)) array, compiled and without the whole half
        lattice in between (on a 2000x2000-cell map 45 ms instead of 190)."""
        h = np.ascontiguousarray(h)
        out = np.empty((h.shape[1], len(perm)), dtype=h.dtype)
        _node_to_half_rows(h, self.nx, self.mx, np.ascontiguousarray(perm, dtype=np.int64), out)
        return out

    def node_of(self, p) -> int:
        """The node nearest to point p (clamped to the lattice)."""
        xmin, _, ymin, _ = self.bounds
        j = int(np.clip(round((p[0] - xmin) / self.hx), 0, self.nx - 1))
        i = int(np.clip(round((p[1] - ymin) / self.hy), 0, self.ny - 1))
        return i * self.nx + j

    def interpolate(self, field: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """Bilinear interpolation of a half-lattice field (my*mx, C) at points q (P,2); differentiable in q
        (the torch reference of the smoother's field lookup)."""
        xmin, xmax, ymin, ymax = self.bounds
        fx = ((q[:, 0] - xmin) / (xmax - xmin) * (self.mx - 1)).clamp(0, self.mx - 1 - 1e-9)
        fy = ((q[:, 1] - ymin) / (ymax - ymin) * (self.my - 1)).clamp(0, self.my - 1 - 1e-9)
        j0, i0 = fx.floor().long(), fy.floor().long()
        tx, ty = (fx - j0)[:, None], (fy - i0)[:, None]
        f = lambda i, j: field[i * self.mx + j]
        return ((1 - ty) * ((1 - tx) * f(i0, j0) + tx * f(i0, j0 + 1))
                + ty * ((1 - tx) * f(i0 + 1, j0) + tx * f(i0 + 1, j0 + 1)))

    def entry_radius(self) -> float:
        """Start and goal join the graph at a node within this box half-width."""
        return 2.5 * max(self.hx, self.hy)


def graph_side(grid_size: int, search_stride: int) -> int:
    """Nodes per side of the search graph: grid_size, or every 2nd lattice node with search_stride=2."""
    return grid_size if search_stride == 1 else (grid_size + 2) // 2


def graph_shape(bounds, spacing: float) -> tuple[int, int]:
    """(nx, ny) graph nodes per axis for about ``spacing`` metres between nodes (at least 2 per axis)."""
    xmin, xmax, ymin, ymax = bounds
    return (max(2, int(round((xmax - xmin) / spacing)) + 1), max(2, int(round((ymax - ymin) / spacing)) + 1))
