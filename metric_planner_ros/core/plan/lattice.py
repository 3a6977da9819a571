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

from ..metric.composer_kernel import lattice_tiles

OFFSETS_8 = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
OFFSETS_16 = OFFSETS_8 + [(1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)]


class Lattice:
    """Nodes (n*n, 2) row-major in (y, x), the half lattice (m*m, 2), and the offset tables of the kernels."""

    def __init__(self, bounds, n: int, offsets):
        xmin, xmax, ymin, ymax = bounds
        self.bounds, self.n = tuple(bounds), n
        self.hx, self.hy = (xmax - xmin) / (n - 1), (ymax - ymin) / (n - 1)
        self.m = 2 * n - 1
        hx, hy = np.meshgrid(np.linspace(xmin, xmax, self.m), np.linspace(ymin, ymax, self.m), indexing="xy")
        self.half_points = np.stack([hx.ravel(), hy.ravel()], -1)
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")  # i: row (y), j: col (x)
        self.nodes = np.stack([xmin + jj.ravel() * self.hx, ymin + ii.ravel() * self.hy], -1)
        self.offsets = [tuple(int(v) for v in o) for o in offsets]   # (dj, di)
        off = np.array(self.offsets)
        self.dj, self.di = off[:, 0].astype(np.int64), off[:, 1].astype(np.int64)
        self.mirror = np.array([self.offsets.index((-dj, -di)) for dj, di in self.offsets], dtype=np.int64)
        # each undirected edge is computed once, from the end whose offset is "positive"
        self.positive = np.array([k for k, (dj, di) in enumerate(self.offsets) if (di, dj) > (0, 0)], dtype=np.int64)
        self.max_edge = float(np.max(np.hypot(off[:, 0] * self.hx, off[:, 1] * self.hy)))
        self._tiles: dict = {}

    def tiles(self, half: bool, side: int):
        """Tile order of the half lattice (half=True) or of the nodes: (permutation, ranges, points in that
        order), cached."""
        key = (half, side)
        if key not in self._tiles:
            perm, ranges = lattice_tiles(self.m if half else self.n, side)
            pts = (self.half_points if half else self.nodes)[perm]
            self._tiles[key] = (perm, ranges, pts)
        return self._tiles[key]

    def node_to_half(self, h: np.ndarray) -> np.ndarray:
        """Node-lattice field (n*n, C) -> half lattice (m*m, C): midpoints get the mean of their nodes
        (log-Euclidean interpolation when h is H)."""
        n, m = self.n, self.m
        hn = h.reshape(n, n, -1)
        out = np.empty((m, m, hn.shape[-1]), dtype=h.dtype)
        out[0::2, 0::2] = hn
        out[0::2, 1::2] = 0.5 * (hn[:, :-1] + hn[:, 1:])
        out[1::2, 0::2] = 0.5 * (hn[:-1] + hn[1:])
        out[1::2, 1::2] = 0.25 * (hn[:-1, :-1] + hn[:-1, 1:] + hn[1:, :-1] + hn[1:, 1:])
        return out.reshape(m * m, -1)

    def node_of(self, p) -> int:
        """The node nearest to point p (clamped to the lattice)."""
        xmin, _, ymin, _ = self.bounds
        j = int(np.clip(round((p[0] - xmin) / self.hx), 0, self.n - 1))
        i = int(np.clip(round((p[1] - ymin) / self.hy), 0, self.n - 1))
        return i * self.n + j

    def interpolate(self, field: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """Bilinear interpolation of a half-lattice field (m*m, C) at points q (P,2); differentiable in q
        (the torch reference of the smoother's field lookup)."""
        xmin, xmax, ymin, ymax = self.bounds
        top = self.m - 1 - 1e-9
        fx = ((q[:, 0] - xmin) / (xmax - xmin) * (self.m - 1)).clamp(0, top)
        fy = ((q[:, 1] - ymin) / (ymax - ymin) * (self.m - 1)).clamp(0, top)
        j0, i0 = fx.floor().long(), fy.floor().long()
        tx, ty = (fx - j0)[:, None], (fy - i0)[:, None]
        f = lambda i, j: field[i * self.m + j]
        return ((1 - ty) * ((1 - tx) * f(i0, j0) + tx * f(i0, j0 + 1))
                + ty * ((1 - tx) * f(i0 + 1, j0) + tx * f(i0 + 1, j0 + 1)))

    def entry_radius(self) -> float:
        """Start and goal join the graph at a node within this box half-width."""
        return 2.5 * max(self.hx, self.hy)


def graph_side(grid_size: int, search_stride: int) -> int:
    """Nodes per side of the search graph: grid_size, or every 2nd lattice node with search_stride=2."""
    return grid_size if search_stride == 1 else (grid_size + 2) // 2

