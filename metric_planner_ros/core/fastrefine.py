"""Continuous refinement of a grid geodesic in numpy with an analytic gradient (no autograd).

The objective is the one the planner has always minimised (see ``MetricPlanner._refine``):

    J(p) = sum_segments sum_{t in 1/4, 3/4} sqrt(d^T G(q_t) d)      (polyline_cost, samples=2, d = seg/2)
         + 1e-3 * sum |seg|^2                                        (a weak spring: even spacing)
         + 1e3 * sum relu(R - |q - c|)^2                              (points and segment midpoints
                                                                       kept outside the grown discs)

with G = expsym(H) and H bilinearly interpolated on the field lattice. The gradient is written
out by hand (chain rule through bilinear interpolation and the closed-form exponential), which
test/core/test_fastrefine.py checks against finite differences and against torch autograd. It
runs in plain numpy on arrays of ~100 rows, so one evaluation costs tens of microseconds instead
of the milliseconds of a torch autograd graph; a small numpy L-BFGS does the minimisation.
"""
from __future__ import annotations

import numpy as np

from . import jit

SPRING = 1e-3
PENALTY = 1e3
TS = (0.25, 0.75)          # sample positions per segment (composite midpoint rule, 2 samples)


class PathObjective:
    """J and dJ/dp for polylines whose interior points move; endpoints fixed."""

    def __init__(self, h_field: np.ndarray, bounds, m: int, a: np.ndarray, b: np.ndarray,
                 centres: np.ndarray, radii: np.ndarray):
        self.bounds, self.m = tuple(float(v) for v in bounds), m
        xmin, xmax, ymin, ymax = self.bounds
        self.lo = np.array([xmin, ymin])
        self.scale = np.array([(m - 1) / (xmax - xmin), (m - 1) / (ymax - ymin)])
        self.h = np.ascontiguousarray(h_field, dtype=np.float64).reshape(m * m, 3)
        self.a, self.b = np.asarray(a, float).reshape(1, 2), np.asarray(b, float).reshape(1, 2)
        self.c = np.asarray(centres, float).reshape(-1, 2)
        self.r = np.asarray(radii, float).reshape(-1)
        self.nfev = 0

    def field(self, q: np.ndarray):
        """H (Q,3) at q (Q,2), bilinear as planner._Lattice.interpolate, and dH/dqx, dH/dqy."""
        f = (q - self.lo) * self.scale
        np.clip(f, 0.0, self.m - 1 - 1e-9, out=f)
        ij = f.astype(np.intp)                    # floor: f >= 0
        t = f - ij
        k = ij[:, 1] * self.m + ij[:, 0]
        h = self.h
        f00, f01, f10, f11 = h[k], h[k + 1], h[k + self.m], h[k + self.m + 1]
        tx, ty = t[:, 0:1], t[:, 1:2]
        top = f01 - f00
        bot = f11 - f10
        cx_y = top + ty * (bot - top)             # dH/dtx
        left = f00 + ty * (f10 - f00)
        hval = left + tx * cx_y
        dhy = (f10 - f00) + tx * (bot - top)      # dH/dty
        cx_y *= self.scale[0]
        dhy *= self.scale[1]
        return hval, cx_y, dhy

    def __call__(self, x: np.ndarray):
        p = np.concatenate([self.a, x.reshape(-1, 2), self.b])
        f, g = self.value_grad(p)
        return f, g[1:-1].ravel()

    def value_grad(self, p: np.ndarray):
        """J(p) and dJ/dp (N,2) for the whole polyline p (N,2)."""
        self.nfev += 1
        seg = p[1:] - p[:-1]
        S = len(seg)
        q = (p[:-1][None] + _TS[:, None, None] * seg[None]).reshape(2 * S, 2)   # t=1/4 rows, then t=3/4
        hval, dhx, dhy = self.field(q)
        ha, hb, hc = hval.T
        mm = 0.5 * (ha + hc)
        dl = 0.5 * (ha - hc)
        r2 = dl * dl + hb * hb
        ch, sc, dsc = _cosh_sinhc(r2)
        e = np.exp(mm)
        d = 0.5 * seg                                     # sub-step, the same for both samples
        dx, dy = d[:, 0], d[:, 1]
        dx2, dy2 = dx * dx, dy * dy
        s2 = np.concatenate([dx2 + dy2] * 2)
        al = np.concatenate([dx2 - dy2] * 2)
        be = np.concatenate([2.0 * dx * dy] * 2)
        mix = dl * al + hb * be
        ech = e * ch
        esc = e * sc
        Q = ech * s2 + esc * mix
        fval = np.sqrt(Q + 1e-300)
        inv = 1.0 / fval
        # dQ/dH components, then df/dq = dQ/dq / (2 f)
        dT2 = e * (sc * s2 + 2.0 * dsc * mix)
        dQ_dl = dT2 * dl + esc * al
        dq = np.empty((2 * S, 3))
        dq[:, 0] = Q + dQ_dl
        dq[:, 2] = Q - dQ_dl
        dq[:, 1] = 2.0 * (dT2 * hb + esc * be)
        dq *= (0.25 * inv)[:, None]
        gq = np.empty((2 * S, 2))
        gq[:, 0] = np.einsum("qc,qc->q", dq, dhx)
        gq[:, 1] = np.einsum("qc,qc->q", dq, dhy)
        # df/dd = G d / f, summed over the two samples of a segment
        gxx, gyy, gxy = (ech + esc * dl) * inv, (ech - esc * dl) * inv, esc * hb * inv
        gd = np.empty((S, 2))
        gd[:, 0] = (gxx[:S] + gxx[S:]) * dx + (gxy[:S] + gxy[S:]) * dy
        gd[:, 1] = (gxy[:S] + gxy[S:]) * dx + (gyy[:S] + gyy[S:]) * dy
        grad = np.zeros_like(p)
        # q = (1 - t) p_i + t p_{i+1},  d = (p_{i+1} - p_i) / 2; plus the spring 1e-3 |seg|^2
        g_seg = 0.5 * gd + (2.0 * SPRING) * seg
        g0, g1 = gq[:S], gq[S:]
        grad[:-1] += 0.75 * g0 + 0.25 * g1 - g_seg
        grad[1:] += 0.25 * g0 + 0.75 * g1 + g_seg
        J = float(fval.sum()) + SPRING * float(np.einsum("ij,ij->", seg, seg))
        if len(self.c):                           # disc penalty at points and segment midpoints
            qq = np.concatenate([p, 0.5 * (p[1:] + p[:-1])])
            v = qq[:, None, :] - self.c[None]
            dist = np.sqrt(np.einsum("qkj,qkj->qk", v, v) + 1e-18)
            viol = self.r[None] - dist
            if (viol > 0).any():
                viol = np.maximum(viol, 0.0)
                J += PENALTY * float(np.einsum("ij,ij->", viol, viol))
                gpen = np.einsum("qk,qkj->qj", -2.0 * PENALTY * viol / dist, v)
                n = len(p)
                grad += gpen[:n]
                grad[:-1] += 0.5 * gpen[n:]
                grad[1:] += 0.5 * gpen[n:]
        return J, grad


