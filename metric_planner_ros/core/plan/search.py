"""Shortest paths on the dense grid graph: compiled Dijkstra and A*, on one indexed binary heap.

G = exp(H) may have eigenvalues < 1, so the plain Euclidean A* heuristic is not admissible. Every edge
cost (Simpson's rule of sqrt(δᵀGδ), ``plan.graph``) is at least sqrt(λ_min)·|δ| with λ_min the
smallest eigenvalue of G over the lattice, so h(n) = sqrt(λ_min)·|n − target| is admissible and
consistent (a scaled Euclidean distance), and A* with it returns a shortest path; ``shortest_path``
uses it (the planner searches from the goal to the start). ``shortest_tree`` is the full Dijkstra
tree. test/core/test_kernels.py checks both against ``scipy.sparse.csgraph.dijkstra``.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit, njit_inline
from .lattice import Lattice


@njit
def _dijkstra(cost, nx, dj, di, source):
    return _search(cost, nx, dj, di, source, -1, 0.0, 0.0, 0.0)


@njit
def _search(cost, nx, dj, di, source, target, hx, hy, scale):
    """Shortest paths from ``source`` on a dense (node, offset) cost array (neighbour of u by offset k:
    u + di[k] nx + dj[k], present when cost[u, k] is finite): (dist, pred) like scipy's csgraph dijkstra
    with return_predecessors (unreached: dist inf, pred -9999). With ``target`` >= 0 it is A* with the
    heuristic scale·|n − target| (hx, hy the node spacings) and stops when the target is settled (dist and
    pred are then final on the settled nodes only). Every node is in the heap at most once
    (decrease-key), so there are at most N pops."""
    N, D = cost.shape
    step = np.empty(D, dtype=np.int64)
    for k in range(D):
        step[k] = di[k] * nx + dj[k]
    dist = np.full(N, np.inf)
    key = np.full(N, np.inf)                      # dist + heuristic (= dist for Dijkstra)
    pred = np.full(N, -9999, dtype=np.int32)
    pos = np.full(N, -1, dtype=np.int32)          # index in the heap; -1 not queued, -2 settled
    heap = np.empty(N, dtype=np.int32)
    tx, ty = (target % nx) * hx, (target // nx) * hy
    size = 1
    heap[0] = source
    pos[source] = 0
    dist[source] = 0.0
    key[source] = 0.0
    while size > 0:
        u = heap[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            size = _pop_root(heap, pos, key, size)
        if u == target:
            break
        du = dist[u]
        for k in range(D):
            c = cost[u, k]
            if c < np.inf:
                v = u + step[k]
                if pos[v] != -2:
                    nd = du + c
                    if nd < dist[v]:
                        dist[v] = nd
                        pred[v] = u
                        kv = nd
                        if target >= 0:
                            ex, ey = (v % nx) * hx - tx, (v // nx) * hy - ty
                            kv += scale * math.sqrt(ex * ex + ey * ey)
                        key[v] = kv
                        size = _push_or_decrease(heap, pos, key, v, kv, size)
    return dist, pred


@njit
def _pop_root(heap, pos, dist, size):
    """Move heap[size] (the last item) to the root and sift it down; returns the heap size."""
    v = heap[size]
    dv = dist[v]
    i = 0
    c = 1
    while c < size:
        if c + 1 < size and dist[heap[c + 1]] < dist[heap[c]]:
            c += 1
        if not dist[heap[c]] < dv:
            break
        i = _move(heap, pos, c, i)
        c = 2 * i + 1
    _move_item(heap, pos, v, i)
    return size


@njit
def _push_or_decrease(heap, pos, dist, v, nd, size):
    """Push v (pos -1) or decrease its key to nd (dist[v] already nd), sifting up; returns the heap size."""
    i = pos[v]
    if i < 0:
        i = size
        size += 1
    while i > 0 and dist[heap[(i - 1) // 2]] > nd:
        i = _move(heap, pos, (i - 1) // 2, i)
    _move_item(heap, pos, v, i)
    return size


@njit_inline
def _move(heap, pos, src, dst):
    """heap[dst] = heap[src] (its position updated); returns src, the slot now free."""
    _move_item(heap, pos, heap[src], dst)
    return src


@njit_inline
def _move_item(heap, pos, v, i):
    heap[i] = v
    pos[v] = i


@njit
def _chain(pred, s, t):
    """Nodes from s to t following pred (pred points towards t, the tree's root)."""
    n = 1
    u = s
    while u != t:
        u = pred[u]
        n += 1
    out = np.empty(n, dtype=np.int64)
    u = s
    for i in range(n):
        out[i] = u
        if u != t:
            u = pred[u]
    return out


def shortest_tree(lat: Lattice, cost: np.ndarray, source: int):
    """(dist, pred) of Dijkstra from ``source`` on the dense cost array of ``lat``'s graph."""
    return _dijkstra(cost, lat.nx, lat.dj, lat.di, source)


def shortest_path(lat: Lattice, cost: np.ndarray, source: int, target: int, lambda_min: float):
    """(dist, pred) of A* from ``source`` to ``target``: pred leads from the target back to the source.

    ``lambda_min`` is a lower bound of every eigenvalue of G on the lattice (the heuristic's scale is its
    square root); 0 gives Dijkstra stopped at the target."""
    return _search(cost, lat.nx, lat.dj, lat.di, source, target, lat.hx, lat.hy, math.sqrt(max(lambda_min, 0.0)))


def node_chain(pred: np.ndarray, s: int, t: int) -> np.ndarray:
    """The node sequence s -> t of a shortest-path tree rooted at t."""
    return _chain(pred, s, t)
