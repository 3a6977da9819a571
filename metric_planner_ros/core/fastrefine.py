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
of the milliseconds of a torch autograd graph; scipy's L-BFGS-B does the minimisation.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

SPRING = 1e-3
PENALTY = 1e3
TS = (0.25, 0.75)          # sample positions per segment (composite midpoint rule, 2 samples)


class PathObjective:
    """J and dJ/dp for polylines whose interior points move; endpoints fixed."""

    def __init__(self, h_field: np.ndarray, bounds, m: int, a: np.ndarray, b: np.ndarray,
                 centres: np.ndarray, radii: np.ndarray, cells: np.ndarray | None = None):
        self.bounds, self.m = tuple(float(v) for v in bounds), m
        xmin, xmax, ymin, ymax = self.bounds
        self.lo = np.array([xmin, ymin])
        self.scale = np.array([(m - 1) / (xmax - xmin), (m - 1) / (ymax - ymin)])
        self.cells = bilinear_cells(h_field, m) if cells is None else cells
        self.a, self.b = np.asarray(a, float).reshape(1, 2), np.asarray(b, float).reshape(1, 2)
        self.c = np.asarray(centres, float).reshape(-1, 2)
        self.r = np.asarray(radii, float).reshape(-1)
        self.nfev = 0

    def field(self, q: np.ndarray):
        """H (Q,3) at q (Q,2), bilinear as planner._Lattice.interpolate, and dH/dqx, dH/dqy."""
        f = np.clip((q - self.lo) * self.scale, 0.0, self.m - 1 - 1e-9)
        ij = f.astype(np.intp)                    # floor: f >= 0
        t = f - ij
        c = self.cells[ij[:, 1] * (self.m - 1) + ij[:, 0]]          # (Q, 4, 3): c0, cx, cy, cxy
        tx, ty = t[:, 0:1], t[:, 1:2]
        cx_y = c[:, 1] + ty * c[:, 3]
        hval = c[:, 0] + tx * cx_y + ty * c[:, 2]
        dhx = cx_y * self.scale[0]
        dhy = (c[:, 2] + tx * c[:, 3]) * self.scale[1]
        return hval, dhx, dhy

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
        ha, hb, hc = hval[:, 0], hval[:, 1], hval[:, 2]
        mm = 0.5 * (ha + hc)
        dl = 0.5 * (ha - hc)
        r2 = dl * dl + hb * hb
        ch, sc, dsc = _cosh_sinhc(r2)
        e = np.exp(mm)
        d = 0.5 * seg
        dx, dy = np.tile(d[:, 0], 2), np.tile(d[:, 1], 2)
        dx2, dy2, dxy = dx * dx, dy * dy, dx * dy
        s2, al, be = dx2 + dy2, dx2 - dy2, 2.0 * dxy
        mix = dl * al + hb * be
        esc = e * sc
        Q = e * ch * s2 + esc * mix
        fval = np.sqrt(Q + 1e-300)
        inv = 1.0 / fval
        # dQ/dH components, then df/dq = dQ/dq / (2 f)
        dT2 = 2.0 * e * (0.5 * sc * s2 + dsc * mix)
        dQ_dl = dT2 * dl + esc * al
        dQ_a = 0.5 * (Q + dQ_dl)
        dQ_c = 0.5 * (Q - dQ_dl)
        dQ_b = dT2 * hb + esc * be
        dq = np.stack([dQ_a, dQ_b, dQ_c], -1) * (0.5 * inv)[:, None]
        gq = np.stack([(dq * dhx).sum(1), (dq * dhy).sum(1)], -1)
        # df/dd = G d / f
        gxx, gyy = e * ch + esc * dl, e * ch - esc * dl
        gxy = esc * hb
        gd = np.stack([(gxx * dx + gxy * dy) * inv, (gxy * dx + gyy * dy) * inv], -1)
        gq = gq.reshape(2, S, 2)
        gd = gd.reshape(2, S, 2).sum(0)
        grad = np.zeros_like(p)
        # q = (1 - t) p_i + t p_{i+1},  d = (p_{i+1} - p_i) / 2; plus the spring 1e-3 |seg|^2
        g_seg = 0.5 * gd + (2.0 * SPRING) * seg
        grad[:-1] += 0.75 * gq[0] + 0.25 * gq[1] - g_seg
        grad[1:] += 0.25 * gq[0] + 0.75 * gq[1] + g_seg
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


def bilinear_cells(h_field: np.ndarray, m: int) -> np.ndarray:
    """Per lattice cell the bilinear coefficients (c0, cx, cy, cxy) of each H component: ((m-1)^2, 4, 3)."""
    h = np.asarray(h_field, np.float64).reshape(m, m, 3)
    f00, f01, f10, f11 = h[:-1, :-1], h[:-1, 1:], h[1:, :-1], h[1:, 1:]
    cells = np.stack([f00, f01 - f00, f10 - f00, f11 - f10 - f01 + f00], 2)
    return np.ascontiguousarray(cells.reshape((m - 1) * (m - 1), 4, 3))


def refine_path(obj: PathObjective, init: np.ndarray, iters: int) -> np.ndarray | None:
    """Minimise J over the interior points of ``init`` (N,2) with L-BFGS-B; None if it failed."""
    x0 = np.ascontiguousarray(init[1:-1], dtype=np.float64).ravel()
    if x0.size == 0:
        return init.copy()
    try:
        res = minimize(obj, x0, jac=True, method="L-BFGS-B",
                       options={"maxiter": int(iters), "maxfun": int(iters * 1.25) + 1, "maxcor": 10,
                                "gtol": 1e-7, "ftol": 1e-12})
    except (ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None
    out = np.concatenate([init[:1], res.x.reshape(-1, 2), init[-1:]])
    return out if np.all(np.isfinite(out)) else None
