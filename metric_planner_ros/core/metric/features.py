"""Keypoint features: what the Encoder of Alg. 1 reads about each keypoint (numpy; the neighbour sums of many discs
compiled).

Both the torch network (``metric.model``) and the compiled Encoder + Router
(``metric.router_kernel``) take their input from here, so a change of features is made once.
Two kinds (``ModelConfig.features``), 7 numbers per keypoint, obstacles first, the goal keypoint last:

* ``absolute`` (the paper's reading): position, radius, offset to the goal, is_obstacle, is_goal;
* ``local`` (invariant): an obstacle sees only itself and its neighbours, in units of its own radius,
  and not the goal: (Σ wⱼ, Σ wⱼ λⱼ, log(r/ℓ), Σ wⱼ², Σ wⱼ gⱼ, 1, 0). For another disc j, gⱼ is the
  rim-to-rim gap over r (clipped below at -1), wⱼ = max(e^{-gⱼ} - e^{-4}, 0) its weight (0 beyond a
  gap of 4 r), λⱼ = log(rⱼ/r) clipped to ±3, and ℓ the scene's median radius (``goal_scale``; log
  clipped to ±3). Sums over the other discs are continuous in the scene and do not depend on the
  order of the discs. The goal keypoint is (0, 0, 0, 0, 0, 0, 1). Every number is unchanged when
  the whole scene is rotated, translated or uniformly scaled, and no obstacle's features depend on
  the goal, so a map's obstacle terms can be reused for every goal.
"""
from __future__ import annotations

import math

import numpy as np

from ..compile import njit

FEAT_DIM = 7
FEATURE_KINDS = ("absolute", "local")
GAP_MIN, GAP_REACH = -1.0, 4.0    # gaps in units of the radius: clipped below; no weight beyond GAP_REACH
LOG_RATIO_CLIP = 3.0
_BRUTE_FORCE = 512                # up to this many discs all pairs are summed; beyond, uniform bins find them


def goal_scale(obstacles) -> float:
    """The scene's length scale ℓ: the median obstacle radius (1.0 without obstacles)."""
    r = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)[:, 2]
    return float(np.median(r)) if len(r) else 1.0


def keypoint_features(obstacles, goal, kind: str = "absolute") -> np.ndarray:
    """(K = N + 1, 7) float64 features of the ``kind`` of the module docstring; the goal keypoint last."""
    obs = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    n = len(obs)
    f = np.zeros((n + 1, FEAT_DIM))
    f[:n, 5] = 1.0
    f[n, 6] = 1.0
    if kind == "absolute":
        f[:n, :3] = obs
        f[:n, 3:5] = g[None] - obs[:, :2]
        f[n, :2] = g
    elif kind == "local":
        if n:
            f[:n, [0, 1, 3, 4]] = neighbour_sums(obs)
            f[:n, 2] = np.clip(np.log(obs[:, 2] / goal_scale(obs)), -LOG_RATIO_CLIP, LOG_RATIO_CLIP)
    else:
        raise ValueError(f"feature kind must be one of {FEATURE_KINDS}, got {kind!r}")
    return f


def neighbour_sums(obs: np.ndarray) -> np.ndarray:
    """Per disc (N, 4): Σ wⱼ, Σ wⱼ λⱼ, Σ wⱼ², Σ wⱼ gⱼ over the other discs (see the module docstring)."""
    n = len(obs)
    if n < 2:
        return np.zeros((n, 4))
    if n > _BRUTE_FORCE:
        return _binned_neighbour_sums(np.ascontiguousarray(obs, dtype=np.float64))
    rows, cols = np.divmod(np.arange(n * n), n)     # every ordered pair: rows k, columns j
    r = obs[rows, 2]
    d = np.hypot(obs[cols, 0] - obs[rows, 0], obs[cols, 1] - obs[rows, 1])
    g = np.maximum((d - obs[cols, 2] - r) / r, GAP_MIN)
    w = np.where(rows != cols, np.maximum(np.exp(-g) - np.exp(-GAP_REACH), 0.0), 0.0)   # not its own neighbour
    lam = np.clip(np.log(obs[cols, 2] / r), -LOG_RATIO_CLIP, LOG_RATIO_CLIP)
    return np.stack([np.bincount(rows, weights=v, minlength=n) for v in (w, w * lam, w * w, w * g)], -1)


@njit
def _binned_neighbour_sums(obs):
    """``neighbour_sums`` of many discs (compiled): the discs in uniform bins of side a median reach, and for each
    disc k only the discs j of the bins within r_k (1 + GAP_REACH) + max r (every disc that can carry weight:
    w = 0 once |c_j - c_k| >= r_k (1 + GAP_REACH) + r_j). The same terms as the all-pairs sums (test_equivariance),
    summed in another order."""
    n = obs.shape[0]
    x0, y0, r_max = obs[0, 0], obs[0, 1], obs[0, 2]
    x1, y1 = x0, y0
    for i in range(n):
        x0, x1 = min(x0, obs[i, 0]), max(x1, obs[i, 0])
        y0, y1 = min(y0, obs[i, 1]), max(y1, obs[i, 1])
        r_max = max(r_max, obs[i, 2])
    cell = 2.0 * (1.0 + GAP_REACH) * np.median(obs[:, 2])
    nbx = min(int((x1 - x0) / cell) + 1, 4096)
    nby = min(int((y1 - y0) / cell) + 1, 4096)
    cell = max((x1 - x0) / nbx, (y1 - y0) / nby, 1e-12) * (1.0 + 1e-12)    # at most 4096 bins a side
    bx = np.minimum(((obs[:, 0] - x0) / cell).astype(np.int64), nbx - 1)
    by = np.minimum(((obs[:, 1] - y0) / cell).astype(np.int64), nby - 1)
    ptr = np.zeros(nbx * nby + 1, dtype=np.int64)
    for i in range(n):
        ptr[by[i] * nbx + bx[i] + 1] += 1
    for q in range(nbx * nby):
        ptr[q + 1] += ptr[q]
    fill = ptr[:-1].copy()
    idx = np.empty(n, dtype=np.int64)
    for i in range(n):
        q = by[i] * nbx + bx[i]
        idx[fill[q]] = i
        fill[q] += 1
    floor = math.exp(-GAP_REACH)
    logr = np.log(obs[:, 2])
    out = np.zeros((n, 4))
    for k in range(n):
        xk, yk, rk = obs[k, 0], obs[k, 1], obs[k, 2]
        span = int((rk * (1.0 + GAP_REACH) + r_max) / cell) + 1
        s0, s1 = max(bx[k] - span, 0), min(bx[k] + span, nbx - 1)
        t0, t1 = max(by[k] - span, 0), min(by[k] + span, nby - 1)
        for t in range(t0, t1 + 1):
            for q in range(t * nbx + s0, t * nbx + s1 + 1):
                for e in range(ptr[q], ptr[q + 1]):
                    j = idx[e]
                    rj = obs[j, 2]
                    dx, dy = obs[j, 0] - xk, obs[j, 1] - yk
                    reach = rk * (1.0 + GAP_REACH) + rj
                    if j == k or not dx * dx + dy * dy < reach * reach:
                        continue
                    g = max((math.sqrt(dx * dx + dy * dy) - rj - rk) / rk, GAP_MIN)
                    w = max(math.exp(-g) - floor, 0.0)
                    lam = min(max(logr[j] - logr[k], -LOG_RATIO_CLIP), LOG_RATIO_CLIP)
                    out[k, 0] += w
                    out[k, 1] += w * lam
                    out[k, 2] += w * w
                    out[k, 3] += w * g
    return out


