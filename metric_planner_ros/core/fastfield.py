"""Fast inference of the metric field: the Composer of ``model.compose_lie`` in blocked numpy.

``compose_lie`` (torch, differentiable) is what training uses. Planning only needs H at many
points without gradients, and there the torch form is memory-bound: ~40 elementwise passes over
(keypoints x 9 slots x points) tensors, each dispatched and allocated separately, and torch's
intra-op threads stall when the machine is busy. This module computes the *same* sums
(agreement to ~1e-12 relative in float64; test/core/test_composer_equivalence.py) with less
work per point and in cache-sized blocks:

* RotSym needs no double-angle rotation step: rotating the blended direction v by Δθ before
  taking its double angle is the same as rotating the double angle by 2Δθ, and rotation is
  linear, so the Δθ rotation is folded into the per-slot blend weights;
* a shear slot is an anisotropic slot turned by 45° (RotSym(B_shear, v) = RotSym(B_aniso,
  R(π/4) v)), so all 6 non-isotropic slots share one formula and iso slots skip directions;
* the blended directions of all non-iso slots of a keypoint are one small matrix product
  (6x2 blend rows x [goal dir, normal] per point);
* the kernel exp(-rate (d²/r²)^{p/2}) is exp(-exp(p/2 ln d² + ln rate - p/2 ln r²)): the
  logarithm is taken once per (keypoint, point), every slot then costs an fma and two exps;
* points are processed in blocks of ``block`` so temporaries stay in cache; the work is the
  same per point, so the cost is linear in the number of keypoints and of points.
"""
from __future__ import annotations

import math

import numpy as np
import torch

NONISO = np.array([1, 2, 4, 5, 7, 8])       # slots whose generator is aniso (i%3 == 1) or shear (i%3 == 2)
ISO = np.array([0, 3, 6])
BLOCK = 1024


def _np(t) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float64) if isinstance(t, torch.Tensor) else np.asarray(t, np.float64)


class SlotTables:
    """Per-(keypoint, slot) constants of the composer, float64, derived once per scene."""

    def __init__(self, params: dict, keypoints, radii, goal, gate_mask=None):
        g = _np(params["gate"])
        K, S = g.shape
        if S != 9:
            raise ValueError(f"fast composer expects 9 slots, got {S}")
        if gate_mask is not None:
            g = g * _np(gate_mask)
        coef = g * _np(params["amplitude"]) * _np(params["sign"])
        wker = _np(params["w_ker"])
        self.wg, self.wo = coef * wker[..., 0], coef * wker[..., 1]
        self.hp = 0.5 * _np(params["p"])
        lrate = np.log(_np(params["sigma"]) * _np(params["decay"]))
        ds = _np(params["ds"])
        r_goal = _np(params["range"]) * ds
        r_obs = _np(radii)[:, None] * ds
        r_obs[-1] = r_goal[-1]                        # the goal keypoint's obstacle kernel uses r_hat
        self.cg = lrate - self.hp * np.log(r_goal * r_goal)
        self.co = lrate - self.hp * np.log(r_obs * r_obs)
        # blend weights with the Δθ rotation folded in (+45° for shear slots), rows: non-iso slots
        w = _np(params["w_dir"])[:, NONISO]           # (K, 6, 3): goal, normal, tangent
        th = _np(params["dtheta"])[:, NONISO] + np.where(NONISO % 3 == 2, math.pi / 4, 0.0)[None]
        c, s = np.cos(th), np.sin(th)
        w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
        # v' = R(th) (w0 g + w1 n + w2 t), t = (-ny, nx); columns multiply (gx, gy, nx, ny)
        ax = np.stack([w0 * c, -w0 * s, w1 * c - w2 * s, -w1 * s - w2 * c], -1)
        ay = np.stack([w0 * s, w0 * c, w1 * s + w2 * c, w1 * c - w2 * s], -1)
        self.blend = np.concatenate([ax, ay], 1)      # (K, 12, 4)
        self.keypoints = _np(keypoints).reshape(K, 2)
        self.goal = _np(goal).reshape(2)
        self.K = K

    def cast(self, dtype) -> dict:
        names = ("wg", "wo", "hp", "cg", "co", "blend", "keypoints", "goal")
        return {n: getattr(self, n).astype(dtype) for n in names}


