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
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from . import jit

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

        self.goal_last = bool(np.array_equal(self.keypoints[-1], self.goal))   # as MetricNet.lie_field builds it
        self._w_dir = _np(params["w_dir"])
        self._dtheta = _np(params["dtheta"])
        self._arrays: dict = {}

    def arrays(self, dtype) -> dict:
        """The block-ready arrays in ``dtype`` (cached): slot order iso (0, 3, 6) then non-iso.

        Rows of ``a_g`` ... ``blend`` are the keypoints handled by the general formula: all of them, or
        all but the goal keypoint when it sits at the goal (the last row, as MetricNet builds it): that
        one has closed forms (``g_*``): its normal is exactly minus the goal direction, so every slot's
        blended direction is a fixed complex multiple A of the goal direction g and RotSym's double angle
        is A²/|A|² g²; both its kernels are centred at the goal with the same scale, so they merge.
        """
        key = np.dtype(dtype).str
        if key not in self._arrays:
            K = self.K
            Ko = K - 1 if self.goal_last else K
            order = np.concatenate([ISO, NONISO])
            with np.errstate(divide="ignore"):
                lw_g, lw_o = np.log(np.abs(self.wg[:, order])), np.log(np.abs(self.wo[:, order]))  # -inf at 0
                lw_c = np.log(np.abs(self.wg[:, order]) + np.abs(self.wo[:, order]))
            sgn = np.sign(self.wg[:, order] + self.wo[:, order])      # wg, wo share coef's sign
            hp = self.hp[:, order]
            a = {"a_g": np.stack([hp[:Ko], self.cg[:Ko, order]], -1).reshape(Ko * 9, 2),
                 "a_o": np.stack([hp[:Ko], self.co[:Ko, order]], -1),           # (Ko, 9, 2)
                 "lw_g": lw_g[:Ko, :, None], "lw_o": lw_o[:Ko, :, None],
                 "s_iso": sgn[:Ko, :3], "s_dir": sgn[:Ko, 3:, None],
                 "kx": self.keypoints[:Ko, 0:1], "ky": self.keypoints[:Ko, 1:2], "goal": self.goal,
                 "blend": self.blend[:Ko]}
            if self.goal_last:
                w = self._w_dir[-1, NONISO]
                A = (w[:, 0] - w[:, 1]) - 1j * w[:, 2]
                A2 = np.abs(A) ** 2
                th = self._dtheta[-1, NONISO] + np.where(NONISO % 3 == 2, math.pi / 4, 0.0)
                with np.errstate(invalid="ignore", divide="ignore"):
                    phi = np.where(A2 > 0, np.exp(2j * th) * A * A / A2, 0.0) * (A2 / (A2 + 1e-18))
                phi = phi * sgn[-1, 3:]
                a.update({"g_a": np.stack([hp[-1], self.cg[-1, order]], -1),     # (9, 2)
                          "g_lw": lw_c[-1][:, None], "g_iso": sgn[-1, :3][None],
                          "g_dir": np.stack([phi.real, phi.imag])})                 # (2, 6)
            self._arrays[key] = {k: np.ascontiguousarray(v, dtype=dtype) for k, v in a.items()}
        return self._arrays[key]


def compose_lie_np(params: dict, keypoints, radii, goal, points, gate_mask=None, dtype=np.float64,
                   block: int = BLOCK) -> np.ndarray:
    """Same as ``model.compose_lie`` (H components (P,3), unbounded) without autograd, in numpy."""
    return compose_tables(SlotTables(params, keypoints, radii, goal, gate_mask), points, dtype, block)


