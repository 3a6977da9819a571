"""Shortest paths on the dense grid graph: compiled Dijkstra and A*, on one indexed 4-ary heap.

G = exp(H) may have eigenvalues < 1, so the plain Euclidean A* heuristic is not admissible. Every edge
cost (Simpson's rule of sqrt(δᵀGδ), ``plan.graph``) is at least sqrt(λ_min)·|δ| with λ_min the
smallest eigenvalue of G over the lattice, so h(n) = sqrt(λ_min)·|n − target| is admissible and
consistent (a scaled Euclidean distance), and A* with it returns a shortest path; ``shortest_path``
uses it (the planner searches from the goal to the start), with a disc scene's passage gates
(``plan.gates``) as extra nodes after the lattice's. ``shortest_tree`` is the full Dijkstra
tree. test/core/test_kernels.py checks both against ``scipy.sparse.csgraph.dijkstra``.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit, njit_inline
from .lattice import Lattice


_NO_EXTRA = (np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 2)))


@njit
def _dijkstra(cost, nx, dj, di, source, xptr, xadj, xcost, xpos):
    return _search(cost, nx, dj, di, source, -1, 0.0, 0.0, 0.0, xptr, xadj, xcost, xpos)


@njit
def _search(cost, nx, dj, di, source, target, hx, hy, scale, xptr, xadj, xcost, xpos):
    """Shortest paths from ``source`` on a dense (node, offset) cost array (neighbour of u by offset k:
    u + di[k] nx + dj[k], present when cost[u, k] is finite) plus extra edges in CSR form (``xptr`` over
    the N dense nodes and the extra nodes N.. after them, at ``xpos`` relative to node 0; one entry: none):
    (dist, pred) like scipy's csgraph dijkstra with return_predecessors (unreached: dist inf, pred -9999).
    With ``target`` >= 0 it is A* with the heuristic scale·|n − target| (hx, hy the node spacings) and
    stops when the target is settled (dist and pred are then final on the settled nodes only). Every node
    is in the heap at most once (decrease-key), so there are at most N pops."""
    N0, D = cost.shape
    N = max(N0, xptr.shape[0] - 1)
    step = np.empty(D, dtype=np.int64)
    for k in range(D):
        step[k] = di[k] * nx + dj[k]
    dist = np.full(N, np.inf)
    hkey = np.empty(N)                            # per heap slot: dist + heuristic (= dist for Dijkstra)
    pred = np.full(N, -9999, dtype=np.int32)
    pos = np.full(N, -1, dtype=np.int32)          # index in the heap; -1 not queued, -2 settled
    heap = np.empty(N, dtype=np.int32)
    if target >= N0:
        tx, ty = xpos[target - N0, 0], xpos[target - N0, 1]
    else:
        tx, ty = (target % nx) * hx, (target // nx) * hy
    size = 1
    heap[0] = source
    pos[source] = 0
    dist[source] = 0.0
    hkey[0] = 0.0
    while size > 0:
        u = heap[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            size = _pop_root(heap, hkey, pos, size)
        if u == target:
            break
        du = dist[u]
        if u < N0:
            for k in range(D):
                c = cost[u, k]
                if c < np.inf:
                    v = u + step[k]
                    if pos[v] != -2:
                        size = _relax(u, v, du + c, N0, nx, hx, hy, tx, ty, scale, target, xpos, dist, pred,
                                      hkey, heap, pos, size)
        if u + 1 < xptr.shape[0]:
            for e in range(xptr[u], xptr[u + 1]):
                v = xadj[e]
                if pos[v] != -2:
                    size = _relax(u, v, du + xcost[e], N0, nx, hx, hy, tx, ty, scale, target, xpos, dist, pred,
                                  hkey, heap, pos, size)
    return dist, pred


@njit_inline
def _relax(u, v, nd, N0, nx, hx, hy, tx, ty, scale, target, xpos, dist, pred, hkey, heap, pos, size):
    """Lower v's distance to nd through u when that is shorter (the heap key adds the heuristic)."""
    if nd < dist[v]:
        dist[v] = nd
        pred[v] = u
        kv = nd
        if target >= 0:
            if v >= N0:
                ex, ey = xpos[v - N0, 0] - tx, xpos[v - N0, 1] - ty
            else:
                ex, ey = (v % nx) * hx - tx, (v // nx) * hy - ty
            kv += scale * math.sqrt(ex * ex + ey * ey)
        size = _push_or_decrease(heap, hkey, pos, v, kv, size)
    return size


ARITY = 4       # children per heap slot: half the levels of a binary heap, the 4 keys of a slot's children side by side


@njit
def _pop_root(heap, hkey, pos, size):
    """Move heap[size] (the last item) to the root and sift it down; returns the heap size. The heap is 4-ary (the
    children of slot i are 4i+1..4i+4): a search's pops and pushes cost ~25 % less than on a binary heap
    (docs/DESIGN.md). ``hkey[i]`` is the key of the node in slot i (kept beside the heap, so a search needs no key
    per node: only the slots it reaches)."""
    v = heap[size]
    dv = hkey[size]
    i = 0
    c = 1
    while c < size:
        best, bk = c, hkey[c]
        for j in range(c + 1, min(c + ARITY, size)):
            if hkey[j] < bk:
                best, bk = j, hkey[j]
        if not bk < dv:
            break
        i = _move(heap, hkey, pos, best, i)
        c = ARITY * i + 1
    _place(heap, hkey, pos, v, dv, i)
    return size


@njit
def _push_or_decrease(heap, hkey, pos, v, nd, size):
    """Push v (pos -1) or decrease its key to nd, sifting up; returns the heap size."""
    i = pos[v]
    if i < 0:
        i = size
        size += 1
    while i > 0 and hkey[(i - 1) // ARITY] > nd:
        i = _move(heap, hkey, pos, (i - 1) // ARITY, i)
    _place(heap, hkey, pos, v, nd, i)
    return size


_DEBRUIJN = np.array([0, 1, 28, 2, 29, 14, 24, 3, 30, 22, 20, 15, 25, 17, 4, 8, 31, 27, 13, 23, 21, 19, 16, 7, 26, 12,
                      18, 6, 11, 5, 10, 9], dtype=np.int64)      # bit index of a power of two below 2^32


@njit_inline
def low_bit_index(low):
    """The index of ``low``, a power of two below 2^32 (uint64), by a de Bruijn multiply."""
    return _DEBRUIJN[np.uint64(((low * np.uint64(0x077CB531)) & np.uint64(0xFFFFFFFF)) >> np.uint64(27))]


@njit_inline
def _move(heap, hkey, pos, src, dst):
    """Slot dst takes slot src's node and key (its position updated); returns src, the slot now free."""
    _place(heap, hkey, pos, heap[src], hkey[src], dst)
    return src


@njit_inline
def _place(heap, hkey, pos, v, kv, i):
    heap[i] = v
    hkey[i] = kv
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


def _extra(lat: Lattice, gates):
    if gates is None or not len(gates.points):
        return _NO_EXTRA
    xmin, _, ymin, _ = lat.bounds
    return gates.ptr, gates.adj, gates.cost, np.ascontiguousarray(gates.points - [xmin, ymin])


def shortest_tree(lat: Lattice, cost: np.ndarray, source: int, gates=None):
    """(dist, pred) of Dijkstra from ``source`` on the dense cost array of ``lat``'s graph (and ``gates``,
    a ``plan.gates.Gates``, after its nodes)."""
    return _dijkstra(cost, lat.nx, lat.dj, lat.di, source, *_extra(lat, gates))


def shortest_path(lat: Lattice, cost: np.ndarray, source: int, target: int, lambda_min: float, gates=None):
    """(dist, pred) of A* from ``source`` to ``target``: pred leads from the target back to the source.

    ``lambda_min`` is a lower bound of every eigenvalue of G on the lattice (the heuristic's scale is its
    square root); 0 gives Dijkstra stopped at the target. A gate edge costs at least as much (Simpson's rule
    of the interpolated field, whose eigenvalues are no smaller)."""
    return _search(cost, lat.nx, lat.dj, lat.di, source, target, lat.hx, lat.hy, math.sqrt(max(lambda_min, 0.0)),
                   *_extra(lat, gates))


def node_chain(pred: np.ndarray, s: int, t: int) -> np.ndarray:
    """The node sequence s -> t of a shortest-path tree rooted at t."""
    return _chain(pred, s, t)
