"""Shortest paths on the dense grid graph (compiled Dijkstra with an indexed binary heap).

G = exp(H) may have eigenvalues < 1, so a Euclidean A* heuristic would not be admissible; Dijkstra
needs none. The planner runs it once per scene *from the goal* (costs and guard are symmetric),
so its tree answers every start on that scene. test/core/test_kernels.py checks distances and
predecessors against ``scipy.sparse.csgraph.dijkstra`` on the same graph.
"""
from __future__ import annotations

import numpy as np

from ..compile import njit, njit_inline
from .lattice import Lattice


@njit
def _dijkstra(cost, nx, dj, di, source):
    """Single-source shortest paths on a dense (node, offset) cost array (neighbour of u by offset k:
    u + di[k] nx + dj[k], present when cost[u, k] is finite): (dist, pred) like scipy's csgraph dijkstra
    with return_predecessors (unreached: dist inf, pred -9999). Every node is in the heap at most
    once (decrease-key), so there are at most N pops."""
    N, D = cost.shape
    step = np.empty(D, dtype=np.int64)
    for k in range(D):
        step[k] = di[k] * nx + dj[k]
    dist = np.full(N, np.inf)
    pred = np.full(N, -9999, dtype=np.int32)
    pos = np.full(N, -1, dtype=np.int32)          # index in the heap; -1 not queued, -2 settled
    heap = np.empty(N, dtype=np.int32)
    size = 1
    heap[0] = source
    pos[source] = 0
    dist[source] = 0.0
    while size > 0:
        u = heap[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            size = _pop_root(heap, pos, dist, size)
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
                        size = _push_or_decrease(heap, pos, dist, v, nd, size)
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


def node_chain(pred: np.ndarray, s: int, t: int) -> np.ndarray:
    """The node sequence s -> t of a shortest-path tree rooted at t."""
    return _chain(pred, s, t)
