"""The map search's corridor: shortest routes over blocks of the search graph (compiled).

A distance bound (``plan.heuristic``) does not see walls: in a maze of rooms, A* with it expands every room that
lies towards the target before the door that leads there. ``BlockRoutes`` cuts the lattice into blocks of 8 × 8
nodes (``ROUTE_SHIFT``) and joins two of the 8 neighbouring blocks when an edge of the search graph joins a node of
one to a node of the other: a path of the graph visits a walk of joined blocks, so the block graph connects at
least what the search graph connects. Its searches (``_block_search``) have 16 moves (a knight's move when one of
its two block paths is joined) whose lengths are the centres' distances, within 2.7 % of the straight line in
open space.

``corridor`` keeps the blocks b with d_s(b) + d_t(b) <= (1 + eps) d + slack diagonals (d_s, d_t: block
distances from the blocks of the two ends, d = d_s of the target's block): the blocks of routes at most that much
longer than the shortest route. ``MapGraph.search`` runs A* (its bound unchanged) on the nodes of those blocks
first and on the whole graph only if that finds no path, so the search stays complete, and its path is the
shortest whenever the shortest path's blocks are in the corridor. A block centre is off a path through its block
by up to half a diagonal and a path may cut a block's corner, so a path's blocks can exceed its length by a few
diagonals; the slack pays for that. test/core/test_map_route.py checks the costs against the unrestricted search.

The blocks know lengths only, so the planner uses the corridor on maps without costs (``map_planner``): with a
costmap the cheapest path may be a longer route that keeps off the walls, and no block weight we tried ranks the
routes as the path pays them (docs/DESIGN.md, "The corridor").
"""
from __future__ import annotations

import functools
import math

import numpy as np

from ..compile import njit
from .heuristic import gauge_at, gauge_forms
from .search import _pop_root, _push_or_decrease, low_bit_index

ROUTE_SHIFT = 3             # a block is 2^3 = 8 lattice nodes a side (a power of two: the search shifts, not divides)
# the shipped corridor (map_planner.MAP_CORRIDOR): blocks of routes at most eps longer than the shortest route plus
# slack block diagonals; eps 0: on long routes eps d widened the corridor by metres (docs/DESIGN.md, "The corridor")
ROUTE_EPS = 0.0
ROUTE_SLACK = 2.0
ROUTE_DETOUR = 1.1          # no corridor when the route is at most this many times the straight distance
# the block moves, (d col, d row): the 8 neighbouring blocks (bit d of a block's joins is _MOVES[d]), then the 8
# knight's moves; _DIR_OF[(d row + 1) * 3 + d col + 1] is the bit of a neighbour
_DIR_OF = np.array([5, 6, 7, 4, -1, 0, 3, 2, 1], dtype=np.int64)
_MOVES = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1),
                   (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)], dtype=np.int64)


@functools.lru_cache(maxsize=8)
def _crossings(offsets: tuple, B: int) -> tuple[np.ndarray, np.ndarray]:
    """Per position (row, column) inside a block: the mask of the offsets (dj, di) whose far end lies in another
    block, and per (position, offset) that block's direction bit (``_MOVES[:8]``); cached (a few per process, read
    only)."""
    mask = np.zeros(B * B, dtype=np.uint32)
    dirs = np.zeros((B * B, len(offsets)), dtype=np.uint8)
    for la in range(B):
        for lb in range(B):
            for k, (dj, di) in enumerate(offsets):
                dc, dr = (lb + dj) // B, (la + di) // B        # -1, 0 or 1: the offsets span at most 4 < B
                if dc or dr:
                    mask[la * B + lb] |= np.uint32(1 << k)
                    dirs[la * B + lb, k] = _DIR_OF[(dr + 1) * 3 + dc + 1]
    return mask, dirs


