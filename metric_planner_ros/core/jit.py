"""Compiled (numba) kernels for the planner's hot paths: the Composer, edge costs, the guard, Dijkstra.

``fastfield.compose_tables`` evaluates the Composer in blocked numpy: ~40 array passes per block,
each a separate call that reads and writes memory. Here the same sums run in one compiled loop nest
per block of points, with every intermediate in registers or a block-sized scratch row, so the
work is the arithmetic itself. numpy's own exp is vectorised (SIMD); a compiled scalar libm exp
would be several times slower, so ``fexp`` is an exp written out (Cody-Waite range reduction,
a Taylor polynomial, 2^n by building the float's exponent bits) that LLVM vectorises like any
other arithmetic: degree 12 in float64 (a few ulps, plus ~3e-17 |x| from the range reduction under
fast-math), degree 7 in float32, computed in float32 throughout (< 3e-7 relative, ~5 ulps).

Everything here is optional: without numba (``import numba`` fails) or with METRIC_PLANNER_JIT=0
the planner uses the numpy implementations, which compute the same quantities (the tests compare
the two). The first call of each kernel compiles it (a few seconds, cached on disk by numba;
``warm_up`` does it for the planner at construction).
"""
from __future__ import annotations

import math
import os

import numpy as np

try:
    if os.environ.get("METRIC_PLANNER_JIT", "1").strip() in ("0", "false", "no", "off"):
        raise ImportError("disabled by METRIC_PLANNER_JIT")
    import numba
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic, overload
    AVAILABLE = True
    WHY_NOT = ""
except ImportError as exc:          # pragma: no cover - exercised by the METRIC_PLANNER_JIT=0 tests
    AVAILABLE = False
    WHY_NOT = str(exc)