_TS = np.array(TS)


def _cosh_sinhc(r2: np.ndarray):
    """cosh(rho), sinh(rho)/rho and d(sinh(rho)/rho)/d(rho^2) as functions of r2 = rho^2 (series near 0)."""
    small = r2 < 1e-4
    if not small.any():
        rs = np.sqrt(r2)
        ch = np.cosh(rs)
        sc = np.sinh(rs) / rs
        return ch, sc, (ch - sc) / (2.0 * r2)
    safe = np.where(small, 1.0, r2)
    rs = np.sqrt(safe)
    ch = np.where(small, 1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 ** 3 / 720.0, np.cosh(rs))
    sc = np.where(small, 1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 ** 3 / 5040.0, np.sinh(rs) / rs)
    dsc = np.where(small, 1.0 / 6.0 + r2 / 60.0 + r2 * r2 / 1680.0, (ch - sc) / (2.0 * safe))
    return ch, sc, dsc


def lbfgs(fg, x0: np.ndarray, max_iter: int, memory: int = 10, gtol: float = 1e-7, ftol: float = 1e-9,
          max_eval: int | None = None, precond=None):
    """Minimise with L-BFGS (two-loop recursion, Armijo backtracking from the unit step), numpy only.

    Returns (x, f, evaluations). Plain numpy on purpose: no BLAS/LAPACK calls whose thread pools can
    stall on a busy machine. The first step is scaled like torch.optim.LBFGS (min(1, 1/|g|_1)).
    """
    max_eval = max_eval or int(max_iter * 1.25) + 1
    x = np.array(x0, dtype=np.float64)
    f, g = fg(x)
    nfev = 1
    S: list = []
    Y: list = []
    R: list = []
    for it in range(max_iter):
        if not np.isfinite(f) or np.max(np.abs(g)) <= gtol:
            break
        q = g.copy()
        alphas = []
        for s_, y_, r_ in zip(reversed(S), reversed(Y), reversed(R)):
            a_ = r_ * float(s_ @ q)
            alphas.append(a_)
            q -= a_ * y_
        if precond is not None:              # H0 = gamma * M^-1 (M^-1 y for the scaling)
            if S:
                my = precond(Y[-1])
                q = precond(q) * (float(S[-1] @ Y[-1]) / float(Y[-1] @ my))
            else:
                q = precond(q)
                q *= min(1.0, 1.0 / float(np.abs(q).sum()))
        elif S:
            q *= float(S[-1] @ Y[-1]) / float(Y[-1] @ Y[-1])
        else:
            q *= min(1.0, 1.0 / float(np.abs(g).sum()))
        for s_, y_, r_, a_ in zip(S, Y, R, reversed(alphas)):
            q += s_ * (a_ - r_ * float(y_ @ q))
        d = -q
        gd = float(g @ d)
        if not gd < 0:                           # not a descent direction: restart from steepest descent
            S.clear(), Y.clear(), R.clear()
            d = -g * min(1.0, 1.0 / float(np.abs(g).sum()))
            gd = float(g @ d)
        t = 1.0
        while True:
            xn = x + t * d
            fn, gn = fg(xn)
            nfev += 1
            if (np.isfinite(fn) and fn <= f + 1e-4 * t * gd) or nfev >= max_eval:
                break
            t *= 0.3
        if not (np.isfinite(fn) and fn <= f):
            break
        s_, y_ = xn - x, gn - g
        sy = float(s_ @ y_)
        if sy > 1e-12:
            S.append(s_), Y.append(y_), R.append(1.0 / sy)
            if len(S) > memory:
                S.pop(0), Y.pop(0), R.pop(0)
        done = abs(f - fn) <= ftol * max(1.0, abs(f))
        x, f, g = xn, fn, gn
        if done or nfev >= max_eval:
            break
    return x, f, nfev


