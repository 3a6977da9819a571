"""Encoder + Router of Alg. 1 compiled, ending in the Composer's per-scene tables (``SceneTables``).

``metric.model`` (torch) is the reference: ``Encoder`` (RefParamHead, Sim2Trans, MLP 128→128→16)
and ``Router`` (body 16→64→64, 11 heads with the paper's output ranges). ``scene_tables`` runs
the same layers on a scene's keypoint features (``metric.features``) in one compiled call
(~0.04 ms against ~0.3 ms of torch dispatch) and turns the slot parameters straight into the
tables ``metric.composer_kernel`` reads. It covers the stock layout with dense gating;
``CompiledRouter.check`` compares its field with the torch model's when a planner is built
(``metric.field`` uses torch whenever they differ or the layout is another).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from ..compile import njit, njit_fast
from .composer_kernel import SceneTables
from .fexp import fexp
from .features import goal_scale, keypoint_features
from .model import AMP_LOG_MAX, AMP_SOFTNESS, GOAL_RANGE_MAX, GOAL_REACH


@njit_fast
def _bias_silu(y, b, silu):
    """y += b row by row, then SiLU when ``silu``, in place (``fexp``: vectorised, a few ulps)."""
    for i in range(y.shape[0]):
        for j in range(y.shape[1]):
            v = y[i, j] + b[j]
            y[i, j] = v / (1.0 + fexp(-v)) if silu else v


@njit
def _dense(x, w, b, silu):
    """x @ w.T + b, then SiLU when ``silu``."""
    y = x @ w.T
    _bias_silu(y, b, silu)
    return y


@njit
def _softplus(x):
    return x if x > 20.0 else math.log1p(math.exp(x))


@njit
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit
def scene_tables(f, radii, r1w, r1b, r2w, r2b, m1w, m1b, m2w, m2b, m3w, m3b, b1w, b1b, b2w, b2b, hw, hb,
                 dir_mask, eps, frame_heads, amp_exp, goal_local, scale):
    """Encoder + Router on keypoint features f (K, 7) (obstacles, then the goal keypoint), then the
    Composer tables (wg, wo, hp, cg, co, blend) of ``SceneTables``; ``radii`` (K-1,) are the obstacles'.

    Layout: frame head 7-h-4, MLP 7-h-h-e, body e-h-h (SiLU between), the 11 heads stacked in ``hw``
    in Router.HEADS order; outputs mapped to the paper's ranges exactly as ``Router.forward``, with its
    options ``amp_exp`` (amplitude="exp") and ``goal_local`` (goal="local", ranges times ``scale``)."""
    K, S = f.shape[0], dir_mask.shape[0]
    n = K - 1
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
    live = np.zeros(3, dtype=np.bool_)
    for k in range(K):
        r = 0
        obstacle_row = goal_local and k < n
        for s in range(S):
            if amp_exp:
                amp = math.exp(AMP_LOG_MAX * math.tanh(out[k, s] / AMP_SOFTNESS))
            else:
                amp = _softplus(out[k, s]) + eps
            decay = _softplus(out[k, S + s]) + eps
            if goal_local:
                rng = (GOAL_RANGE_MAX * _sigmoid(out[k, 2 * S + s]) + eps) * scale
            else:
                rng = _softplus(out[k, 2 * S + s]) + eps
            gate = _sigmoid(out[k, 3 * S + s]) if not (goal_local and n == 0) else 0.0
            sign = math.tanh(out[k, 4 * S + s])
            mx = -np.inf
            for d in range(3):
                if (dir_mask[s, d] and not (obstacle_row and d == 0)) or (obstacle_row and d == 1):
                    live[d] = True
                    mx = max(mx, out[k, 5 * S + 3 * s + d])
                else:
                    live[d] = False
            tot = 0.0
            for d in range(3):
                wdir[d] = math.exp(out[k, 5 * S + 3 * s + d] - mx) if live[d] else 0.0
                tot += wdir[d]
            for d in range(3):
                wdir[d] /= tot
            a0, a1 = out[k, 8 * S + 2 * s], out[k, 8 * S + 2 * s + 1]
            if obstacle_row:
                wk0, wk1 = 0.0, 1.0
            else:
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
            r_obs = r_goal if k == n else radii[k] * ds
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


def _layers(seq: nn.Sequential) -> list:
    """Linear / SiLU layers as [(W, b) float64 arrays | "silu"]; TypeError for any other layer."""
    out = []
    for layer in seq:
        if isinstance(layer, nn.Linear):
            b = layer.bias if layer.bias is not None else torch.zeros(layer.out_features)
            out.append((np.ascontiguousarray(layer.weight.detach().double().numpy()),
                        np.ascontiguousarray(b.detach().double().numpy())))
        elif isinstance(layer, nn.SiLU):
            out.append("silu")
        else:
            raise TypeError(f"unsupported layer {type(layer).__name__}")
    return out


class CompiledRouter:
    """A stock MetricNet's Encoder + Router weights for ``scene_tables``; ``usable`` says whether its layout fits."""

    def __init__(self, model):
        self.usable = False
        try:
            enc, rt = model.encoder, model.router
            (r1w, r1b), s1, (r2w, r2b) = _layers(enc.ref_head)
            (m1w, m1b), s2, (m2w, m2b), s3, (m3w, m3b) = _layers(enc.mlp)
            (b1w, b1b), s4, (b2w, b2b), s5 = _layers(rt.body)
            heads = [_layers([rt.heads[k]])[0] for k in type(rt).HEADS]
        except (TypeError, ValueError, AttributeError, KeyError):
            return
        cfg = model.cfg
        if (s1, s2, s3, s4, s5) != ("silu",) * 5 or cfg.gating != "dense" or cfg.n_slots != 9 or r1w.shape[1] != 7:
            return
        self.features, self.goal_local = cfg.features, cfg.goal == "local"
        self.args = (r1w, r1b, r2w, r2b, m1w, m1b, m2w, m2b, m3w, m3b, b1w, b1b, b2w, b2b,
                     np.ascontiguousarray(np.concatenate([w for w, _ in heads], 0)),
                     np.ascontiguousarray(np.concatenate([b for _, b in heads], 0)),
                     np.ascontiguousarray(model.dir_mask.detach().cpu().numpy(), dtype=np.bool_),
                     float(cfg.eps), bool(cfg.frame_heads), cfg.amplitude == "exp", cfg.goal == "local")
        self.usable = True

    def __call__(self, obstacles, goal) -> SceneTables:
        obs = np.ascontiguousarray(obstacles, dtype=np.float64).reshape(-1, 3)
        g = np.ascontiguousarray(goal, dtype=np.float64).reshape(2)
        wg, wo, hp, cg, co, blend = scene_tables(keypoint_features(obs, g, self.features),
                                                 np.ascontiguousarray(obs[:, 2]), *self.args, goal_scale(obs))
        reach = GOAL_REACH * goal_scale(obs) if self.goal_local else 0.0
        return SceneTables(wg, wo, hp, cg, co, blend, np.concatenate([obs[:, :2], g[None]], 0), g, reach)