if AVAILABLE:
    # Fast-math (reassociation, no NaN/inf semantics) only where it buys vectorisation: the Composer,
    # the lattice metric and fexp. Their inputs and intermediates are finite by construction (fexp clamps
    # its argument; the cut-off threshold is a finite number). Everything else (graph, Dijkstra with its
    # inf distances, refinement with its isfinite checks, exact costs) is compiled with IEEE semantics.
    # (Without "reassoc" the exp runs ~1.7x slower; with it its error grows by ~3e-17 |x|.)
    FASTMATH = True
    _njit_fast = numba.njit(fastmath=FASTMATH, cache=True, nogil=True, error_model="numpy")
    _njit = numba.njit(cache=True, nogil=True, error_model="numpy")

    @intrinsic
    def _bits_to_float(typingctx, bits):
        """Reinterpret an int32 / int64 as float32 / float64 (the same bits)."""
        if bits == types.int32:
            sig, llty = types.float32(types.int32), ir.FloatType()
        elif bits == types.int64:
            sig, llty = types.float64(types.int64), ir.DoubleType()
        else:
            return None

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], llty)
        return sig, codegen

    def fexp(x):                                    # noqa: D401 - typed by the overload below
        """exp(x), vectorisable (see the module docstring)."""
        raise NotImplementedError

    _F32 = np.float32
    _LOG2E32, _LN2HI32, _LN2LO32 = _F32(1.4426950408889634), _F32(0.693145751953125), _F32(1.428606765330187e-06)
    _LO32, _HI32, _HALF32, _ZERO32 = _F32(-87.0), _F32(88.0), _F32(0.5), _F32(0.0)
    _C32 = tuple(_F32(1.0 / math.factorial(i)) for i in range(8))
    _LOG2E, _LN2HI, _LN2LO = 1.4426950408889634, 0.6931471803691238, 1.9082149292705877e-10
    _C64 = tuple(1.0 / math.factorial(i) for i in range(13))

    @overload(fexp, jit_options={"fastmath": FASTMATH})
    def _fexp_impl(x):
        if x == types.float32:
            c0, c1, c2, c3, c4, c5, c6, c7 = _C32

            def impl32(x):
                # every step in float32 (an int or float64 intermediate would halve the SIMD width)
                xc = min(max(x, _LO32), _HI32)
                n = np.floor(xc * _LOG2E32 + _HALF32)
                f = (xc - n * _LN2HI32) - n * _LN2LO32
                p = c7
                p = p * f + c6
                p = p * f + c5
                p = p * f + c4
                p = p * f + c3
                p = p * f + c2
                p = p * f + c1
                p = p * f + c0
                scale = _bits_to_float(np.int32((np.int32(n) + 127) << 23))
                return _ZERO32 if x < _LO32 else p * scale
            return impl32
        if x == types.float64:
            c = _C64

            def impl64(x):
                xc = min(max(x, -708.0), 709.0)
                n = np.floor(xc * _LOG2E + 0.5)
                f = (xc - n * _LN2HI) - n * _LN2LO
                p = c[12]
                p = p * f + c[11]
                p = p * f + c[10]
                p = p * f + c[9]
                p = p * f + c[8]
                p = p * f + c[7]
                p = p * f + c[6]
                p = p * f + c[5]
                p = p * f + c[4]
                p = p * f + c[3]
                p = p * f + c[2]
                p = p * f + c[1]
                p = p * f + c[0]
                scale = _bits_to_float((np.int64(n) + 1023) << 52)
                return 0.0 if x < -708.0 else p * scale
            return impl64
        return None

    @_njit_fast
    def exp_array(x, out):
        """out[:] = fexp(x[:]) (for tests and benchmarks of fexp itself)."""
        for i in range(x.shape[0]):
            out[i] = fexp(x[i])

    # ------------------------------------------------------------------------------------ Composer
    @_njit_fast
    def _compose(px, py, starts, ends, kx, ky, gx0, gy0, wg, wo, hp, cg, co, blend, iso, cutoff_log, out,
                 eps_k, eps_d, one, two):
        """H components into out (3,P) for points (px, py), per block [starts[b], ends[b]).

        Tables per (keypoint k, slot s): wg/wo the signed goal-/keypoint-centred kernel weights
        (g a sgn w_ker), hp = p/2, cg/co = ln(rate) - hp ln(r^2) of the two kernels, blend (K, 12, 4)
        the direction rows of the 6 non-iso slots (Δθ and the shear's 45° folded in), iso[s] whether
        slot s is isotropic. A kernel term is skipped on a block when its bound at the block's
        nearest point to its centre is below exp(cutoff_log) (cutoff_log = -inf: nothing skipped).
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
        live_g = np.zeros(wg.shape[1], dtype=np.bool_)
        live_o = np.zeros(wg.shape[1], dtype=np.bool_)
        for b in range(starts.shape[0]):
            a0, a1 = starts[b], ends[b]
            n = a1 - a0
            # bounding box of the block, for the cut-off
            xlo, xhi, ylo, yhi = px[a0], px[a0], py[a0], py[a0]
            for j in range(a0, a1):
                xlo = min(xlo, px[j])
                xhi = max(xhi, px[j])
                ylo = min(ylo, py[j])
                yhi = max(yhi, py[j])
            for j in range(n):
                ex = gx0 - px[a0 + j]
                ey = gy0 - py[a0 + j]
                d2 = ex * ex + ey * ey
                lg[j] = math.log(d2 + eps_k)
                inv = one / math.sqrt(d2 + eps_d)
                ux[j] = ex * inv
                uy[j] = ey * inv
                ha[j] = 0.0
                hb[j] = 0.0
                hc[j] = 0.0
            dgx = max(max(xlo - gx0, gx0 - xhi), 0.0)
            dgy = max(max(ylo - gy0, gy0 - yhi), 0.0)
            lbg = math.log(dgx * dgx + dgy * dgy + 1e-12)
            for k in range(K):
                xk, yk = kx[k], ky[k]
                dkx = max(max(xlo - xk, xk - xhi), 0.0)
                dky = max(max(ylo - yk, yk - yhi), 0.0)
                lbk = math.log(dkx * dkx + dky * dky + 1e-12)
                # which kernel terms are live on this block; keypoint-centred ones need ln d_k^2, every
                # live non-iso slot needs the keypoint's normal: each is computed once per block
                need_lk, need_n = False, False
                for s in range(S):
                    lg_ok = wg[k, s] != 0.0 and math.log(abs(wg[k, s])) - math.exp(hp[k, s] * lbg + cg[k, s]) > cutoff_log
                    lo_ok = wo[k, s] != 0.0 and math.log(abs(wo[k, s])) - math.exp(hp[k, s] * lbk + co[k, s]) > cutoff_log
                    live_g[s], live_o[s] = lg_ok, lo_ok
                    need_lk = need_lk or lo_ok
                    need_n = need_n or ((lg_ok or lo_ok) and not iso[s])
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
            for j in range(n):
                out[0, a0 + j] = ha[j]
                out[1, a0 + j] = hb[j]
                out[2, a0 + j] = hc[j]


class JitTables:
    """A scene's ``fastfield.SlotTables`` as the flat arrays ``_compose`` reads, per dtype (cached)."""

    def __init__(self, tab):
        self.tab = tab
        self._by_dtype: dict = {}

    def arrays(self, dtype):
        key = np.dtype(dtype).str
        if key not in self._by_dtype:
            t = self.tab
            c = lambda a: np.ascontiguousarray(a, dtype=dtype)
            wg, wo = t.wg.copy(), t.wo.copy()
            if t.goal_last and np.array_equal(t.cg[-1], t.co[-1]):
                # the goal keypoint's two kernels have the same centre (the goal) and scale (r_hat): one
                # kernel with weight wg + wo; its keypoint-centred term is then off (no normals computed)
                wg[-1] += wo[-1]
                wo[-1] = 0.0
            self._by_dtype[key] = (c(t.keypoints[:, 0]), c(t.keypoints[:, 1]), dtype(t.goal[0]), dtype(t.goal[1]),
                                   c(wg), c(wo), c(t.hp), c(t.cg), c(t.co), c(t.blend),
                                   np.arange(t.wg.shape[1]) % 3 == 0)
        return self._by_dtype[key]


def compose(tab, points, dtype=np.float64, ranges=None, cutoff: float = 0.0, block: int = 256) -> np.ndarray:
    """H components (P,3), unbounded: ``fastfield.compose_tables`` compiled (same arguments)."""
    return np.ascontiguousarray(compose_rows(tab, points, dtype, ranges, cutoff, block).T)


