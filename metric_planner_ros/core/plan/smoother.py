"""The smoother: continuous refinement of a grid geodesic under the metric (compiled L-BFGS on a known objective).

The objective over the polyline p_0..p_{N-1} (endpoints fixed):

    J(p) = Σ_segments Σ_{t ∈ 1/4, 3/4} sqrt(dᵀ G(q_t) d)      Eq. (path_cost), midpoint rule, d = seg/2
         + SPRING Σ |seg|²                                     a weak spring: even spacing
         + bend Σ |p[i+1] - 2 p[i] + p[i-1]|²                  on a map with costs: bending (0 otherwise)
         + PENALTY Σ relu(R - |q - c|)²                         points and segment midpoints kept out of
                                                                the grown discs (guard on; none without it)
         + PENALTY Σ relu(R_d - d(q))²                          on a map: the same points kept at clearance
                                                                R_d, d the obstacles' distance on the lattice

with G = ExpSym(H), and H and d bilinearly interpolated on the half lattice. On a map with costs the metric is
ρ² G (ds' = ρ ds, Nav2's cost as a conformal factor): ln ρ is interpolated like H and 2 ln ρ added to H's
isotropic part (exp(H + 2 ln ρ I) = ρ² exp(H): the two commute). The bilinear ln ρ has kinks at every cell
edge, which the path would follow in small zigzags: the bending term (``MAP_BEND``, per point spacing) takes them
out. ``path_objective`` is the
torch reference (autograd); ``path_value_grad`` computes J and its gradient by hand, compiled
(test/core/test_kernels.py checks it against the reference's autograd). The minimiser is L-BFGS
preconditioned by the inverse chain Laplacian tridiag(-1, 2, -1), the Hessian pattern of a
polyline's length, whose n² ill-conditioning otherwise costs L-BFGS tens of iterations.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from ..compile import njit
from ..metric.cost import polyline_cost
from ..metric.lie import expsym
from ..world.geometry import polyline_length, resample_polyline
from .lattice import Lattice

SPRING = 1e-3
PENALTY = 1e3
MEMORY, GTOL, FTOL = 10, 1e-7, 1e-9      # L-BFGS pairs kept, gradient and relative-decrease tolerances


@njit
def _cosh_sinhc(r2):
    """cosh(rho), sinh(rho)/rho, d(sinh(rho)/rho)/d(rho^2) at r2 = rho^2 (series below 1e-4)."""
    if r2 < 1e-4:
        return (1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 ** 3 / 720.0,
                1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 ** 3 / 5040.0,
                1.0 / 6.0 + r2 / 60.0 + r2 * r2 / 1680.0)
    rs = math.sqrt(r2)
    ch = math.cosh(rs)
    sc = math.sinh(rs) / rs
    return ch, sc, (ch - sc) / (2.0 * r2)


@njit
def _bilinear(h, k, m, c, tx, ty, sc0, sc1):
    """Component c of the field bilinearly at cell k (fractions tx, ty), and its x / y derivatives."""
    f00, f01, f10, f11 = h[k, c], h[k + 1, c], h[k + m, c], h[k + m + 1, c]
    tp = f01 - f00
    bt = f11 - f10
    cxy = tp + ty * (bt - tp)
    return f00 + ty * (f10 - f00) + tx * cxy, cxy * sc0, ((f10 - f00) + tx * (bt - tp)) * sc1


@njit
def path_value_grad(p, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend, penalty, grad):
    """J(p) of the module docstring, and dJ/dp written into grad (N,2) (``path_objective`` by hand); ``dist``
    (P, 1) the distance field on h's lattice (no rows: no distance penalty), ``drad`` its clearance R_d;
    ``lnrho`` (P, 1) the log of the conformal factor on the lattice (no rows: rho = 1)."""
    N = p.shape[0]
    for i in range(N):
        grad[i, 0] = 0.0
        grad[i, 1] = 0.0
    J = 0.0
    topx, topy = mx - 1 - 1e-9, my - 1 - 1e-9
    for i in range(N - 1):
        sx, sy = p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1]
        dx, dy = 0.5 * sx, 0.5 * sy
        dx2, dy2 = dx * dx, dy * dy
        s2, al, be = dx2 + dy2, dx2 - dy2, 2.0 * dx * dy
        gdx, gdy = 0.0, 0.0
        for t, w0, w1 in ((0.25, 0.75, 0.25), (0.75, 0.25, 0.75)):
            qx, qy = p[i, 0] + t * sx, p[i, 1] + t * sy
            fx = min(max((qx - lo0) * sc0, 0.0), topx)
            fy = min(max((qy - lo1) * sc1, 0.0), topy)
            ix, iy = int(fx), int(fy)
            tx, ty = fx - ix, fy - iy
            k = iy * mx + ix
            ha, hax, hay = _bilinear(h, k, mx, 0, tx, ty, sc0, sc1)
            hb, hbx, hby = _bilinear(h, k, mx, 1, tx, ty, sc0, sc1)
            hc, hcx, hcy = _bilinear(h, k, mx, 2, tx, ty, sc0, sc1)
            if lnrho.shape[0] > 0:                  # + 2 ln rho on the diagonal: G -> rho² G
                lr, lrx, lry = _bilinear(lnrho, k, mx, 0, tx, ty, sc0, sc1)
                ha, hax, hay = ha + 2.0 * lr, hax + 2.0 * lrx, hay + 2.0 * lry
                hc, hcx, hcy = hc + 2.0 * lr, hcx + 2.0 * lrx, hcy + 2.0 * lry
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
    if bend > 0.0:
        for i in range(1, N - 1):
            bx = p[i + 1, 0] - 2.0 * p[i, 0] + p[i - 1, 0]
            by = p[i + 1, 1] - 2.0 * p[i, 1] + p[i - 1, 1]
            J += bend * (bx * bx + by * by)
            gx, gy = 2.0 * bend * bx, 2.0 * bend * by
            grad[i + 1, 0] += gx
            grad[i + 1, 1] += gy
            grad[i, 0] -= 2.0 * gx
            grad[i, 1] -= 2.0 * gy
            grad[i - 1, 0] += gx
            grad[i - 1, 1] += gy
    if dist.shape[0] > 0:
        for i in range(2 * N - 1):
            if i < N:
                qx, qy = p[i, 0], p[i, 1]
            else:
                qx, qy = 0.5 * (p[i - N, 0] + p[i - N + 1, 0]), 0.5 * (p[i - N, 1] + p[i - N + 1, 1])
            fx = min(max((qx - lo0) * sc0, 0.0), topx)
            fy = min(max((qy - lo1) * sc1, 0.0), topy)
            ix, iy = int(fx), int(fy)
            dv, dvx, dvy = _bilinear(dist, iy * mx + ix, mx, 0, fx - ix, fy - iy, sc0, sc1)
            viol = drad - dv
            if viol > 0.0:
                J += penalty * viol * viol
                gx, gy = -2.0 * penalty * viol * dvx, -2.0 * penalty * viol * dvy
                if i < N:
                    grad[i, 0] += gx
                    grad[i, 1] += gy
                else:
                    j = i - N
                    grad[j, 0] += 0.5 * gx
                    grad[j, 1] += 0.5 * gy
                    grad[j + 1, 0] += 0.5 * gx
                    grad[j + 1, 1] += 0.5 * gy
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


@njit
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


@njit
def _objective(x, a, b, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend, penalty, p,
               gfull, g):
    N = p.shape[0]
    p[0, 0], p[0, 1] = a[0], a[1]
    p[N - 1, 0], p[N - 1, 1] = b[0], b[1]
    for i in range(N - 2):
        p[i + 1, 0] = x[2 * i]
        p[i + 1, 1] = x[2 * i + 1]
    J = path_value_grad(p, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend, penalty,
                        gfull)
    for i in range(N - 2):
        g[2 * i] = gfull[i + 1, 0]
        g[2 * i + 1] = gfull[i + 1, 1]
    return J


@njit
def refine_lbfgs(x0, a, b, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend, penalty,
                 max_iter, memory, gtol, ftol):
    """L-BFGS on ``_objective``: two-loop recursion, H0 = gamma L^-1 (the chain Laplacian), Armijo backtracking
    from the unit step by 0.3, restart from steepest descent on a non-descent step. Returns (x, f, evaluations)."""
    n = x0.shape[0]
    N = n // 2 + 2
    max_eval = int(max_iter * 1.25) + 1
    p = np.empty((N, 2))
    gfull = np.empty((N, 2))
    x = x0.copy()
    g = np.empty(n)
    f = _objective(x, a, b, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend, penalty, p,
                   gfull, g)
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
            fn = _objective(xn, a, b, h, lo0, lo1, sc0, sc1, mx, my, cx, cy, rad, dist, drad, lnrho, spring, bend,
                            penalty, p, gfull, gn)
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


@njit
def iso_median(h, path, xmin, ymin, sx, sy, mx, my):
    """The median over a path's points of H's isotropic part (h[:, 0] + h[:, 2]) / 2 at the nearest of the
    lattice points (spacings sx, sy from xmin, ymin; mx x my of them)."""
    v = np.empty(path.shape[0])
    for i in range(path.shape[0]):
        j = min(max(int(np.rint((path[i, 0] - xmin) / sx)), 0), mx - 1)
        k = min(max(int(np.rint((path[i, 1] - ymin) / sy)), 0), my - 1)
        v[i] = 0.5 * (h[k * mx + j, 0] + h[k * mx + j, 2])
    return np.median(v)


def path_objective(lat: Lattice, h_half: torch.Tensor, p: torch.Tensor, centres: torch.Tensor,
                   radii: torch.Tensor, dist: torch.Tensor | None = None, drad: float = 0.0,
                   lnrho: torch.Tensor | None = None, bend: float = 0.0) -> torch.Tensor:
    """J(p) of the module docstring in torch (differentiable in p): the reference of ``path_value_grad``."""
    if lnrho is not None and len(lnrho):
        h_half = h_half + 2.0 * lnrho.reshape(-1, 1) * torch.tensor([1.0, 0.0, 1.0], dtype=h_half.dtype)
    metric = lambda q: expsym(lat.interpolate(h_half, q))
    seg = p[1:] - p[:-1]
    J = polyline_cost(metric, p, samples=2) + SPRING * (seg * seg).sum()
    if bend > 0 and len(p) > 2:
        J = J + bend * ((p[2:] - 2 * p[1:-1] + p[:-2]) ** 2).sum()
    q = torch.cat([p, 0.5 * (p[1:] + p[:-1])])
    if len(centres):
        d = torch.sqrt(((q[:, None] - centres[None]) ** 2).sum(-1) + 1e-18)
        J = J + PENALTY * (torch.relu(radii[None] - d) ** 2).sum()
    if dist is not None and len(dist):
        J = J + PENALTY * (torch.relu(drad - lat.interpolate(dist.reshape(-1, 1), q)[:, 0]) ** 2).sum()
    return J


def _kernel_args(lat: Lattice, h_half: np.ndarray):
    xmin, xmax, ymin, ymax = lat.bounds
    mx, my = lat.mx, lat.my
    h = np.ascontiguousarray(h_half, dtype=np.float64).reshape(mx * my, 3)
    return h, float(xmin), float(ymin), (mx - 1) / (xmax - xmin), (my - 1) / (ymax - ymin), mx, my


def _field_arg(f) -> np.ndarray:
    """A per-point field on the lattice as the kernel's (P, 1) array; None: no rows (the term is off)."""
    return np.zeros((0, 1)) if f is None else np.ascontiguousarray(f, dtype=np.float64).reshape(-1, 1)


