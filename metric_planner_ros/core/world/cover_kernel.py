"""The compiled kernels of ``world.decompose`` (numba): the exact squared distance transform, the exact distance
to the nearest free square near walls, and the multi-scale tiling with its final pass (``_cover``), whose steps
are described in ``world.decompose``'s docstring; they replaced numpy passes with the same output (bit-identical
discs on every bench map and on random masks), ~3x faster, and scipy's ``distance_transform_edt``, ~5x.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit

__all__ = ["squared_edt"]


@njit
def squared_edt(target):
    """Exact squared Euclidean distance (int64, cells) from every cell centre to the nearest ``target`` cell's
    centre, -1 when there is none (Felzenszwalb-Huttenlocher: a column scan, then the lower envelope of
    parabolas per row; the values of ``scipy.ndimage.distance_transform_edt(~target) ** 2``, in O(H W))."""
    H, W = target.shape
    big = H + W + 1
    g = np.empty((H, W), np.int64)
    for j in range(W):
        d = big
        for i in range(H):
            if target[i, j]:
                d = 0
            elif d < big:
                d += 1
            g[i, j] = d
        for i in range(H - 2, -1, -1):
            if g[i + 1, j] + 1 < g[i, j]:
                g[i, j] = g[i + 1, j] + 1
    out = np.empty((H, W), np.int64)
    v = np.empty(W, np.int64)
    z = np.empty(W + 1)
    f = np.empty(W, np.int64)
    for i in range(H):
        k = -1
        for q in range(W):
            if g[i, q] >= big:
                continue
            f[q] = g[i, q] * g[i, q]
            if k < 0:
                k = 0
                v[0] = q
                z[0] = -np.inf
                z[1] = np.inf
                continue
            while True:
                p = v[k]
                sq = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
                if sq <= z[k] and k > 0:
                    k -= 1
                else:
                    break
            if sq <= z[k]:          # k == 0: the new parabola replaces the first
                v[0] = q
                z[0] = -np.inf
                z[1] = np.inf
                continue
            k += 1
            v[k] = q
            z[k] = sq
            z[k + 1] = np.inf
        if k < 0:
            for q in range(W):
                out[i, q] = -1
            continue
        k = 0
        for q in range(W):
            while z[k + 1] < q:
                k += 1
            out[i, q] = (q - v[k]) * (q - v[k]) + f[v[k]]
    return out



@njit
def _nearest_free(free, rows, cols, oy, ox, g):
    """Per cell (rows, cols: padded indices), g of the first offset (in the given order) that lands on a free
    cell, +inf if none."""
    val = np.full(rows.size, np.inf)
    for n in range(rows.size):
        r, c = rows[n], cols[n]
        for k in range(oy.size):
            if free[r + oy[k], c + ox[k]]:
                val[n] = g[k]
                break
    return val


@njit
def _tile_centres(ur, uc, ru, a, sy, sx, rad, H, W):
    """One tiling pass (see ``_cover``): flat centres, the tiles' centre cells that hold their tile's uncovered
    cells first, then the uncovered cells of largest allowed radius that do, each group in tile order."""
    n = ur.size
    ntc = (W - sx) // a + 2
    nt = ((H - sy) // a + 2) * ntc
    tid = np.empty(n, np.int64)
    tgr = np.full(nt, -1)
    tgc = np.empty(nt, np.int64)
    tmax = np.full(nt, -np.inf)
    kv = np.empty(n)
    row_of, col_of = np.empty(H, np.int64), np.empty(W, np.int64)   # a cell's tile row / column (no division per cell)
    for y in range(H):
        row_of[y] = (y - sy + a) // a - 1                              # >= -1: non-negative operands
    for x in range(W):
        col_of[x] = (x - sx + a) // a - 1
    for k in range(n):
        y, x = ur[k], uc[k]
        ttr, ttc = row_of[y], col_of[x]
        t = (ttr + 1) * ntc + (ttc + 1)
        tid[k] = t
        if tgr[t] < 0:                                                # centre cell of the clipped tile
            tgr[t] = (max(sy + ttr * a, 0) + min(sy + (ttr + 1) * a, H) - 1) // 2
            tgc[t] = (max(sx + ttc * a, 0) + min(sx + (ttc + 1) * a, W) - 1) // 2
        dy, dx = y - tgr[t], x - tgc[t]
        v = ru[k] - 1e-7 * float(dy * dy + dx * dx) / (a * a)
        kv[k] = v
        if v > tmax[t]:
            tmax[t] = v
    sel = np.full(nt, n)
    need_g = np.zeros(nt)
    for k in range(n):
        t = tid[k]
        if sel[t] == n and kv[k] == tmax[t]:
            sel[t] = k
        vg = (abs(ur[k] - tgr[t]) + 0.5) ** 2 + (abs(uc[k] - tgc[t]) + 0.5) ** 2
        if vg > need_g[t]:
            need_g[t] = vg
    need_a = np.zeros(nt)
    for k in range(n):
        t = tid[k]
        s = sel[t]
        va = (abs(ur[k] - ur[s]) + 0.5) ** 2 + (abs(uc[k] - uc[s]) + 0.5) ** 2
        if va > need_a[t]:
            need_a[t] = va
    out_g = np.empty(nt, np.int64)
    out_a = np.empty(nt, np.int64)
    ng = na = 0
    for t in range(nt):
        if tgr[t] < 0:                                                # no uncovered cell in this tile
            continue
        cg = tgr[t] * W + tgc[t]
        rg = rad[cg]                                                  # -inf on free cells: never a centre
        if rg > 0 and need_g[t] <= rg * rg:
            out_g[ng] = cg
            ng += 1
            continue
        s = sel[t]
        ca = ur[s] * W + uc[s]
        ra = rad[ca]
        if ra > 0 and need_a[t] <= ra * ra:
            out_a[na] = ca
            na += 1
    return np.concatenate((out_g[:ng], out_a[:na]))


@njit
def _best_centres(ur, uc, rad, H, W, reach):
    """The final pass (see ``_cover``): per uncovered cell the blocked cell within ``reach`` whose allowed disc
    holds it with the largest radius (then nearest, then first offset in row-major order); distinct flat picks."""
    n = ur.size
    best = np.empty(n, np.int64)
    for k in range(n):
        best_r, best_d = -np.inf, np.inf
        best[k] = ur[k] * W + uc[k]
        for dy in range(-reach, reach + 1):
            r = ur[k] + dy
            for dx in range(-reach, reach + 1):
                c = uc[k] + dx
                if r < 0 or r >= H or c < 0 or c >= W:
                    continue
                rc = rad[r * W + c]
                fc2 = (abs(dy) + 0.5) ** 2 + (abs(dx) + 0.5) ** 2
                if rc > 0 and rc * rc >= fc2 and (rc > best_r or (rc == best_r and fc2 < best_d)):
                    best_r, best_d, best[k] = rc, fc2, r * W + c
    return np.unique(best)


@njit
def _mark(centres, rad, blocked, covered, pending, H, W):
    """Discs at the flat ``centres`` with their allowed radius: each is credited with the farthest corner of the
    blocked cells it fully contains (exact corner test, row spans as ``_spans``) that were uncovered before this
    pass; those cells are marked covered after it. Returns the credits."""
    credit = np.zeros(centres.size)
    npend = 0
    for d in range(centres.size):
        cr, cc = centres[d] // W, centres[d] % W
        r = rad[centres[d]]
        R = min(int(math.floor(r - 0.5)), H)       # |di| + 1/2 <= r
        for di in range(max(-R, -cr), min(R, H - 1 - cr) + 1):
            h = abs(di) + 0.5
            w = np.floor(math.sqrt(max(r * r - h * h, 0.0)) - 0.5)
            if (w + 0.5) ** 2 + h * h > r * r:     # float fix-ups of the exact test
                w -= 1.0
            if (w + 1.5) ** 2 + h * h <= r * r:
                w += 1.0
            wi = int(min(w, W))
            c0, c1 = max(cc - wi, 0), min(cc + wi, W - 1)
            if wi < 0 or c1 < c0:
                continue
            base = (cr + di) * W
            for c in range(c0, c1 + 1):
                f = base + c
                if blocked[f] and covered[f] != 1:
                    v = math.hypot(h, abs(c - cc) + 0.5)
                    if v > credit[d]:
                        credit[d] = v
                    if covered[f] == 0:
                        covered[f] = 2
                        pending[npend] = f
                        npend += 1
    for k in range(npend):                         # after the pass: every disc is credited alike
        covered[pending[k]] = 1
    return credit


@njit
def _cover(blocked, rad, H, W, levels, reach):
    """The multi-scale tiling and the final pass of ``cover_with_discs`` (module docstring): flat centres and
    credits of every disc of every pass, in pass order (credit 0: the disc covered nothing first)."""
    covered = np.zeros(H * W, np.uint8)
    U = np.flatnonzero(blocked)
    ur, uc = U // W, U % W                   # filtered with U below (no division per pass)
    pending = np.empty(U.size, np.int64)
    out_c = [np.empty(0, np.int64)]
    out_k = [np.empty(0)]
    for a in levels:
        h = a // 2
        nshift = 1 if a == 1 else 4
        for s in range(nshift):
            if U.size == 0:
                break
            sy = h if s == 1 or s == 3 else 0
            sx = h if s == 1 or s == 2 else 0
            if a == 1:
                centres = _best_centres(ur, uc, rad, H, W, reach)
            else:
                centres = _tile_centres(ur, uc, rad[U], a, sy, sx, rad, H, W)
            if centres.size == 0:
                continue
            out_c.append(centres)
            out_k.append(_mark(centres, rad, blocked, covered, pending, H, W))
            keep = np.empty(U.size, np.bool_)
            for k in range(U.size):
                keep[k] = covered[U[k]] == 0
            U, ur, uc = U[keep], ur[keep], uc[keep]
    n = 0
    for c in out_c:
        n += c.size
    cen, cred = np.empty(n, np.int64), np.empty(n)
    n = 0
    for c, k in zip(out_c, out_k):
        cen[n:n + c.size] = c
        cred[n:n + c.size] = k
        n += c.size
    return cen, cred, U.size