def compose_rows(tab, points, dtype=np.float64, ranges=None, cutoff: float = 0.0, block: int = 256) -> np.ndarray:
    """``compose`` as rows (3, P): H_xx, H_xy, H_yy (the layout ``lattice_metric`` reads)."""
    pts = np.asarray(points)
    P = len(pts)
    out = np.empty((3, P), dtype=dtype)
    if P == 0:
        return out
    if ranges is None:
        starts = np.arange(0, P, block, dtype=np.int64)
        ends = np.minimum(starts + block, P)
    else:
        starts = np.array([a for a, _ in ranges], dtype=np.int64)
        ends = np.array([b for _, b in ranges], dtype=np.int64)
    if not hasattr(tab, "_jit"):
        tab._jit = JitTables(tab)
    kx, ky, gx, gy, wg, wo, hp, cg, co, blend, iso = tab._jit.arrays(dtype)
    px = np.ascontiguousarray(pts[:, 0], dtype=dtype)
    py = np.ascontiguousarray(pts[:, 1], dtype=dtype)
    cl = math.log(cutoff) if cutoff > 0 else -1e300       # finite: the kernel is compiled with fast-math
    _compose(px, py, starts, ends, kx, ky, gx, gy, wg, wo, hp, cg, co, blend, iso, cl, out,
             dtype(1e-12), dtype(1e-18), dtype(1.0), dtype(2.0))
    return out


