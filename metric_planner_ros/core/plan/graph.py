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
def _edge_costs(cost, gxx, gxy, gyy, mx, nx, ny, hx, hy, dj, di, mirror, positive, bad, r0, r1, c0, c1):
    """Write into ``cost`` (ny*nx, D) the costs of every edge whose positive end lies in rows [r0, r1) and
    columns [c0, c1) of the nodes, both directions: +inf where ``bad`` removes the edge (edges leaving the
    grid are never written). The half lattice has mx = 2 nx - 1 points per row."""
    for k in positive:
        dx, dy = dj[k] * hx, di[k] * hy
        cxx, cxy, cyy = dx * dx, 2.0 * dx * dy, dy * dy
        back = mirror[k]
        for i in range(max(r0, -di[k]), min(r1, ny - max(0, di[k]))):
            for j in range(max(c0, -dj[k]), min(c1, nx - max(0, dj[k]))):
                node, t = i * nx + j, (i + di[k]) * nx + j + dj[k]
                if bad[node, k]:
                    cost[node, k] = np.inf
                    cost[t, back] = np.inf
                    continue
                a, b = 2 * i * mx + 2 * j, 2 * (i + di[k]) * mx + 2 * (j + dj[k])
                mid = (2 * i + di[k]) * mx + 2 * j + dj[k]
                fa = math.sqrt(gxx[a] * cxx + gxy[a] * cxy + gyy[a] * cyy)
                fb = math.sqrt(gxx[b] * cxx + gxy[b] * cxy + gyy[b] * cyy)
                fm = math.sqrt(gxx[mid] * cxx + gxy[mid] * cxy + gyy[mid] * cyy)
                c = ((fa + fb) + 4.0 * fm) / 6.0
                cost[node, k] = c
                cost[t, back] = c


def edge_costs(lat: Lattice, gxx: np.ndarray, gxy: np.ndarray, gyy: np.ndarray, removed: np.ndarray) -> np.ndarray:
    """The dense (nodes, D) cost array of the graph from G on the half lattice; ``removed`` edges are +inf."""
    cost = np.full((lat.size, len(lat.offsets)), np.inf)
    _edge_costs(cost, gxx, gxy, gyy, lat.mx, lat.nx, lat.ny, lat.hx, lat.hy, lat.dj, lat.di, lat.mirror, lat.positive,
                removed, 0, lat.ny, 0, lat.nx)
    return cost


def update_edge_costs(cost: np.ndarray, lat: Lattice, gxx, gxy, gyy, removed: np.ndarray, rows, cols) -> None:
    """Recompute, in place, the edges whose positive end lies in node rows [rows) and columns [cols) (after G
    changed there): the other edges keep their costs."""
    _edge_costs(cost, gxx, gxy, gyy, lat.mx, lat.nx, lat.ny, lat.hx, lat.hy, lat.dj, lat.di, lat.mirror, lat.positive,
                removed, int(rows[0]), int(rows[1]), int(cols[0]), int(cols[1]))