def value_grad(lat: Lattice, h_half: np.ndarray, p: np.ndarray, centres: np.ndarray, radii: np.ndarray,
               dist: np.ndarray | None = None, drad: float = 0.0, lnrho: np.ndarray | None = None, bend: float = 0.0):
    """(J, dJ/dp (N,2)) of the compiled objective for the polyline p (N,2)."""
    h, lo0, lo1, sc0, sc1, mx, my = _kernel_args(lat, h_half)
    grad = np.empty_like(p, dtype=np.float64)
    c = np.asarray(centres, float).reshape(-1, 2)
    J = path_value_grad(np.ascontiguousarray(p, dtype=np.float64), h, lo0, lo1, sc0, sc1, mx, my,
                        np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]),
                        np.ascontiguousarray(radii, dtype=np.float64), _field_arg(dist), float(drad),
                        _field_arg(lnrho), SPRING, float(bend), PENALTY, grad)
    return J, grad


def smooth(lat: Lattice, h_half: np.ndarray, path: np.ndarray, discs: np.ndarray, iters: int, search_stride: int,
           guard_margin: float, max_points: int = 64, dist: np.ndarray | None = None,
           robot_radius: float = 0.0, lnrho: np.ndarray | None = None, bend: float = 0.0) -> np.ndarray | None:
    """Refine a grid path: resample it to 8..max_points points (about one per lattice spacing) and minimise J
    over the interior points with ``iters`` L-BFGS iterations; None if the result is not finite.

    ``discs`` are those the penalty keeps the path out of (empty without the guard), each grown by twice
    the margin plus the sag s²/(32 r) a half-segment of spacing s can have inside that circle. ``dist`` (on a
    map) is the obstacles' distance on h's lattice: points are kept farther than ``robot_radius`` plus twice the
    margin plus the sag s²/(32 max(r, s)) from them; ``lnrho`` (on a map with costs) is the log of the conformal
    factor on h's lattice, ``bend`` the bending weight per unit of spacing (the term's weight is bend / s). The
    caller verifies the result with exact geometry.
    """
    n = min(max(len(path) * search_stride, 8), max_points)
    init = resample_polyline(path, n)
    spacing = polyline_length(init) / (n - 1)
    r = discs[:, 2]
    radii = r + 2 * guard_margin + spacing * spacing / (32.0 * np.maximum(r, 1e-6))
    x0 = np.ascontiguousarray(init[1:-1], dtype=np.float64).ravel()
    if x0.size == 0:
        return init.copy()
    h, lo0, lo1, sc0, sc1, mx, my = _kernel_args(lat, h_half)
    drad = robot_radius + 2 * guard_margin + spacing * spacing / (32.0 * max(robot_radius, spacing))
    x, _, _ = refine_lbfgs(x0, init[0].copy(), init[-1].copy(), h, lo0, lo1, sc0, sc1, mx, my,
                           np.ascontiguousarray(discs[:, 0]), np.ascontiguousarray(discs[:, 1]),
                           np.ascontiguousarray(radii, dtype=np.float64), _field_arg(dist), float(drad),
                           _field_arg(lnrho), SPRING, float(bend) / max(spacing, 1e-9), PENALTY, iters, MEMORY,
                           GTOL, FTOL)
    out = np.concatenate([init[:1], x.reshape(-1, 2), init[-1:]])
    return out if np.all(np.isfinite(out)) else None