@njit
def _route_bits(bits, mx, my, cross, cdir, B, nbx, out, r0, r1, c0, c1):
    """Write into ``out`` (uint8 per block) the joined neighbours of the blocks of rows r0..r1-1, columns
    c0..c1-1: bit d set when an edge of ``bits`` leaves the block towards neighbour d (``_crossings``: which
    offsets leave it from each position, and towards which)."""
    for br in range(r0, r1):
        for bc in range(c0, c1):
            out[br * nbx + bc] = 0
    for a in range(r0 * B, min(r1 * B, my)):
        la = a % B
        rowb = (a // B) * nbx
        for b in range(c0 * B, min(c1 * B, mx)):
            p = la * B + b % B
            m = bits[a * mx + b] & cross[p]
            if m == 0:
                continue
            acc = np.uint8(0)
            x = np.uint64(m)
            while x:
                low = x & (~x + np.uint64(1))        # the lowest set bit
                x ^= low
                acc |= np.uint8(1) << cdir[p, low_bit_index(low)]
            out[rowb + b // B] |= acc


@njit
def _block_moves(rbits, nbx, nby, out, r0, r1, c0, c1):
    """Write into ``out`` (uint16 per block) the block moves of the blocks of rows r0..r1-1, columns c0..c1-1:
    bits 0-7 the joined neighbours (``rbits``), bit 8 + k the knight's move ``_MOVES[8 + k]`` when its axis step
    then its diagonal step, or the other way round, are joined."""
    for br in range(r0, r1):
        for bc in range(c0, c1):
            u = br * nbx + bc
            m = np.uint16(rbits[u])
            for k in range(8, 16):
                tc, tr = _MOVES[k, 0], _MOVES[k, 1]
                if not (0 <= bc + tc < nbx and 0 <= br + tr < nby):
                    continue
                # the axis step a and the diagonal step g with a + g = (tc, tr)
                ac, ar = (tc // 2, 0) if abs(tc) == 2 else (0, tr // 2)
                gc, gr = tc - ac, tr - ar
                ok = False
                for fc, fr, sc, sr in ((ac, ar, gc, gr), (gc, gr, ac, ar)):
                    if rbits[u] & (np.uint8(1) << np.uint8(_DIR_OF[(fr + 1) * 3 + fc + 1])):
                        v = u + fr * nbx + fc
                        if rbits[v] & (np.uint8(1) << np.uint8(_DIR_OF[(sr + 1) * 3 + sc + 1])):
                            ok = True
                if ok:
                    m |= np.uint16(1) << np.uint16(k)
            out[u] = m


@njit
def _block_search(moves, nbx, nby, root, other, eps, extra, detour, wx, wy, gp, gq, within, dist, pos, heap, key):
    """Shortest block distances from ``root`` by the block moves ``moves`` (``_block_moves``; block spacings wx,
    wy; a move costs its length), on the blocks with ``within`` true (all if empty), in the order of dist +
    gauge(block − ``other``) (the block lattice's free-space distance, forms gp, gq: a consistent bound). Once
    ``other`` is settled at d, it returns at once if d <= ``detour`` times its gauge, else it stops past L =
    (1 + eps) d + extra: every block with dist + gauge <= L then has its exact distance in ``dist``, the others
    +inf. ``pos``, ``heap`` and ``key`` (the heap's keys, per slot) are scratch (pos reset to -1 before return).
    Returns (d, its gauge) (d +inf if ``other`` is not reached)."""
    n = nbx * nby
    for q in range(n):
        dist[q] = np.inf
    oc, orow = other % nbx, other // nbx
    h0 = _block_gauge(root % nbx, root // nbx, oc, orow, wx, wy, gp, gq)
    dist[root] = 0.0
    key[0] = h0
    size = 1
    heap[0] = root
    pos[root] = 0
    length = np.empty(16)
    for k in range(16):
        length[k] = math.sqrt((_MOVES[k, 0] * wx) ** 2 + (_MOVES[k, 1] * wy) ** 2)
    limit, d_other = np.inf, np.inf
    restrict = within.shape[0] > 0
    while size > 0:
        u = heap[0]
        if key[0] > limit:
            break
        pos[u] = -2
        size -= 1
        if size > 0:
            size = _pop_root(heap, key, pos, size)
        du = dist[u]
        if u == other:
            d_other = du
            if du <= detour * h0:
                break
            limit = (1.0 + eps) * du + extra
        uc, ur = u % nbx, u // nbx
        m = moves[u]
        for k in range(16):
            if m & (np.uint16(1) << np.uint16(k)):
                c, r = uc + _MOVES[k, 0], ur + _MOVES[k, 1]
                v = r * nbx + c
                if (restrict and not within[v]) or pos[v] == -2:
                    continue
                nd = du + length[k]
                if nd < dist[v]:
                    dist[v] = nd
                    kv = nd + _block_gauge(c, r, oc, orow, wx, wy, gp, gq)
                    size = _push_or_decrease(heap, key, pos, v, kv, size)
    for q in range(n):
        if pos[q] != -2:
            dist[q] = np.inf
        pos[q] = -1
    return d_other, h0


@njit
def _block_gauge(c, r, oc, orow, wx, wy, gp, gq):
    return gauge_at(abs(c - oc) * wx, abs(r - orow) * wy, gp, gq)


_EVERY_BLOCK = np.zeros(0, dtype=np.bool_)
_BLOCK_MOVES = [tuple(int(v) for v in mv) for mv in _MOVES]


class BlockRoutes:
    """The block graph of one ``MapGraph`` (module docstring): it owns the blocks' joined neighbours and the
    scratch arrays of their Dijkstra."""

    def __init__(self, bits: np.ndarray, mx: int, my: int, offsets, hx: float, hy: float,
                 shift: int = ROUTE_SHIFT):
        self.shift = int(shift)
        self.B, self.mx, self.my = 1 << self.shift, int(mx), int(my)
        self.nbx, self.nby = -(-self.mx // self.B), -(-self.my // self.B)
        self.wx, self.wy = self.B * hx, self.B * hy
        self.diag = math.hypot(self.wx, self.wy)
        self._bits = bits
        self._cross, self._cdir = _crossings(tuple((int(dj), int(di)) for dj, di in offsets), self.B)
        self._forms = gauge_forms(_BLOCK_MOVES, self.wx, self.wy)     # the block moves' free-space distance
        n = self.nbx * self.nby
        self.rbits = np.zeros(n, dtype=np.uint8)
        self.moves = np.zeros(n, dtype=np.uint16)
        self._ds, self._dt, self._key = np.empty(n), np.empty(n), np.empty(n)
        self._pos, self._heap = np.full(n, -1, dtype=np.int32), np.empty(n, dtype=np.int32)
        self.update((0, self.my, 0, self.mx))

    def update(self, window) -> None:
        """Recompute the joined neighbours of the blocks that hold nodes of ``window`` (rows a0..a1-1, columns
        b0..b1-1, whose edges changed) and of the blocks next to them."""
        a0, a1, b0, b1 = window
        B = self.B
        r0, r1 = max(a0 // B - 1, 0), min(-(-a1 // B) + 1, self.nby)
        c0, c1 = max(b0 // B - 1, 0), min(-(-b1 // B) + 1, self.nbx)
        _route_bits(self._bits, self.mx, self.my, self._cross, self._cdir, B, self.nbx, self.rbits,
                    r0, r1, c0, c1)
        _block_moves(self.rbits, self.nbx, self.nby, self.moves, max(r0 - 2, 0), min(r1 + 2, self.nby),
                     max(c0 - 2, 0), min(c1 + 2, self.nbx))      # a knight's move reads the next block's joins

    def block_of(self, node: int) -> int:
        return (int(node) // self.mx) // self.B * self.nbx + (int(node) % self.mx) // self.B

    def corridor(self, source: int, target: int, eps: float = ROUTE_EPS, slack: float = ROUTE_SLACK,
                 detour: float = ROUTE_DETOUR):
        """bool per block: the blocks b with d_s(b) + d_t(b) <= (1 + eps) d + slack block diagonals (d_s, d_t: the
        block-graph distances to the blocks of lattice nodes ``source`` and ``target``, d = d_t(source's block));
        None when d is at most ``detour`` times the straight distance between the two blocks (no walls in the way
        that a distance bound does not already see). Each search settles only the blocks whose distance plus the
        gauge to the other end is within that sum, the second one among those the first one settled."""
        extra = slack * self.diag
        dt, ds = self._dt, self._ds
        s, t = self.block_of(source), self.block_of(target)
        search = lambda a, b, skip, within, out: _block_search(
            self.moves, self.nbx, self.nby, a, b, float(eps), extra, float(skip), float(self.wx), float(self.wy),
            *self._forms, within, out, self._pos, self._heap, self._key)
        d, straight = search(t, s, detour, _EVERY_BLOCK, dt)
        if d <= detour * straight:
            return None
        if not d < np.inf:
            return np.zeros(self.nbx * self.nby, dtype=np.bool_)
        search(s, t, -1.0, dt < np.inf, ds)
        return ds + dt <= (1.0 + eps) * d + extra
