"""Homotopy classes of paths among discs: which side of each obstacle a path passes.

Two paths with the same endpoints pass every disc on the same side when, for each disc centre c, the
angles they sweep around c are equal: the loop "one path, then the other reversed" winds around c
θ_a(c) − θ_b(c) = 2π·n times, and n = 0 for every disc is the homology class (the h-signature) that
local planners use for the side of an obstacle. ``winding_angles`` computes θ(c) for many centres at
once; ``same_class`` compares two paths; ``sides`` gives, per disc, +1 when a path passes it
counter-clockwise as seen from the disc (the disc on its right), −1 when clockwise.
"""
from __future__ import annotations

import numpy as np


def winding_angles(path: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """θ(c) per centre (C,): the total signed angle the polyline (N,2) sweeps as seen from c (radians)."""
    p = np.asarray(path, float).reshape(-1, 2)
    c = np.asarray(centres, float).reshape(-1, 2)
    if len(p) < 2 or len(c) == 0:
        return np.zeros(len(c))
    u = p[None, :-1, :] - c[:, None, :]          # (C, N-1, 2) from each centre to each segment's start
    v = p[None, 1:, :] - c[:, None, :]
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = np.einsum("cnk,cnk->cn", u, v)
    return np.arctan2(cross, dot).sum(axis=1)


def same_class(a: np.ndarray, b: np.ndarray, discs: np.ndarray) -> bool:
    """True when polylines a and b (same endpoints) pass every disc (N,3) on the same side."""
    centres = np.asarray(discs, float).reshape(-1, 3)[:, :2]
    return bool(np.all(np.abs(winding_angles(a, centres) - winding_angles(b, centres)) < np.pi))


def sides(path: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Per disc (N,3): +1 when the path sweeps a positive angle around its centre (passes it counter-
    clockwise), −1 when negative, 0 when the sweep is exactly 0."""
    centres = np.asarray(discs, float).reshape(-1, 3)[:, :2]
    return np.sign(winding_angles(path, centres)).astype(int)