if AVAILABLE:
    # ------------------------------------------------------------------------------------ refinement
    @_njit
    def _cosh_sinhc(r2):
        """cosh(rho), sinh(rho)/rho, d(sinh(rho)/rho)/d(rho^2) at r2 = rho^2 (fastrefine._cosh_sinhc)."""
        if r2 < 1e-4:
            return (1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 ** 3 / 720.0,
                    1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 ** 3 / 5040.0,
                    1.0 / 6.0 + r2 / 60.0 + r2 * r2 / 1680.0)
        rs = math.sqrt(r2)
        ch = math.cosh(rs)
        sc = math.sinh(rs) / rs
        return ch, sc, (ch - sc) / (2.0 * r2)

    @_njit
    def _bilinear(h, k, m, c, tx, ty, sc0, sc1):
        """Component c of the field bilinearly at cell k (fractions tx, ty), and its x / y derivatives."""
        f00, f01, f10, f11 = h[k, c], h[k + 1, c], h[k + m, c], h[k + m + 1, c]
        tp = f01 - f00
        bt = f11 - f10
        cxy = tp + ty * (bt - tp)
        return f00 + ty * (f10 - f00) + tx * cxy, cxy * sc0, ((f10 - f00) + tx * (bt - tp)) * sc1

    @_njit
    def path_value_grad(p, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, grad):
        """``fastrefine.PathObjective.value_grad`` compiled: J(p), and dJ/dp written into grad (N,2)."""
        N = p.shape[0]
        for i in range(N):
            grad[i, 0] = 0.0
            grad[i, 1] = 0.0
        J = 0.0
        top = m - 1 - 1e-9
        for i in range(N - 1):
            sx, sy = p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1]
            dx, dy = 0.5 * sx, 0.5 * sy
            dx2, dy2 = dx * dx, dy * dy
            s2, al, be = dx2 + dy2, dx2 - dy2, 2.0 * dx * dy
            gdx, gdy = 0.0, 0.0
            for t, w0, w1 in ((0.25, 0.75, 0.25), (0.75, 0.25, 0.75)):
                qx, qy = p[i, 0] + t * sx, p[i, 1] + t * sy
                fx = min(max((qx - lo0) * sc0, 0.0), top)
                fy = min(max((qy - lo1) * sc1, 0.0), top)
                ix, iy = int(fx), int(fy)
                tx, ty = fx - ix, fy - iy
                k = iy * m + ix
                ha, hax, hay = _bilinear(h, k, m, 0, tx, ty, sc0, sc1)
                hb, hbx, hby = _bilinear(h, k, m, 1, tx, ty, sc0, sc1)
                hc, hcx, hcy = _bilinear(h, k, m, 2, tx, ty, sc0, sc1)
                mm, dl = 0.5 * (ha + hc), 0.5 * (ha - hc)
                ch, sc, dsc = _cosh_sinhc(dl * dl + hb * hb)
                e = math.exp(mm)
                mix = dl * al + hb * be
                ech, esc = e * ch, e * sc
                Q = ech * s2 + esc * mix
                fval = math.sqrt(Q + 1e-300)
                inv = 1.0 / fval
                J += fval
                dT2 = e * (sc * s2 + 2.0 * dsc * mix)
                dQ_dl = dT2 * dl + esc * al
                d0 = (Q + dQ_dl) * 0.25 * inv
                d2 = (Q - dQ_dl) * 0.25 * inv
                d1 = 2.0 * (dT2 * hb + esc * be) * 0.25 * inv
                gqx = d0 * hax + d1 * hbx + d2 * hcx
                gqy = d0 * hay + d1 * hby + d2 * hcy
                grad[i, 0] += w0 * gqx
                grad[i, 1] += w0 * gqy
                grad[i + 1, 0] += w1 * gqx
                grad[i + 1, 1] += w1 * gqy
                gxx, gyy, gxy = (ech + esc * dl) * inv, (ech - esc * dl) * inv, esc * hb * inv
                gdx += gxx * dx + gxy * dy
                gdy += gxy * dx + gyy * dy
            gsx = 0.5 * gdx + 2.0 * spring * sx
            gsy = 0.5 * gdy + 2.0 * spring * sy
            grad[i, 0] -= gsx
            grad[i, 1] -= gsy
            grad[i + 1, 0] += gsx
            grad[i + 1, 1] += gsy
            J += spring * (sx * sx + sy * sy)
        for d in range(cx.shape[0]):
            for i in range(2 * N - 1):
                if i < N:
                    qx, qy = p[i, 0], p[i, 1]
                else:
                    qx, qy = 0.5 * (p[i - N, 0] + p[i - N + 1, 0]), 0.5 * (p[i - N, 1] + p[i - N + 1, 1])
                vx, vy = qx - cx[d], qy - cy[d]
                dist = math.sqrt(vx * vx + vy * vy + 1e-18)
                viol = rad[d] - dist
                if viol > 0.0:
                    J += penalty * viol * viol
                    f = -2.0 * penalty * viol / dist
                    if i < N:
                        grad[i, 0] += f * vx
                        grad[i, 1] += f * vy
                    else:
                        j = i - N
                        grad[j, 0] += 0.5 * f * vx
                        grad[j, 1] += 0.5 * f * vy
                        grad[j + 1, 0] += 0.5 * f * vx
                        grad[j + 1, 1] += 0.5 * f * vy
        return J

    @_njit
    def _chain_solve(v, out):
        """out = L^-1 v per column, L = tridiag(-1, 2, -1) (N x N), v (N,2): the Thomas algorithm."""
        N = v.shape[0]
        cp = np.empty(N)
        for col in range(2):
            b = 2.0
            cp[0] = -1.0 / b
            out[0, col] = v[0, col] / b
            for i in range(1, N):
                b = 2.0 + cp[i - 1]
                cp[i] = -1.0 / b
                out[i, col] = (v[i, col] + out[i - 1, col]) / b
            for i in range(N - 2, -1, -1):
                out[i, col] -= cp[i] * out[i + 1, col]

    @_njit
    def _objective(x, a, b, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, p, gfull, g):
        N = p.shape[0]
        p[0, 0], p[0, 1] = a[0], a[1]
        p[N - 1, 0], p[N - 1, 1] = b[0], b[1]
        for i in range(N - 2):
            p[i + 1, 0] = x[2 * i]
            p[i + 1, 1] = x[2 * i + 1]
        J = path_value_grad(p, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, gfull)
        for i in range(N - 2):
            g[2 * i] = gfull[i + 1, 0]
            g[2 * i + 1] = gfull[i + 1, 1]
        return J

    @_njit
    def refine_lbfgs(x0, a, b, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, max_iter, memory,
                     gtol, ftol):
        """``fastrefine.lbfgs`` with the chain-Laplacian preconditioner, on ``_objective``, compiled.

        Returns (x, f, evaluations); the same iteration as the numpy version (two-loop recursion,
        H0 = gamma L^-1, Armijo backtracking from the unit step by 0.3, restart on a non-descent step).
        """
        n = x0.shape[0]
        N = n // 2 + 2
        max_eval = int(max_iter * 1.25) + 1
        p = np.empty((N, 2))
        gfull = np.empty((N, 2))
        x = x0.copy()
        g = np.empty(n)
        f = _objective(x, a, b, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, p, gfull, g)
        nfev = 1
        S = np.zeros((memory, n))
        Y = np.zeros((memory, n))
        R = np.zeros(memory)
        alpha = np.zeros(memory)
        cnt = 0                                      # stored pairs, oldest first in rows 0..cnt-1
        q = np.empty(n)
        tmp = np.empty((n // 2, 2))
        xn = np.empty(n)
        gn = np.empty(n)
        for it in range(max_iter):
            gmax = 0.0
            for i in range(n):
                gmax = max(gmax, abs(g[i]))
            if not math.isfinite(f) or gmax <= gtol:
                break
            q[:] = g
            for j in range(cnt - 1, -1, -1):
                a_ = R[j] * np.dot(S[j], q)
                alpha[j] = a_
                q -= a_ * Y[j]
            _chain_solve(q.reshape(n // 2, 2), tmp)
            q[:] = tmp.reshape(n)
            if cnt > 0:
                _chain_solve(Y[cnt - 1].reshape(n // 2, 2), tmp)
                q *= np.dot(S[cnt - 1], Y[cnt - 1]) / np.dot(Y[cnt - 1], tmp.reshape(n))
            else:
                q *= min(1.0, 1.0 / np.sum(np.abs(q)))
            for j in range(cnt):
                q += S[j] * (alpha[j] - R[j] * np.dot(Y[j], q))
            d = -q
            gd = np.dot(g, d)
            if not gd < 0:
                cnt = 0
                d = -g * min(1.0, 1.0 / np.sum(np.abs(g)))
                gd = np.dot(g, d)
            t = 1.0
            while True:
                for i in range(n):
                    xn[i] = x[i] + t * d[i]
                fn = _objective(xn, a, b, h, lo0, lo1, sc0, sc1, m, cx, cy, rad, spring, penalty, p, gfull, gn)
                nfev += 1
                if (math.isfinite(fn) and fn <= f + 1e-4 * t * gd) or nfev >= max_eval:
                    break
                t *= 0.3
            if not (math.isfinite(fn) and fn <= f):
                break
            sy = 0.0
            for i in range(n):
                sy += (xn[i] - x[i]) * (gn[i] - g[i])
            if sy > 1e-12:
                if cnt == memory:
                    for j in range(memory - 1):
                        S[j] = S[j + 1]
                        Y[j] = Y[j + 1]
                        R[j] = R[j + 1]
                    cnt -= 1
                for i in range(n):
                    S[cnt, i] = xn[i] - x[i]
                    Y[cnt, i] = gn[i] - g[i]
                R[cnt] = 1.0 / sy
                cnt += 1
            done = abs(f - fn) <= ftol * max(1.0, abs(f))
            x[:] = xn
            g[:] = gn
            f = fn
            if done or nfev >= max_eval:
                break
        return x, f, nfev


if AVAILABLE:
    # ------------------------------------------------------------------------------------ lattice and graph
    @_njit_fast
    def lattice_metric(hc, perm, h_max, h_out, gxx, gxy, gyy):
        """Bound (``lie.bound_sym``) the unbounded H rows hc (3, P), tile order, into h_out[perm] (float64) and
        write G = expsym(H) there: the lattice part of ``planner._prepare``.

        tanh, cosh and sinh are taken through ``fexp`` (exp(m ± r)); below 1e-6 the series of
        ``bound_sym_np`` / ``expsym_np`` are used. Branch-free in the first loop (both forms, then a
        select) so that it vectorises; the scatter to row-major order is a second loop."""
        P = perm.shape[0]
        tmp = np.empty((6, P))
        inv2 = 1.0 / (h_max * h_max)
        for i in range(P):
            a, b, c = np.float64(hc[0, i]), np.float64(hc[1, i]), np.float64(hc[2, i])
            n2 = (a * a + 2.0 * b * b + c * c) * inv2
            x = math.sqrt(max(n2, 1e-300))
            e2 = fexp(-2.0 * x)
            f_big = (1.0 - e2) / ((1.0 + e2) * x)
            f_small = 1.0 - n2 / 3.0 + 2.0 * n2 * n2 / 15.0
            f = f_small if n2 < 1e-6 else f_big
            a *= f
            b *= f
            c *= f
            mm, d = 0.5 * (a + c), 0.5 * (a - c)
            r2 = d * d + b * b
            r = math.sqrt(max(r2, 1e-300))
            ep, em = fexp(mm + r), fexp(mm - r)
            e = fexp(mm)
            small = r2 < 1e-6
            ech = e * (1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 * r2 * r2 / 720.0) if small else 0.5 * (ep + em)
            esc = e * (1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 * r2 * r2 / 5040.0) if small else (ep - em) / (2.0 * r)
            tmp[0, i] = a
            tmp[1, i] = b
            tmp[2, i] = c
            tmp[3, i] = ech + esc * d
            tmp[4, i] = esc * b
            tmp[5, i] = ech - esc * d
        for i in range(P):
            j = perm[i]
            h_out[j, 0] = tmp[0, i]
            h_out[j, 1] = tmp[1, i]
            h_out[j, 2] = tmp[2, i]
            gxx[j] = tmp[3, i]
            gxy[j] = tmp[4, i]
            gyy[j] = tmp[5, i]

    @_njit
    def guard_mask(n, xmin, ymin, hx, hy, max_edge, dj, di, mirror, positive, discs, margin):
        """``planner._guarded`` compiled: (n*n, D) True where the edge's exact segment-to-disc clearance
        is <= margin, both directions of each undirected edge (tested once, from its positive end)."""
        D = dj.shape[0]
        bad = np.zeros((n * n, D), dtype=np.bool_)
        for q in range(discs.shape[0]):
            x, y, r = discs[q, 0], discs[q, 1], discs[q, 2]
            reach = r + max_edge + margin
            j0 = max(0, int(math.floor((x - reach - xmin) / hx)))
            j1 = min(n - 1, int(math.ceil((x + reach - xmin) / hx)))
            i0 = max(0, int(math.floor((y - reach - ymin) / hy)))
            i1 = min(n - 1, int(math.ceil((y + reach - ymin) / hy)))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    ax, ay = xmin + j * hx, ymin + i * hy
                    for k in positive:
                        ti, tj = i + di[k], j + dj[k]
                        if ti < 0 or ti >= n or tj < 0 or tj >= n:
                            continue
                        ex, ey = dj[k] * hx, di[k] * hy
                        t = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
                        t = min(max(t, 0.0), 1.0)
                        px, py = x - (ax + t * ex), y - (ay + t * ey)
                        if math.sqrt(px * px + py * py) - r <= margin:
                            bad[i * n + j, k] = True
                            bad[ti * n + tj, mirror[k]] = True
        return bad

    @_njit
    def edge_costs(gxx, gxy, gyy, m, n, hx, hy, dj, di, mirror, positive, bad):
        """Dense (n*n, D) edge costs of the guarded search graph, +inf where the offset leaves the grid or
        the guard removed the edge: Simpson's rule per edge, (f(a) + f(b) + 4 f(mid)) / 6,
        f = sqrt(delta^T G delta), G on the half lattice (nodes at even indices); each undirected edge is
        computed once, from its positive end, and written for both directions (``planner._edge_costs``
        + the guard's mask)."""
        D = dj.shape[0]
        cost = np.full((n * n, D), np.inf)
        fn = np.empty(n * n)
        for k in positive:
            dx, dy = dj[k] * hx, di[k] * hy
            cxx, cxy, cyy = dx * dx, 2.0 * dx * dy, dy * dy
            for i in range(n):
                for j in range(n):
                    a = 2 * i * m + 2 * j
                    fn[i * n + j] = math.sqrt(gxx[a] * cxx + gxy[a] * cxy + gyy[a] * cyy)
            back = mirror[k]
            for i in range(max(0, -di[k]), n - max(0, di[k])):
                for j in range(max(0, -dj[k]), n - max(0, dj[k])):
                    node, t = i * n + j, (i + di[k]) * n + j + dj[k]
                    if bad[node, k]:
                        continue
                    mid = (2 * i + di[k]) * m + 2 * j + dj[k]
                    fm = math.sqrt(gxx[mid] * cxx + gxy[mid] * cxy + gyy[mid] * cyy)
                    c = ((fn[node] + fn[t]) + 4.0 * fm) / 6.0
                    cost[node, k] = c
                    cost[t, back] = c
        return cost

    @_njit
    def dense_to_csr(cost, n, dj, di):
        """CSR (indptr, indices, data) of a dense ``edge_costs`` array: finite entries in (node, offset) order."""
        D = dj.shape[0]
        indptr = np.zeros(n * n + 1, dtype=np.int32)
        indices = np.empty(n * n * D, dtype=np.int32)
        data = np.empty(n * n * D)
        e = 0
        for i in range(n):
            for j in range(n):
                node = i * n + j
                for k in range(D):
                    c = cost[node, k]
                    if c < np.inf:
                        data[e] = c
                        indices[e] = (i + di[k]) * n + j + dj[k]
                        e += 1
                indptr[node + 1] = e
        return indptr, indices[:e].copy(), data[:e].copy()

    @_njit
    def dijkstra_grid(cost, n, dj, di, source):
        """Single-source shortest paths on the dense grid graph of ``edge_costs`` (neighbour of node u by
        offset k: u + di[k] n + dj[k], present when cost[u, k] is finite): (dist, pred) like
        scipy.sparse.csgraph.dijkstra(..., return_predecessors=True) on its CSR form (unreached: dist inf,
        pred -9999). Indexed binary heap with decrease-key: every node is in the heap at most once, so
        there are at most N pops (a lazy-deletion heap pops once per successful relaxation, ~4x more)."""
        N, D = cost.shape
        step = np.empty(D, dtype=np.int64)
        for k in range(D):
            step[k] = di[k] * n + dj[k]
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
                size = _sift_down(heap, pos, dist, size)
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
                            size = _sift_up(heap, pos, dist, v, nd, size)
        return dist, pred

    @_njit
    def _sift_down(heap, pos, dist, size):
        """Move heap[size] (the last item) to the root and sift it down; returns the heap size."""
        v = heap[size]
        dv = dist[v]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and dist[heap[c + 1]] < dist[heap[c]]:
                c += 1
            if dist[heap[c]] < dv:
                heap[i] = heap[c]
                pos[heap[i]] = i
                i = c
            else:
                break
        heap[i] = v
        pos[v] = i
        return size

    @_njit
    def _sift_up(heap, pos, dist, v, nd, size):
        """Push v (pos -1) or decrease its key to nd (dist[v] already nd); returns the heap size."""
        i = pos[v]
        if i < 0:
            i = size
            size += 1
        while i > 0:
            par = (i - 1) // 2
            if dist[heap[par]] > nd:
                heap[i] = heap[par]
                pos[heap[i]] = i
                i = par
            else:
                break
        heap[i] = v
        pos[v] = i
        return size

    @_njit
    def chain(pred, s, t):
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


if AVAILABLE:
    # ------------------------------------------------------------------------------------ exact path cost
    @_njit
    def path_samples(path, step):
        """Midpoint samples of a polyline, sub-steps <= step per segment: points q (Q,2), steps d (Q,2)
        (``planner._exact_cost``'s sampling: k = max(ceil(|seg| / step), 1), q at (t + 1/2) / k)."""
        S = path.shape[0] - 1
        ks = np.empty(S, dtype=np.int64)
        total = 0
        for i in range(S):
            sx, sy = path[i + 1, 0] - path[i, 0], path[i + 1, 1] - path[i, 1]
            ks[i] = max(int(math.ceil(math.sqrt(sx * sx + sy * sy) / step)), 1)
            total += ks[i]
        q = np.empty((total, 2))
        d = np.empty((total, 2))
        e = 0
        for i in range(S):
            sx, sy = path[i + 1, 0] - path[i, 0], path[i + 1, 1] - path[i, 1]
            k = ks[i]
            for t in range(k):
                f = (t + 0.5) / k
                q[e, 0] = path[i, 0] + f * sx
                q[e, 1] = path[i, 1] + f * sy
                d[e, 0] = sx / k
                d[e, 1] = sy / k
                e += 1
        return q, d

    @_njit
    def metric_length(h, d, h_max):
        """sum_q sqrt(d_q^T expsym(bound_sym(H_q)) d_q) for unbounded H rows h (3, Q), float64, with
        libm's tanh / cosh / sinh / exp (``bound_sym_np`` and ``expsym_np`` term by term)."""
        total = 0.0
        inv2 = 1.0 / (h_max * h_max)
        for i in range(d.shape[0]):
            a, b, c = h[0, i], h[1, i], h[2, i]
            n2 = (a * a + 2.0 * b * b + c * c) * inv2
            if n2 < 1e-6:
                f = 1.0 - n2 / 3.0 + 2.0 * n2 * n2 / 15.0
            else:
                x = math.sqrt(n2)
                f = math.tanh(x) / x
            a *= f
            b *= f
            c *= f
            mm, dl = 0.5 * (a + c), 0.5 * (a - c)
            r2 = dl * dl + b * b
            if r2 < 1e-6:
                ch = 1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 * r2 * r2 / 720.0
                sc = 1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 * r2 * r2 / 5040.0
            else:
                r = math.sqrt(r2)
                ch = math.cosh(r)
                sc = math.sinh(r) / r
            e = math.exp(mm)
            gxx, gxy, gyy = e * ch + e * sc * dl, e * sc * b, e * ch - e * sc * dl
            dx, dy = d[i, 0], d[i, 1]
            total += math.sqrt(gxx * dx * dx + 2.0 * gxy * dx * dy + gyy * dy * dy + 1e-300)
        return total

    # ------------------------------------------------------------------------------------ grid entry
    @_njit
    def entry_node(px, py, xmin, ymin, hx, hy, n, radius, discs, margin, guard):
        """The grid node a point joins (``planner._entry_node``): the nearest node within ``radius``
        (box) whose straight segment from the point has exact clearance > margin to every disc (when
        ``guard``); -1 if none."""
        j0 = max(0, int(math.floor((px - radius - xmin) / hx)))
        j1 = min(n - 1, int(math.ceil((px + radius - xmin) / hx)))
        i0 = max(0, int(math.floor((py - radius - ymin) / hy)))
        i1 = min(n - 1, int(math.ceil((py + radius - ymin) / hy)))
        best, best_d = -1, np.inf
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                nx, ny = xmin + j * hx, ymin + i * hy
                dist = math.hypot(nx - px, ny - py)
                if dist >= best_d:
                    continue
                ok = True
                if guard:
                    ex, ey = nx - px, ny - py
                    den = ex * ex + ey * ey
                    for q in range(discs.shape[0]):
                        cx, cy, r = discs[q, 0], discs[q, 1], discs[q, 2]
                        t = ((cx - px) * ex + (cy - py) * ey) / den if den > 0 else 0.0
                        t = min(max(t, 0.0), 1.0)
                        if math.hypot(cx - (px + t * ex), cy - (py + t * ey)) - r <= margin:
                            ok = False
                            break
                if ok:
                    best, best_d = i * n + j, dist
        return best


if AVAILABLE:
    # ------------------------------------------------------------------------------------ Encoder + Router
    @_njit
    def _dense(x, w, b, silu):
        """x @ w.T + b, then SiLU when ``silu``."""
        y = x @ w.T
        for i in range(y.shape[0]):
            for j in range(y.shape[1]):
                v = y[i, j] + b[j]
                y[i, j] = v / (1.0 + math.exp(-v)) if silu else v
        return y

    @_njit
    def _softplus(x):
        return x if x > 20.0 else math.log1p(math.exp(x))

    @_njit
    def _sigmoid(x):
        return 1.0 / (1.0 + math.exp(-x))

    @_njit
    def scene_tables(obs, goal, r1w, r1b, r2w, r2b, m1w, m1b, m2w, m2b, m3w, m3b, b1w, b1b, b2w, b2b, hw, hb,
                     dir_mask, eps, frame_heads):
        """Encoder + Router + the Composer's per-(keypoint, slot) tables of ``fastfield.SlotTables``, in one
        compiled call, for the stock MetricNet layout (frame head 7-h-4, MLP 7-h-h-e, body e-h-h, the 11
        heads stacked in ``hw`` in Router.HEADS order, dense gating). Returns (wg, wo, hp, cg, co, blend)
        of SlotTables (obstacles first, the goal keypoint last)."""
        n = obs.shape[0]
        K, S = n + 1, dir_mask.shape[0]
        f = np.zeros((K, 7))
        for i in range(n):
            f[i, 0], f[i, 1], f[i, 2] = obs[i, 0], obs[i, 1], obs[i, 2]
            f[i, 3], f[i, 4], f[i, 5] = goal[0] - obs[i, 0], goal[1] - obs[i, 1], 1.0
        f[n, 0], f[n, 1], f[n, 6] = goal[0], goal[1], 1.0
        raw = _dense(_dense(f, r1w, r1b, True), r2w, r2b, False)
        tf = np.empty((K, 7))
        for i in range(K):
            tx, ty = 0.5 * math.tanh(raw[i, 0]), 0.5 * math.tanh(raw[i, 1])
            sc = math.exp(math.log(2.0) * math.tanh(raw[i, 2]))
            th = math.pi * math.tanh(raw[i, 3])
            c, si = math.cos(th), math.sin(th)
            tf[i, 0] = sc * (c * f[i, 0] - si * f[i, 1]) + tx
            tf[i, 1] = sc * (si * f[i, 0] + c * f[i, 1]) + ty
            tf[i, 2] = sc * f[i, 2]
            tf[i, 3] = sc * (c * f[i, 3] - si * f[i, 4])
            tf[i, 4] = sc * (si * f[i, 3] + c * f[i, 4])
            tf[i, 5], tf[i, 6] = f[i, 5], f[i, 6]
        e = _dense(_dense(_dense(tf, m1w, m1b, True), m2w, m2b, True), m3w, m3b, False)
        h = _dense(_dense(e, b1w, b1b, True), b2w, b2b, True)
        out = _dense(h, hw, hb, False)                    # (K, 126): the heads side by side
        wg, wo = np.empty((K, S)), np.empty((K, S))
        hp, cg, co = np.empty((K, S)), np.empty((K, S)), np.empty((K, S))
        blend = np.empty((K, 12, 4))
        wdir = np.empty(3)
        for k in range(K):
            r = 0
            for s in range(S):
                amp = _softplus(out[k, s]) + eps
                decay = _softplus(out[k, S + s]) + eps
                rng = _softplus(out[k, 2 * S + s]) + eps
                gate = _sigmoid(out[k, 3 * S + s])
                sign = math.tanh(out[k, 4 * S + s])
                mx = -np.inf
                for d in range(3):
                    if dir_mask[s, d]:
                        mx = max(mx, out[k, 5 * S + 3 * s + d])
                tot = 0.0
                for d in range(3):
                    wdir[d] = math.exp(out[k, 5 * S + 3 * s + d] - mx) if dir_mask[s, d] else 0.0
                    tot += wdir[d]
                for d in range(3):
                    wdir[d] /= tot
                a0, a1 = out[k, 8 * S + 2 * s], out[k, 8 * S + 2 * s + 1]
                mk = max(a0, a1)
                e0, e1 = math.exp(a0 - mk), math.exp(a1 - mk)
                wk0, wk1 = e0 / (e0 + e1), e1 / (e0 + e1)
                p = _sigmoid(out[k, 10 * S + s]) * 4.5 + 0.5
                sigma = _sigmoid(out[k, 11 * S + s]) * 9.9 + 0.1
                dtheta = math.tanh(out[k, 12 * S + s]) * (math.pi / 6) if frame_heads else 0.0
                ds = math.exp(math.tanh(out[k, 13 * S + s]) * math.log(2.0)) if frame_heads else 1.0
                coef = gate * amp * sign
                wg[k, s], wo[k, s] = coef * wk0, coef * wk1
                hp[k, s] = 0.5 * p
                lrate = math.log(sigma * decay)
                r_goal = rng * ds
                r_obs = r_goal if k == n else obs[k, 2] * ds
                cg[k, s] = lrate - hp[k, s] * math.log(r_goal * r_goal)
                co[k, s] = lrate - hp[k, s] * math.log(r_obs * r_obs)
                if s % 3 != 0:
                    th = dtheta + (math.pi / 4 if s % 3 == 2 else 0.0)
                    c, si = math.cos(th), math.sin(th)
                    w0, w1, w2 = wdir[0], wdir[1], wdir[2]
                    blend[k, r, 0], blend[k, r, 1] = w0 * c, -w0 * si
                    blend[k, r, 2], blend[k, r, 3] = w1 * c - w2 * si, -w1 * si - w2 * c
                    blend[k, 6 + r, 0], blend[k, 6 + r, 1] = w0 * si, w0 * c
                    blend[k, 6 + r, 2], blend[k, 6 + r, 3] = w1 * si + w2 * c, w1 * c - w2 * si
                    r += 1
        return wg, wo, hp, cg, co, blend


class CompiledTables:
    """A scene's Composer tables from ``scene_tables`` (what ``fastfield.SlotTables`` + ``JitTables``
    hold), for the compiled Composer: ``arrays(dtype)`` as ``JitTables.arrays``."""

    def __init__(self, wg, wo, hp, cg, co, blend, keypoints, goal):
        self.wg, self.wo, self.hp, self.cg, self.co, self.blend = wg, wo, hp, cg, co, blend
        self.keypoints, self.goal = keypoints, goal
        self.K = len(keypoints)
        self.goal_last = True
        self.tab, self._jit = self, self
        self._by_dtype: dict = {}

    arrays = JitTables.arrays


class CompiledParams:
    """``fastfield.NumpyParams`` followed by ``SlotTables`` as one compiled call (``scene_tables``), for a
    stock MetricNet with dense gating; ``usable`` says whether the model has that layout."""

    def __init__(self, npp):
        self.usable = False
        try:
            (r1w, r1b), s1, (r2w, r2b) = npp.ref
            (m1w, m1b), s2, (m2w, m2b), s3, (m3w, m3b) = npp.mlp
            (b1w, b1b), s4, (b2w, b2b), s5 = npp.body
        except (TypeError, ValueError):
            return
        if (s1, s2, s3, s4, s5) != ("silu",) * 5 or npp.cfg.gating != "dense" or npp.cfg.n_slots != 9:
            return
        vec = lambda b, w: np.ascontiguousarray(np.broadcast_to(b, w.shape[:1]), dtype=np.float64)
        mat = lambda w: np.ascontiguousarray(w, dtype=np.float64)
        self.args = (mat(r1w), vec(r1b, r1w), mat(r2w), vec(r2b, r2w), mat(m1w), vec(m1b, m1w), mat(m2w),
                     vec(m2b, m2w), mat(m3w), vec(m3b, m3w), mat(b1w), vec(b1b, b1w), mat(b2w), vec(b2b, b2w),
                     mat(npp.head_w), np.ascontiguousarray(npp.head_b, dtype=np.float64),
                     np.ascontiguousarray(npp.dir_mask, dtype=np.bool_), float(npp.cfg.eps),
                     bool(npp.cfg.frame_heads))
        self.usable = True

    def __call__(self, obstacles, goal) -> CompiledTables:
        obs = np.ascontiguousarray(obstacles, dtype=np.float64).reshape(-1, 3)
        g = np.ascontiguousarray(goal, dtype=np.float64).reshape(2)
        wg, wo, hp, cg, co, blend = scene_tables(obs, g, *self.args)
        return CompiledTables(wg, wo, hp, cg, co, blend, np.concatenate([obs[:, :2], g[None]], 0), g)