def refine_path(obj: PathObjective, init: np.ndarray, iters: int, backend: str = "auto") -> np.ndarray | None:
    """Minimise J over the interior points of ``init`` (N,2) with L-BFGS; None if it failed.

    ``backend``: "jit" the compiled objective and L-BFGS of ``core.jit`` (the same iteration),
    "numpy" the code in this module, "auto" the compiled one when numba is available.
    """
    if backend not in ("auto", "jit", "numpy"):
        raise ValueError(f"backend must be 'auto', 'jit' or 'numpy', got {backend!r}")
    x0 = np.ascontiguousarray(init[1:-1], dtype=np.float64).ravel()
    if x0.size == 0:
        return init.copy()
    N = len(init) - 2
    if backend == "jit" or (backend == "auto" and jit.AVAILABLE):
        if not jit.AVAILABLE:
            raise RuntimeError(f"the compiled refinement is not available: {jit.WHY_NOT}")
        x, _, nfev = jit.refine_lbfgs(x0, obj.a[0].copy(), obj.b[0].copy(), obj.h, obj.lo[0], obj.lo[1],
                                      obj.scale[0], obj.scale[1], obj.m, np.ascontiguousarray(obj.c[:, 0]),
                                      np.ascontiguousarray(obj.c[:, 1]), obj.r, SPRING, PENALTY, iters, 10,
                                      1e-7, 1e-9)
        obj.nfev += nfev
        out = np.concatenate([init[:1], x.reshape(-1, 2), init[-1:]])
        return out if np.all(np.isfinite(out)) else None
    minv = _chain_inverse(N)
    precond = lambda v: (minv @ v.reshape(N, 2)).ravel()
    with np.errstate(over="ignore", invalid="ignore"):
        x, f, _ = lbfgs(obj, x0, iters, precond=precond)
    out = np.concatenate([init[:1], x.reshape(-1, 2), init[-1:]])
    return out if np.all(np.isfinite(out)) else None


_CHAIN: dict[int, np.ndarray] = {}


def _chain_inverse(N: int) -> np.ndarray:
    """Inverse of the (N x N) chain Laplacian tridiag(-1, 2, -1): the Hessian pattern of a polyline's
    length with fixed ends. Used as the L-BFGS preconditioner: it turns the n^2-ill-conditioned
    'tension' problem into a well-conditioned one, so a few iterations converge."""
    if N not in _CHAIN:
        i = np.arange(1, N + 1)
        _CHAIN[N] = np.minimum.outer(i, i) * (N + 1 - np.maximum.outer(i, i)) / (N + 1.0)
        if len(_CHAIN) > 64:
            _CHAIN.pop(next(iter(_CHAIN)))
    return _CHAIN[N]
