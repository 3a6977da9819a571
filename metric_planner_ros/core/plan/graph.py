"""Edge costs of the search graph under the metric (compiled): Simpson's rule of Eq. (path_cost) per edge.

Cost of the edge a -> b with offset δ: (f(a) + 4 f(mid) + f(b)) / 6, f(x) = sqrt(δᵀ G(x) δ), G read
on the half lattice (nodes at even indices, midpoints between). Each undirected edge is computed
once, from its positive end, and written for both directions; edges leaving the grid or removed by
the guard (``plan.collision``) are +inf. The torch reference is ``metric.cost.path_cost`` on the
same segment (test/core/test_kernels.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit
from .lattice import Lattice


@njit
def _edge_costs(gxx, gxy, gyy, mx, nx, ny, hx, hy, dj, di, mirror, positive, bad):
    """Dense (ny*nx, D) edge costs (half lattice mx = 2 nx - 1 points per row), +inf where the offset leaves the grid or ``bad`` removes the edge."""
    D = dj.shape[0]
    cost = np.full((nx * ny, D), np.inf)
    fn = np.empty(nx * ny)
    for k in positive:
        dx, dy = dj[k] * hx, di[k] * hy
        cxx, cxy, cyy = dx * dx, 2.0 * dx * dy, dy * dy
        for i in range(ny):
            for j in range(nx):
                a = 2 * i * mx + 2 * j
                fn[i * nx + j] = math.sqrt(gxx[a] * cxx + gxy[a] * cxy + gyy[a] * cyy)
        back = mirror[k]
        for i in range(max(0, -di[k]), ny - max(0, di[k])):
            for j in range(max(0, -dj[k]), nx - max(0, dj[k])):
                node, t = i * nx + j, (i + di[k]) * nx + j + dj[k]
                if bad[node, k]:
                    continue
                mid = (2 * i + di[k]) * mx + 2 * j + dj[k]
                fm = math.sqrt(gxx[mid] * cxx + gxy[mid] * cxy + gyy[mid] * cyy)
                c = ((fn[node] + fn[t]) + 4.0 * fm) / 6.0
                cost[node, k] = c
                cost[t, back] = c
    return cost


def edge_costs(lat: Lattice, gxx: np.ndarray, gxy: np.ndarray, gyy: np.ndarray, removed: np.ndarray) -> np.ndarray:
    """The dense (nodes, D) cost array of the graph from G on the half lattice; ``removed`` edges are +inf."""
    return _edge_costs(gxx, gxy, gyy, lat.mx, lat.nx, lat.ny, lat.hx, lat.hy, lat.dj, lat.di, lat.mirror, lat.positive,
                       removed)
