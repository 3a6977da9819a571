"""The Composer of Alg. 1 compiled: H(s) = Σ_k Σ_i H_i(s) (Eq. h_slot, Eq. superposition) at many points.

``metric.model.compose_lie`` is the differentiable torch reference (training, tests). This kernel
computes the same sums for inference, in one compiled loop nest per block of points, with every
intermediate in registers or a block-sized scratch row. It reads per-(keypoint, slot) tables that
``metric.router_kernel.scene_tables`` derives once per scene:

* RotSym needs no rotation step: rotating the blended direction v by Δθ before taking its double
  angle is rotating the double angle by 2Δθ, so the Δθ rotation is folded into per-slot blend
  weights; a shear slot is an aniso slot turned by 45° (RotSym(B_shear, v) = RotSym(B_aniso,
  R(π/4) v)), so all 6 non-iso slots share one formula and iso slots need no direction;
* the kernel exp(-rate (d²/r²)^{p/2}) is exp(-exp(p/2 ln d² + ln rate - p/2 ln r²)): one
  logarithm per (keypoint, point), then an fma and two exps per slot (``metric.fexp``);
* the goal keypoint's two kernels share centre (the goal) and scale (r̂) and merge into one.

Cut-off: a kernel term whose bound at the block's nearest point to its centre (direction factors
≤ 1) is below ``cutoff`` is skipped on that block: every H component changes by at most
18·cutoff per skipped keypoint. ``cutoff=0`` is exact. test/core/test_kernels.py compares this
kernel with ``compose_lie`` (1e-12 relative in float64).
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit, njit_fast, njit_inline
from .fexp import fexp

BIN_MIN_KEYPOINTS = 16    # with more keypoints (and a cut-off), each block visits only those that can reach it


@njit_inline
def _block_box(px, py, a0, a1):
    """Bounding box (xlo, xhi, ylo, yhi) of the points a0..a1-1 of one block."""
    xlo, xhi, ylo, yhi = px[a0], px[a0], py[a0], py[a0]
    for j in range(a0, a1):
        xlo = min(xlo, px[j])
        xhi = max(xhi, px[j])
        ylo = min(ylo, py[j])
        yhi = max(yhi, py[j])
    return xlo, xhi, ylo, yhi


@njit_fast
def _compose(px, py, starts, ends, kx, ky, gx0, gy0, wg, wo, hp, cg, co, blend, iso, cutoff_log, reach2, out,
             live_block, cand_ptr, cand_idx, eps_k, eps_d, one, two):
    """H components into out (3,P) for points (px, py), per block [starts[b], ends[b]).

    Tables per (keypoint k, slot s): wg/wo the signed goal-/keypoint-centred kernel weights
    (g a sgn w_ker), hp = p/2, cg/co = ln(rate) - hp ln(r^2) of the two kernels, blend (K, 12, 4)
    the direction rows of the 6 non-iso slots (Δθ and the shear's 45° folded in), iso[s] whether
    slot s is isotropic. A kernel term is skipped on a block when its bound at the block's
    nearest point to its centre is below exp(cutoff_log) (cutoff_log = -inf: nothing skipped).
    ``live_block[b]`` tells whether any term was live on block b (else its H is exactly 0).
    ``reach2`` > 0: the last keypoint (the goal's) is windowed by (1 - d²/reach2)² within the reach (d the
    distance to the goal) and skipped on blocks wholly beyond it. Block b visits only the keypoints
    cand_idx[cand_ptr[b]:cand_ptr[b + 1]] (ascending; ``candidates``): a superset of those with a live term.
    """
    K, S = wg.shape
    B = 0
    for b in range(starts.shape[0]):
        B = max(B, ends[b] - starts[b])
    dt = out.dtype
    lg = np.empty(B, dt)
    ux = np.empty(B, dt)
    uy = np.empty(B, dt)
    lk = np.empty(B, dt)
    nx = np.empty(B, dt)
    ny = np.empty(B, dt)
    mag = np.empty(B, dt)
    ha = np.empty(B, dt)
    hb = np.empty(B, dt)
    hc = np.empty(B, dt)
    win = np.empty(B, dt)
    live_g = np.zeros(wg.shape[1], dtype=np.bool_)
    live_o = np.zeros(wg.shape[1], dtype=np.bool_)
    for b in range(starts.shape[0]):
        a0, a1 = starts[b], ends[b]
        n = a1 - a0
        xlo, xhi, ylo, yhi = _block_box(px, py, a0, a1)     # for the cut-off
        dgx = max(max(xlo - gx0, gx0 - xhi), 0.0)
        dgy = max(max(ylo - gy0, gy0 - yhi), 0.0)
        lbg = math.log(dgx * dgx + dgy * dgy + 1e-12)
        goal_out = reach2 > 0.0 and dgx * dgx + dgy * dgy >= reach2
        prepared = False            # the per-point goal terms, computed once a live term is found
        for ci in range(cand_ptr[b], cand_ptr[b + 1]):
            k = cand_idx[ci]
            if goal_out and k == K - 1:
                continue
            xk, yk = kx[k], ky[k]
            dkx = max(max(xlo - xk, xk - xhi), 0.0)
            dky = max(max(ylo - yk, yk - yhi), 0.0)
            lbk = math.log(dkx * dkx + dky * dky + 1e-12)
            # which kernel terms are live on this block; keypoint-centred ones need ln d_k^2, every
            # live non-iso slot needs the keypoint's normal: each is computed once per block
            need_lk, need_n, any_live = False, False, False
            for s in range(S):
                lg_ok = wg[k, s] != 0.0 and math.log(abs(wg[k, s])) - math.exp(hp[k, s] * lbg + cg[k, s]) > cutoff_log
                lo_ok = wo[k, s] != 0.0 and math.log(abs(wo[k, s])) - math.exp(hp[k, s] * lbk + co[k, s]) > cutoff_log
                live_g[s], live_o[s] = lg_ok, lo_ok
                need_lk = need_lk or lo_ok
                need_n = need_n or ((lg_ok or lo_ok) and not iso[s])
                any_live = any_live or lg_ok or lo_ok
            if not any_live:
                continue
            if not prepared:
                prepared = True
                for j in range(n):
                    ex = gx0 - px[a0 + j]
                    ey = gy0 - py[a0 + j]
                    d2 = ex * ex + ey * ey
                    lg[j] = math.log(d2 + eps_k)
                    inv = one / math.sqrt(d2 + eps_d)
                    ux[j] = ex * inv
                    uy[j] = ey * inv
                    if reach2 > 0.0:
                        x = max(one - d2 / reach2, 0.0)
                        win[j] = x * x
                    ha[j] = 0.0
                    hb[j] = 0.0
                    hc[j] = 0.0
            if need_lk or need_n:
                for j in range(n):
                    dx = px[a0 + j] - xk
                    dy = py[a0 + j] - yk
                    d2 = dx * dx + dy * dy
                    lk[j] = math.log(d2 + eps_k)
                    inv = one / math.sqrt(d2 + eps_d)
                    nx[j] = dx * inv
                    ny[j] = dy * inv
            r = 0
            for s in range(S):
                w_g, w_o, h, c_g, c_o = wg[k, s], wo[k, s], hp[k, s], cg[k, s], co[k, s]
                if not iso[s]:
                    r += 1
                if not (live_g[s] or live_o[s]):
                    continue
                if live_g[s] and live_o[s]:
                    for j in range(n):
                        mag[j] = w_g * fexp(-fexp(h * lg[j] + c_g)) + w_o * fexp(-fexp(h * lk[j] + c_o))
                elif live_g[s]:
                    for j in range(n):
                        mag[j] = w_g * fexp(-fexp(h * lg[j] + c_g))
                else:
                    for j in range(n):
                        mag[j] = w_o * fexp(-fexp(h * lk[j] + c_o))
                if reach2 > 0.0 and k == K - 1:
                    for j in range(n):
                        mag[j] *= win[j]
                if iso[s]:
                    for j in range(n):
                        ha[j] += mag[j]
                        hc[j] += mag[j]
                else:
                    i = r - 1
                    bx0, bx1, bx2, bx3 = blend[k, i, 0], blend[k, i, 1], blend[k, i, 2], blend[k, i, 3]
                    by0, by1, by2, by3 = blend[k, 6 + i, 0], blend[k, 6 + i, 1], blend[k, 6 + i, 2], blend[k, 6 + i, 3]
                    for j in range(n):
                        vx = bx0 * ux[j] + bx1 * uy[j] + bx2 * nx[j] + bx3 * ny[j]
                        vy = by0 * ux[j] + by1 * uy[j] + by2 * nx[j] + by3 * ny[j]
                        q = mag[j] / (vx * vx + vy * vy + eps_d)
                        cc = q * (vx * vx - vy * vy)
                        ha[j] += cc
                        hc[j] -= cc
                        hb[j] += two * q * vx * vy
        live_block[b] = prepared
        for j in range(n):
            out[0, a0 + j] = ha[j] if prepared else 0.0
            out[1, a0 + j] = hb[j] if prepared else 0.0
            out[2, a0 + j] = hc[j] if prepared else 0.0


@njit
def _candidates(starts, ends, px, py, kx, ky, r2, goal_idx, g2, gx0, gy0, cell, x0, y0, nbx, nby, bin_ptr, bin_idx,
                wide_idx):
    """Per block, the keypoints whose support can reach it, ascending, as CSR (cand_ptr, cand_idx): those whose
    keypoint-centred support (squared radius r2[k] round (kx, ky)) meets the block's bounding box, found in the
    uniform bins of side ``cell`` (the binned keypoints' support radii are <= cell) or, for the few of
    ``wide_idx`` with a wider support, tested on every block, and those of ``goal_idx`` whose goal-centred
    support (g2, round the goal) meets it."""
    K = kx.shape[0]
    nb = starts.shape[0]
    ptr = np.zeros(nb + 1, dtype=np.int64)
    out = np.empty(max(16, 4 * nb), dtype=np.int64)
    buf = np.empty(K, dtype=np.int64)
    stamp = np.full(K, -1, dtype=np.int64)
    gmax = 0.0
    for i in range(goal_idx.shape[0]):
        gmax = max(gmax, g2[i])
    n_out = 0
    for b in range(nb):
        a0, a1 = starts[b], ends[b]
        xlo, xhi, ylo, yhi = _block_box(px, py, a0, a1)
        c = 0
        i0 = max(0, int(math.floor((xlo - x0) / cell)) - 1)
        i1 = min(nbx - 1, int(math.floor((xhi - x0) / cell)) + 1)
        j0 = max(0, int(math.floor((ylo - y0) / cell)) - 1)
        j1 = min(nby - 1, int(math.floor((yhi - y0) / cell)) + 1)
        for bj in range(j0, j1 + 1):
            for bi in range(i0, i1 + 1):
                q = bj * nbx + bi
                for e in range(bin_ptr[q], bin_ptr[q + 1]):
                    k = bin_idx[e]
                    dx = max(max(xlo - kx[k], kx[k] - xhi), 0.0)
                    dy = max(max(ylo - ky[k], ky[k] - yhi), 0.0)
                    if dx * dx + dy * dy < r2[k] and stamp[k] != b:
                        stamp[k] = b
                        buf[c] = k
                        c += 1
        for i in range(wide_idx.shape[0]):      # the bins' test again: a shared helper (inlined or not) made
            k = wide_idx[i]                      # exact path costs 2x slower under numba 0.68 (measured)
            dx = max(max(xlo - kx[k], kx[k] - xhi), 0.0)
            dy = max(max(ylo - ky[k], ky[k] - yhi), 0.0)
            if dx * dx + dy * dy < r2[k] and stamp[k] != b:
                stamp[k] = b
                buf[c] = k
                c += 1
        dgx = max(max(xlo - gx0, gx0 - xhi), 0.0)
        dgy = max(max(ylo - gy0, gy0 - yhi), 0.0)
        dg = dgx * dgx + dgy * dgy
        if dg < gmax:
            for i in range(goal_idx.shape[0]):
                k = goal_idx[i]
                if dg < g2[i] and stamp[k] != b:
                    stamp[k] = b
                    buf[c] = k
                    c += 1
        if n_out + c > out.shape[0]:
            grown = np.empty(2 * (n_out + c), dtype=np.int64)
            grown[:n_out] = out[:n_out]
            out = grown
        out[n_out:n_out + c] = np.sort(buf[:c])
        n_out += c
        ptr[b + 1] = n_out
    return ptr, out[:n_out].copy()


def _support2(w, c, hp, cutoff_log):
    """Squared radius beyond which every term exp(ln|w| - exp(hp ln(d^2 + 1e-12) + c)) of a row is below
    exp(cutoff_log): per row, the max over its terms (0 when none can be live); a relative margin keeps
    it a superset of the kernel's own test in float32."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = np.log(np.abs(w)) - cutoff_log                         # > 0: the term can be live somewhere
        r2 = np.where(a > 0, np.exp((np.log(np.where(a > 0, a, 1.0)) - c) / hp), 0.0)
    if not r2.size:
        return np.zeros(len(w))
    m = np.max(r2, axis=1)
    return np.where(m > 0, m * (1.0 + 1e-4) + 1e-9, 0.0)     # 0: no term of the row is ever live


class SceneTables:
    """A scene's per-(keypoint, slot) Composer tables (float64), obstacles first, the goal keypoint last.

    wg/wo (K, 9): signed goal-/keypoint-centred kernel weights g·α·sgn·w_ker; hp = p/2; cg/co
    = ln(σ d) - hp ln(r²) of the goal kernel (r̂ = range·Δs) and of the keypoint kernel
    (r̃ = r_k·Δs; r̂ for the goal keypoint); blend (K, 12, 4): the non-iso slots' direction rows
    (x rows then y rows) multiplying (goal-dir x, y, normal x, y), Δθ and the shear's 45° folded in;
    ``reach``: the bounded support of the goal keypoint's terms (0: unbounded, the paper's model).
    """

    def __init__(self, wg, wo, hp, cg, co, blend, keypoints, goal, reach: float = 0.0):
        self.wg, self.wo, self.hp, self.cg, self.co, self.blend = wg, wo, hp, cg, co, blend
        self.keypoints, self.goal = keypoints, goal
        self.reach = float(reach)     # > 0: the goal keypoint's window (model.goal_window), metres
        self.K = len(keypoints)
        self._by_dtype: dict = {}
        self._bins: dict = {}
        self._parent: SceneTables | None = None     # ``with_goal``'s source, whose arrays are shared
        self._goal_row: SceneTables | None = None   # ``goal_row``'s, cached on the source

    def supports(self, cutoff_log: float):
        """(r2, g2) per keypoint: the squared distance from the keypoint (r2) and from the goal (g2) beyond
        which none of its terms is above exp(cutoff_log) (``_support2``; the goal keypoint's g2 capped by
        its window). The kernel skips a keypoint on any block farther than that."""
        wg, wo = self.arrays(np.float64)[4:6]
        r2 = _support2(wo, self.co, self.hp, cutoff_log)
        g2 = _support2(wg, self.cg, self.hp, cutoff_log)
        if self.reach > 0 and len(g2):
            g2[-1] = min(g2[-1], self.reach ** 2 * (1.0 + 1e-4))
        return r2, g2

    def with_goal(self, goal) -> "SceneTables":
        """The same tables for a goal moved to ``goal`` (the goal keypoint's constants do not depend on where
        it is, only its position moves). The keypoint bins are shared when the goal keypoint's own term is merged
        into its goal-centred one (``arrays``: same scale): the bins then place only the obstacles, and test the
        goal-centred terms at the goal of the call."""
        keypoints = self.keypoints.copy()
        keypoints[-1] = goal
        out = SceneTables(self.wg, self.wo, self.hp, self.cg, self.co, self.blend, keypoints,
                          np.asarray(goal, float), self.reach)
        out._parent = self._parent or self
        if self.K and np.array_equal(self.cg[-1], self.co[-1]):
            out._bins = self._bins
        return out

    def goal_row(self) -> "SceneTables":
        """The goal keypoint's tables alone, at this scene's goal (made once per source of ``with_goal``, whose
        arrays its moved copies share)."""
        src = self._parent or self
        if src._goal_row is None:
            src._goal_row = SceneTables(src.wg[-1:], src.wo[-1:], src.hp[-1:], src.cg[-1:], src.co[-1:],
                                        src.blend[-1:], src.keypoints[-1:], src.goal, src.reach)
        return src._goal_row.with_goal(self.goal)

    def changed_keypoints(self, other: "SceneTables") -> np.ndarray | None:
        """Indices of the keypoints whose position or tables differ from ``other``'s (same keypoint count,
        goal and window), or None when the two scenes are not comparable that way."""
        if other.K != self.K or not np.array_equal(other.goal, self.goal) or other.reach != self.reach:
            return None
        diff = np.any(self.keypoints != other.keypoints, axis=1)
        for a, b in ((self.wg, other.wg), (self.wo, other.wo), (self.hp, other.hp), (self.cg, other.cg),
                     (self.co, other.co), (self.blend, other.blend)):
            diff |= np.any((a != b).reshape(self.K, -1), axis=1)
        return np.flatnonzero(diff)

    def candidates(self, starts, ends, px, py, cutoff_log: float):
        """Per block the keypoints ``_compose`` visits (CSR): all of them without a cut-off or for a few
        keypoints, else those whose supports (``_support2``) can reach the block (``_candidates``)."""
        nb = len(starts)
        if cutoff_log < -1e299 or self.K <= BIN_MIN_KEYPOINTS:
            return np.arange(nb + 1, dtype=np.int64) * self.K, np.tile(np.arange(self.K, dtype=np.int64), nb)
        key = float(cutoff_log)
        if key not in self._bins:
            r2, g2 = self.supports(cutoff_log)
            goal_idx = np.flatnonzero(g2 > 0)
            kx, ky = self.keypoints[:, 0], self.keypoints[:, 1]
            x0, y0 = float(kx.min()), float(ky.min())
            extent = max(float(kx.max() - x0), float(ky.max() - y0), 1e-9)
            # a bin holds a support radius (the candidates look one bin around) of all but the widest 1 % (a few
            # large discs would make every bin hold thousands); there are <= ~4 K bins
            live = r2 > 0
            typical = float(np.percentile(r2[live], 99)) if live.any() else 0.0
            cell = max(math.sqrt(typical), extent / (2.0 * math.sqrt(self.K)), 1e-9)
            wide = r2 > cell * cell
            nbx = int((kx.max() - x0) // cell) + 1
            nby = int((ky.max() - y0) // cell) + 1
            binned = np.flatnonzero(live & ~wide)                      # a keypoint with no live term: nowhere
            bins = ((ky[binned] - y0) // cell).astype(np.int64) * nbx + ((kx[binned] - x0) // cell).astype(np.int64)
            order = np.argsort(bins, kind="stable")
            bin_ptr = np.searchsorted(bins[order], np.arange(nbx * nby + 1)).astype(np.int64)
            self._bins[key] = (r2, goal_idx, g2[goal_idx], cell, x0, y0, nbx, nby, bin_ptr,
                               binned[order].astype(np.int64), np.flatnonzero(wide).astype(np.int64))
        r2, goal_idx, g2, cell, x0, y0, nbx, nby, bin_ptr, bin_idx, wide_idx = self._bins[key]
        kx, ky = (np.ascontiguousarray(self.keypoints[:, i], dtype=np.float64) for i in (0, 1))
        return _candidates(starts, ends, np.asarray(px, np.float64), np.asarray(py, np.float64), kx, ky, r2,
                           goal_idx, g2, float(self.goal[0]), float(self.goal[1]), cell, x0, y0, nbx, nby,
                           bin_ptr, bin_idx, wide_idx)

    def arrays(self, dtype):
        """The flat arrays ``_compose`` reads, in ``dtype`` (cached). The goal keypoint's two kernels have
        the same centre (the goal) and scale (r̂): one kernel with weight wg + wo, its keypoint-centred
        term off (so no normals are computed for it)."""
        key = np.dtype(dtype).str
        if key not in self._by_dtype:
            c = lambda a: np.ascontiguousarray(a, dtype=dtype)
            if self._parent is not None:          # ``with_goal``: only the goal's position moved
                rest = self._parent.arrays(dtype)[4:]
            else:
                wg, wo = self.wg.copy(), self.wo.copy()
                if np.array_equal(self.cg[-1], self.co[-1]):
                    wg[-1] += wo[-1]
                    wo[-1] = 0.0
                rest = (c(wg), c(wo), c(self.hp), c(self.cg), c(self.co), c(self.blend),
                        np.arange(self.wg.shape[1]) % 3 == 0)
            self._by_dtype[key] = (c(self.keypoints[:, 0]), c(self.keypoints[:, 1]), dtype(self.goal[0]),
                                   dtype(self.goal[1]), *rest)
        return self._by_dtype[key]


def compose_rows(tab: SceneTables, points, dtype=np.float64, ranges=None, cutoff: float = 0.0,
                 block: int = 256, return_live: bool = False):
    """Unbounded H at points (P,2) as rows (3, P): H_xx, H_xy, H_yy (and, with ``return_live``, a bool per
    block: whether any term was live there; where not, H is exactly 0).

    Points are processed in blocks: consecutive runs of ``block``, or the given ``ranges``
    [(start, end)] (e.g. the tiles of ``lattice_tiles``, which make the cut-off effective).
    """
    pts = np.asarray(points)
    P = len(pts)
    out = np.empty((3, P), dtype=dtype)
    if P == 0:
        return (out, np.zeros(0, dtype=bool)) if return_live else out
    if ranges is None:
        starts = np.arange(0, P, block, dtype=np.int64)
        ends = np.minimum(starts + block, P)
    else:
        starts = np.array([a for a, _ in ranges], dtype=np.int64)
        ends = np.array([b for _, b in ranges], dtype=np.int64)
    kx, ky, gx, gy, wg, wo, hp, cg, co, blend, iso = tab.arrays(dtype)
    px = np.ascontiguousarray(pts[:, 0], dtype=dtype)
    py = np.ascontiguousarray(pts[:, 1], dtype=dtype)
    cl = math.log(cutoff) if cutoff > 0 else -1e300       # finite: the kernel is compiled with fast-math
    reach2 = tab.reach * tab.reach if tab.reach > 0 else -1.0
    live = np.empty(len(starts), dtype=np.bool_)
    cand_ptr, cand_idx = tab.candidates(starts, ends, px, py, cl)
    _compose(px, py, starts, ends, kx, ky, gx, gy, wg, wo, hp, cg, co, blend, iso, cl, dtype(reach2), out, live,
             cand_ptr, cand_idx, dtype(1e-12), dtype(1e-18), dtype(1.0), dtype(2.0))
    return (out, live) if return_live else out


@njit
def _tile_order(mx, my, sx, sy):
    perm = np.empty(mx * my, dtype=np.int64)
    ends = np.empty(-(-mx // sx) * -(-my // sy), dtype=np.int64)
    a = 0
    t = 0
    for i0 in range(0, my, sy):
        for j0 in range(0, mx, sx):
            for i in range(i0, min(i0 + sy, my)):
                for j in range(j0, min(j0 + sx, mx)):
                    perm[a] = i * mx + j
                    a += 1
            ends[t] = a
            t += 1
    return perm, ends


def lattice_tiles(mx: int, my: int, tile: int = 16):
    """Square tiles of a row-major lattice of my rows and mx columns: (permutation to tile order,
    [(start, end)] per tile). Tiles run row by row, each of about ``tile`` a side (the sides that split the
    lattice into equal parts, the last ones shorter), their points row by row."""
    sides = []
    for m in (mx, my):
        nt = -(-m // tile)
        sides.append(-(-m // nt))
    perm, ends = _tile_order(int(mx), int(my), int(sides[0]), int(sides[1]))
    starts = np.concatenate([[0], ends[:-1]])
    return perm, list(zip(starts.tolist(), ends.tolist()))