def compose_lie_np(params: dict, keypoints, radii, goal, points, gate_mask=None, dtype=np.float64,
                   block: int = BLOCK) -> np.ndarray:
    """Same as ``model.compose_lie`` (H components (P,3), unbounded) without autograd, in numpy."""
    return compose_tables(SlotTables(params, keypoints, radii, goal, gate_mask), points, dtype, block)


def compose_tables(tab: SlotTables, points, dtype=np.float64, block: int = BLOCK) -> np.ndarray:
    """H components (P,3), unbounded, at points (P,2) from a scene's slot tables."""
    pts = np.ascontiguousarray(points, dtype=dtype)
    P, K = len(pts), tab.K
    t = tab.cast(dtype)
    # slot order inside a block: the 3 iso slots, then the 6 non-iso ones
    order = np.concatenate([ISO, NONISO])
    with np.errstate(divide="ignore"):
        lw_g, lw_o = (np.log(np.abs(t[k][:, order])) for k in ("wg", "wo"))   # -inf where a weight is 0
    sgn = np.sign(t["wg"][:, order] + t["wo"][:, order])                  # wg, wo share coef's sign
    a_g = np.stack([t["hp"][:, order], t["cg"][:, order]], -1).reshape(K * 9, 2)
    a_o = np.stack([t["hp"][:, order], t["co"][:, order]], -1)            # (K, 9, 2)
    lw_g, lw_o = lw_g.reshape(K * 9, 1), lw_o[..., None]
    s_iso, s_dir = sgn[:, :3], sgn[:, 3:, None]
    kx, ky = t["keypoints"][:, 0:1], t["keypoints"][:, 1:2]
    gx0, gy0 = t["goal"]
    blend = t["blend"]
    eps_d, eps_k = dtype(1e-18), dtype(1e-12)
    out = np.empty((P, 3), dtype=dtype)
    with np.errstate(invalid="ignore", over="ignore"):
        for a in range(0, P, block):
            p = pts[a:a + block]
            B = len(p)
            px, py = p[:, 0], p[:, 1]
            dx, dy = px[None] - kx, py[None] - ky                     # (K, B) keypoint -> point
            d2 = dx * dx + dy * dy
            ex, ey = gx0 - px, gy0 - py                                # (B,) point -> goal
            d2g = ex * ex + ey * ey
            # kernels: |w| exp(-exp(hp ln(d2 + eps) + c)) = exp(ln|w| - exp(...)), sign applied later
            lg = np.empty((2, B), dtype=dtype)
            np.log(d2g + eps_k, out=lg[0])
            lg[1] = 1.0
            lk = np.empty((K, 2, B), dtype=dtype)
            np.log(d2 + eps_k, out=lk[:, 0])
            lk[:, 1] = 1.0
            m = (a_g @ lg).reshape(K, 9, B)
            np.exp(m, out=m)
            np.subtract(lw_g.reshape(K, 9, 1), m, out=m)
            np.exp(m, out=m)
            ko = a_o @ lk
            np.exp(ko, out=ko)
            np.subtract(lw_o, ko, out=ko)
            np.exp(ko, out=ko)
            m += ko                                                    # |slot magnitude|
            t_iso = np.einsum("ks,ksb->b", s_iso, m[:, :3])
            # directions of the 6 non-iso slots: (12 x 4) blend rows @ (gx, gy, nx, ny) per keypoint
            basis = np.empty((K, 4, B), dtype=dtype)
            ginv = 1.0 / np.sqrt(d2g + eps_d)
            basis[:, 0] = ex * ginv
            basis[:, 1] = ey * ginv
            inv = 1.0 / np.sqrt(d2 + eps_d)
            np.multiply(dx, inv, out=basis[:, 2])
            np.multiply(dy, inv, out=basis[:, 3])
            v = blend @ basis                                          # (K, 12, B)
            vx, vy = v[:, :6], v[:, 6:]
            xx = vx * vx
            yy = vy * vy
            n2 = xx + yy
            xx -= yy                                                   # |v|^2 cos(2 phi)
            vy *= vx                                                   # |v|^2 sin(2 phi) / 2
            n2 += eps_d
            np.divide(s_dir, n2, out=n2)                               # sign / (|v|^2 + eps)
            q = m[:, 3:]
            q *= n2
            c_sum = np.einsum("ksb,ksb->b", q, xx)
            s_sum = np.einsum("ksb,ksb->b", q, vy)
            o = out[a:a + block]
            o[:, 0] = t_iso + c_sum
            o[:, 1] = 2.0 * s_sum
            o[:, 2] = t_iso - c_sum
    return out


