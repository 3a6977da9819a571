"""Keypoint features: what the Encoder of Alg. 1 reads about each keypoint (one implementation, numpy).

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

import numpy as np

FEAT_DIM = 7
FEATURE_KINDS = ("absolute", "local")
GAP_MIN, GAP_REACH = -1.0, 4.0    # gaps in units of the radius: clipped below; no weight beyond GAP_REACH
LOG_RATIO_CLIP = 3.0
_BRUTE_FORCE = 512                # up to this many discs all pairs are summed; beyond, a k-d tree finds them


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
    if n <= _BRUTE_FORCE:           # every ordered pair: rows k, columns j
        rows, cols = np.divmod(np.arange(n * n), n)
    else:
        rows, cols = _pairs_within_reach(obs)
    r = obs[rows, 2]
    d = np.hypot(obs[cols, 0] - obs[rows, 0], obs[cols, 1] - obs[rows, 1])
    g = np.maximum((d - obs[cols, 2] - r) / r, GAP_MIN)
    w = np.where(rows != cols, np.maximum(np.exp(-g) - np.exp(-GAP_REACH), 0.0), 0.0)   # not its own neighbour
    lam = np.clip(np.log(obs[cols, 2] / r), -LOG_RATIO_CLIP, LOG_RATIO_CLIP)
    return np.stack([np.bincount(rows, weights=v, minlength=n) for v in (w, w * lam, w * w, w * g)], -1)


def _pairs_within_reach(obs: np.ndarray):
    """(k, j) index pairs (k == j included) with |c_j - c_k| < r_k (1 + GAP_REACH) + r_j, i.e. every pair that
    can carry weight: k-d trees of the discs grouped by radius (within a factor 2), one sparse distance query
    per pair of groups with that pair's largest reach, so a few large discs do not widen every query."""
    from scipy.spatial import cKDTree
    r = obs[:, 2]
    group = np.floor(np.log2(r / r.min())).astype(np.intp)
    members = [np.flatnonzero(group == g) for g in np.unique(group)]
    trees = [cKDTree(obs[m, :2]) for m in members]
    rows, cols = [], []
    for mk, tk in zip(members, trees):
        for mj, tj in zip(members, trees):
            reach = r[mk].max() * (1.0 + GAP_REACH) + r[mj].max()
            pairs = tk.sparse_distance_matrix(tj, reach, output_type="ndarray")
            k, j = mk[pairs["i"]], mj[pairs["j"]]
            keep = pairs["v"] < r[k] * (1.0 + GAP_REACH) + r[j]
            rows.append(k[keep])
            cols.append(j[keep])
    return np.concatenate(rows), np.concatenate(cols)
