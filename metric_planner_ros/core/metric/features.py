"""Keypoint features: what the Encoder of Alg. 1 reads about each keypoint (one implementation, numpy).

Both the torch network (``metric.model``) and the compiled Encoder + Router
(``metric.router_kernel``) take their input from here, so a change of features is made once.
"""
from __future__ import annotations

import numpy as np

FEAT_DIM = 7  # per keypoint: position (x, y), radius, offset to the goal (x, y), is_obstacle, is_goal


def keypoint_features(obstacles, goal) -> np.ndarray:
    """(K = N + 1, 7) float64: position, radius, offset to goal, is_obstacle, is_goal; the goal keypoint last.

    Obstacle k: (x_k, y_k, r_k, g_x - x_k, g_y - y_k, 1, 0); the goal: (g_x, g_y, 0, 0, 0, 0, 1).
    """
    obs = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    n = len(obs)
    f = np.zeros((n + 1, FEAT_DIM))
    f[:n, :3] = obs
    f[:n, 3:5] = g[None] - obs[:, :2]
    f[:n, 5] = 1.0
    f[n, :2] = g
    f[n, 6] = 1.0
    return f