def bound_sym_np(h: np.ndarray, h_max: float) -> np.ndarray:
    """``lie.bound_sym`` in numpy (same series branch), in place on h (P,3)."""
    n2 = (h[:, 0] * h[:, 0] + 2.0 * h[:, 1] * h[:, 1] + h[:, 2] * h[:, 2]) / (h_max * h_max)
    small = n2 < 1e-6
    safe = np.where(small, 1.0, n2)
    x = np.sqrt(safe)
    factor = np.where(small, 1.0 - n2 / 3.0 + 2.0 * n2 * n2 / 15.0, np.tanh(x) / x).astype(h.dtype)
    h *= factor[:, None]
    return h


def expsym_np(h: np.ndarray):
    """``lie.expsym`` in numpy: (P,3) -> (gxx, gxy, gyy), float64."""
    h = np.asarray(h, np.float64)
    a, b, c = h[:, 0], h[:, 1], h[:, 2]
    m, d = 0.5 * (a + c), 0.5 * (a - c)
    r2 = d * d + b * b
    small = r2 < 1e-6
    r = np.sqrt(np.where(small, 1.0, r2))
    ch = np.where(small, 1.0 + r2 / 2.0 + r2 * r2 / 24.0 + r2 ** 3 / 720.0, np.cosh(r))
    sc = np.where(small, 1.0 + r2 / 6.0 + r2 * r2 / 120.0 + r2 ** 3 / 5040.0, np.sinh(r) / r)
    e = np.exp(m)
    esc = e * sc
    return e * ch + esc * d, esc * b, e * ch - esc * d


def is_plain_metricnet(model) -> bool:
    """True when the model computes H with the stock composer (the fast path applies)."""
    from .model import MetricNet
    return type(model).lie_field is MetricNet.lie_field and getattr(model, "cfg", None) is not None \
        and model.cfg.n_slots == 9


def lie_field_np(model, obstacles: np.ndarray, goal: np.ndarray, points: np.ndarray, dtype=np.float32,
                 block: int = BLOCK) -> np.ndarray:
    """Bounded H (P,3) of a stock ``MetricNet`` at points, like ``model.lie_field`` (no autograd)."""
    mdt = next(model.parameters()).dtype
    obs = torch.as_tensor(np.asarray(obstacles, float).reshape(-1, 3), dtype=mdt)
    g = torch.as_tensor(np.asarray(goal, float).reshape(2), dtype=mdt)
    with torch.no_grad():
        params = model.slot_params(obs, g)
        mask = model.gate_mask(params)
    keypoints = np.concatenate([obs[:, :2].numpy(), g[None].numpy()], 0)
    radii = np.concatenate([obs[:, 2].numpy(), np.ones(1)])
    h = compose_tables(SlotTables(params, keypoints, radii, g.numpy(), mask), points, dtype, block)
    return bound_sym_np(h, model.cfg.h_max)