def compose_tables(tab: SlotTables, points, dtype=np.float64, block: int = BLOCK,
                   threads: int | None = None, ranges=None, cutoff: float = 0.0,
                   backend: str = "auto") -> np.ndarray:
    """H components (P,3), unbounded, at points (P,2) from a scene's slot tables.

    ``backend``: "jit" the compiled kernel of ``core.jit`` (same sums, same cut-off rule; ~3x faster),
    "numpy" the blocked numpy form below, "auto" (default) the compiled one when numba is available.

    Points are processed in blocks (consecutive runs of ``block`` points, or the given ``ranges``
    (start, end), e.g. the tiles of ``lattice_tiles``). Large point sets can be split between
    ``threads`` worker threads (default ``THREADS``); numpy releases the GIL inside each operation and
    every thread works on its own points.

    ``cutoff`` > 0 skips, per block, every keypoint all of whose 18 kernel terms are provably below
    ``cutoff`` on the whole block (each term's bound |w| exp(-rate (d_min/r)^p) at the block's
    nearest point to the kernel's centre; the direction factors are <= 1). Every H component then
    differs from the exact sum by at most 18 * cutoff per skipped keypoint. 0 = exact.
    """
    if backend not in ("auto", "jit", "numpy"):
        raise ValueError(f"backend must be 'auto', 'jit' or 'numpy', got {backend!r}")
    if backend == "jit" or (backend == "auto" and jit.AVAILABLE):
        if not jit.AVAILABLE:
            raise RuntimeError(f"the compiled composer is not available: {jit.WHY_NOT}")
        return jit.compose(tab, points, dtype, ranges=ranges, cutoff=cutoff)
    pts = np.ascontiguousarray(points, dtype=dtype)
    P = len(pts)
    out = np.empty((P, 3), dtype=dtype)
    threads = THREADS if threads is None else threads
    if ranges is None:
        block = int(np.clip(4 * block // max(tab.K, 1), 64, block))   # keypoints x block stays cache-sized
        ranges = [(a, min(a + block, P)) for a in range(0, P, block)]
    live = _live_terms(tab, pts, ranges, cutoff) if cutoff > 0 else [None] * len(ranges)
    jobs = list(zip(ranges, live))
    if threads > 1 and P >= 4 * BLOCK and len(ranges) > 1:
        ends = np.array([b for _, b in ranges])
        cut = int(np.searchsorted(ends, P / 2)) + 1
        futs = [_pool().submit(_compose_into, tab, pts, out, dtype, part) for part in (jobs[:cut], jobs[cut:]) if part]
        for fu in futs:
            fu.result()
    else:
        _compose_into(tab, pts, out, dtype, jobs)
    return out


def _live_terms(tab: SlotTables, pts: np.ndarray, ranges, cutoff: float) -> list:
    """Per block: (goal keypoint live, live general keypoints (Ko,), goal-centred terms live, keypoint-centred
    terms live), from each term's bound at the block's nearest point to the term's centre."""
    starts = np.array([a for a, _ in ranges])
    lo = np.minimum.reduceat(pts, starts, axis=0).astype(np.float64)      # (T, 2) block bounding boxes
    hi = np.maximum.reduceat(pts, starts, axis=0).astype(np.float64)
    kp, g = tab.keypoints, tab.goal
    dk = np.maximum(np.maximum(lo[:, None] - kp[None], kp[None] - hi[:, None]), 0.0)   # (T, K, 2)
    dg = np.maximum(np.maximum(lo - g, g - hi), 0.0)                                   # (T, 2)
    lk = np.log((dk * dk).sum(-1) + 1e-12)[..., None]                                # (T, K, 1)
    lg = np.log((dg * dg).sum(-1) + 1e-12)[:, None, None]                            # (T, 1, 1)
    with np.errstate(divide="ignore", over="ignore"):
        ln_tol = math.log(cutoff)
        term_g = np.log(np.abs(tab.wg))[None] - np.exp(tab.hp[None] * lg + tab.cg[None]) > ln_tol   # (T, K, 9)
        term_o = np.log(np.abs(tab.wo))[None] - np.exp(tab.hp[None] * lk + tab.co[None]) > ln_tol
    out = []
    for t in range(len(ranges)):
        tg, to = term_g[t], term_o[t]
        goal_live = True
        if tab.goal_last:
            goal_live = bool(tg[-1].any() or to[-1].any())
            tg, to = tg[:-1], to[:-1]
        live_k = (tg | to).any(1)
        out.append((goal_live, live_k, bool(tg[live_k].any()), bool(to[live_k].any())))
    return out


def lattice_tiles(m: int, tile: int = 32):
    """Square tiles of an m x m row-major lattice: (permutation to tile order, [(start, end)] per tile)."""
    nt = -(-m // tile)
    side = -(-m // nt)
    idx = np.arange(m * m).reshape(m, m)
    perm, ranges, a = [], [], 0
    for i in range(0, m, side):
        for j in range(0, m, side):
            t = idx[i:i + side, j:j + side].ravel()
            perm.append(t)
            ranges.append((a, a + len(t)))
            a += len(t)
    return np.concatenate(perm), ranges


# Worker threads for large point sets. One by default: on a busy machine (a robot runs many processes)
# a second thread mostly waits for the GIL or a core; METRIC_PLANNER_THREADS=2 enables it.
THREADS = max(1, min(int(os.environ.get("METRIC_PLANNER_THREADS", "1") or 1), os.cpu_count() or 1))
_POOL = None


def _pool():
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix="fastfield")
    return _POOL


def _compose_into(tab: SlotTables, pts: np.ndarray, out: np.ndarray, dtype, jobs) -> None:
    full = tab.arrays(dtype)
    names = ("a_o", "lw_g", "lw_o", "s_iso", "s_dir", "kx", "ky", "blend")
    gx0, gy0 = full["goal"]
    Ko = len(full["kx"])
    eps_d, eps_k = dtype(1e-18), dtype(1e-12)
    all_k = np.ones(Ko, dtype=bool)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for (a, b), live in jobs:
            p = pts[a:b]
            B = len(p)
            o = out[a:b]
            o[:] = 0.0
            px, py = p[:, 0], p[:, 1]
            if live is None:
                goal_live, live_k, src_g, src_o = tab.goal_last, all_k, Ko > 0, Ko > 0
            else:
                goal_live, live_k, src_g, src_o = live
            ex, ey = gx0 - px, gy0 - py                                # (B,) point -> goal
            d2g = ex * ex + ey * ey
            lg = np.empty((2, B), dtype=dtype)
            np.log(d2g + eps_k, out=lg[0])
            lg[1] = 1.0
            if goal_live or live_k.any():
                ginv = 1.0 / np.sqrt(d2g + eps_d)
                gx, gy = ex * ginv, ey * ginv
            if goal_live:
                # goal keypoint: 9 merged kernels of |s - g|, directions A_i g rotated: closed form
                m = full["g_a"] @ lg                                   # (9, B)
                np.exp(m, out=m)
                np.subtract(full["g_lw"], m, out=m)
                np.exp(m, out=m)
                iso = (full["g_iso"] @ m[:3])[0]
                cs = full["g_dir"] @ m[3:]                             # (2, B): sum of m_i Phi_i
                c2g, s2g = gx * gx - gy * gy, 2.0 * gx * gy            # g^2
                re = c2g * cs[0] - s2g * cs[1]
                o[:, 0] = iso + re
                o[:, 1] = s2g * cs[0] + c2g * cs[1]
                o[:, 2] = iso - re
            if not live_k.any():
                continue
            if live_k.all():
                t = full
                a_g = full["a_g"]
            else:
                t = {k: full[k][live_k] for k in names}
                a_g = full["a_g"].reshape(Ko, 9, 2)[live_k].reshape(-1, 2)
            a_o, lw_g, lw_o, s_iso, s_dir, kx, ky, blend = (t[k] for k in names)
            K = len(kx)
            dx, dy = px[None] - kx, py[None] - ky                     # (K, B) keypoint -> point
            d2 = dx * dx + dy * dy
            # kernels: |w| exp(-exp(hp ln(d2 + eps) + c)) = exp(ln|w| - exp(...)), sign applied later
            m = None
            if src_g:
                m = (a_g @ lg).reshape(K, 9, B)
                np.exp(m, out=m)
                np.subtract(lw_g, m, out=m)
                np.exp(m, out=m)
            if src_o:
                lk = np.empty((K, 2, B), dtype=dtype)
                np.log(d2 + eps_k, out=lk[:, 0])
                lk[:, 1] = 1.0
                ko = a_o @ lk
                np.exp(ko, out=ko)
                np.subtract(lw_o, ko, out=ko)
                np.exp(ko, out=ko)
                if m is None:
                    m = ko
                else:
                    m += ko                                            # |slot magnitude|
            t_iso = np.einsum("ks,ksb->b", s_iso, m[:, :3])
            # directions of the 6 non-iso slots: (12 x 4) blend rows @ (gx, gy, nx, ny) per keypoint
            basis = np.empty((K, 4, B), dtype=dtype)
            basis[:, 0] = gx
            basis[:, 1] = gy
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
            o[:, 0] += t_iso + c_sum
            o[:, 1] += 2.0 * s_sum
            o[:, 2] += t_iso - c_sum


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


# ---------------------------------------------------------------------------- Encoder + Router in numpy
def _sequential(seq) -> list:
    """An nn.Sequential of Linear / SiLU layers as [(W (out,in), b), "silu", ...] float64 arrays."""
    from torch import nn
    out = []
    for layer in seq:
        if isinstance(layer, nn.Linear):
            out.append((layer.weight.detach().double().numpy().copy(),
                        layer.bias.detach().double().numpy().copy() if layer.bias is not None else 0.0))
        elif isinstance(layer, nn.SiLU):
            out.append("silu")
        else:
            raise TypeError(f"unsupported layer {type(layer).__name__}")
    return out


def _run(layers, x):
    """Linear / SiLU layers on rows x (callers silence exp overflow: SiLU(-large) is -0 either way)."""
    for layer in layers:
        if layer == "silu":
            x = x / (1.0 + np.exp(-x))
        else:
            w, b = layer
            x = x @ w.T + b
    return x


def _softplus(x):
    return np.where(x > 20.0, x, np.log1p(np.exp(np.minimum(x, 20.0))))


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def _softmax(x):
    z = x - np.max(x, -1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(-1, keepdims=True)


class NumpyParams:
    """``MetricNet.slot_params`` + ``gate_mask`` in float64 numpy (microseconds instead of torch dispatch).

    Built from a stock MetricNet's weights. ``check`` compares it with the torch model on probe
    scenes; the planner uses it only when that agrees to 1e-9, otherwise it keeps torch.
    """

    def __init__(self, model):
        from .model import Router
        enc, rt = model.encoder, model.router
        self.ref = _sequential(enc.ref_head)
        self.mlp = _sequential(enc.mlp)
        self.body = _sequential(rt.body)
        self.heads = {k: _sequential([rt.heads[k]]) for k in Router.HEADS}
        self.dims = dict(Router.HEADS)
        # all heads read the same body output: one matrix product, then column blocks per head
        self.head_w = np.concatenate([self.heads[k][0][0] for k in Router.HEADS], 0)
        self.head_b = np.concatenate([np.broadcast_to(self.heads[k][0][1], self.heads[k][0][0].shape[:1])
                                      for k in Router.HEADS], 0)
        sizes = [self.heads[k][0][0].shape[0] for k in Router.HEADS]
        ends = np.cumsum(sizes)
        self.head_cols = {k: (int(e - n), int(e)) for k, n, e in zip(Router.HEADS, sizes, ends)}
        self.cfg = model.cfg
        self.dir_mask = model.dir_mask.detach().cpu().numpy().astype(bool)

    def __call__(self, obstacles, goal):
        with np.errstate(over="ignore"):
            return self._params(obstacles, goal)

    def _params(self, obstacles, goal):
        obs = np.asarray(obstacles, np.float64).reshape(-1, 3)
        g = np.asarray(goal, np.float64).reshape(2)
        n = len(obs)
        feats = np.zeros((n + 1, 7))
        feats[:n, :3] = obs
        feats[:n, 3:5] = g[None] - obs[:, :2]
        feats[:n, 5] = 1.0
        feats[n, :2] = g
        feats[n, 6] = 1.0
        raw = _run(self.ref, feats)
        tx, ty = 0.5 * np.tanh(raw[:, 0]), 0.5 * np.tanh(raw[:, 1])
        logs, th = math.log(2.0) * np.tanh(raw[:, 2]), math.pi * np.tanh(raw[:, 3])
        s = np.exp(logs)
        c, si = np.cos(th), np.sin(th)
        f = feats
        tf = np.stack([s * (c * f[:, 0] - si * f[:, 1]) + tx, s * (si * f[:, 0] + c * f[:, 1]) + ty, s * f[:, 2],
                       s * (c * f[:, 3] - si * f[:, 4]), s * (si * f[:, 3] + c * f[:, 4]), f[:, 5], f[:, 6]], -1)
        e = _run(self.mlp, tf)
        h = _run(self.body, e)
        K, S, eps = n + 1, self.cfg.n_slots, self.cfg.eps
        allh = h @ self.head_w.T + self.head_b
        out = {k: allh[:, a:b].reshape(K, S, -1) for k, (a, b) in self.head_cols.items()}
        logits = np.where(self.dir_mask[None], out["w_dir"], -np.inf)
        p = {
            "amplitude": _softplus(out["amplitude"][..., 0]) + eps,
            "decay": _softplus(out["decay"][..., 0]) + eps,
            "range": _softplus(out["range"][..., 0]) + eps,
            "gate": _sigmoid(out["gate"][..., 0]),
            "sign": np.tanh(out["sign"][..., 0]),
            "w_dir": _softmax(logits),
            "w_ker": _softmax(out["w_ker"]),
            "p": _sigmoid(out["p"][..., 0]) * 4.5 + 0.5,
            "sigma": _sigmoid(out["sigma"][..., 0]) * 9.9 + 0.1,
            "dtheta": np.tanh(out["dtheta"][..., 0]) * (math.pi / 6),
            "ds": np.exp(np.tanh(out["ds"][..., 0]) * math.log(2.0)),
        }
        if not self.cfg.frame_heads:
            p["dtheta"] = np.zeros_like(p["dtheta"])
            p["ds"] = np.ones_like(p["ds"])
        mask = None
        if self.cfg.gating != "dense":
            mean_gate = p["gate"].mean(0)
            idx = np.argsort(-mean_gate, kind="stable")[: self.cfg.top_k]
            mask = np.zeros_like(mean_gate)
            mask[idx] = 1.0
            mask = np.broadcast_to(mask[None], p["gate"].shape)
        return p, mask

    def check(self, model, tol: float = 1e-9) -> bool:
        """Agreement with the torch model on a few probe scenes (relative, per parameter)."""
        rng = np.random.default_rng(0)
        with torch.no_grad():
            for k in (0, 1, 3):
                obs = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(0.1, 0.4, k)])
                goal = rng.uniform(-1, 1, 2)
                tp = model.slot_params(torch.as_tensor(obs, dtype=torch.float64),
                                       torch.as_tensor(goal, dtype=torch.float64))
                tm = model.gate_mask(tp)
                npp, nm = self(obs, goal)
                for name, v in npp.items():
                    ref = tp[name].double().numpy()
                    if ref.shape != v.shape or not np.allclose(v, ref, rtol=tol, atol=tol):
                        return False
                if (tm is None) != (nm is None) or (tm is not None and not np.array_equal(tm.numpy(), nm)):
                    return False
        return True
