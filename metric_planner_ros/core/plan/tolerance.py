"""Goal tolerance (GetPlan semantics): move an obstructed goal to the nearest free point within a distance."""
from __future__ import annotations

import numpy as np

from ..world.scene import inside_bounds, occupied_by


def relax_goal(goal: np.ndarray, discs: np.ndarray, bounds, tolerance: float, margin: float) -> np.ndarray | None:
    """Nearest free point within ``tolerance`` of an obstructed goal, else None.

    Candidates: the radial projection of the goal onto each disc's rim (just outside, by ``margin``),
    and 16 rings of 72 points round the goal; the nearest one inside the bounds and outside every
    disc (grown by ``margin``) wins.
    """
    if tolerance <= 0:
        return None
    cands = []
    for x, y, r in discs:
        v = goal - np.array([x, y])
        n = np.hypot(*v)
        u = v / n if n > 1e-12 else np.array([1.0, 0.0])
        cands.append(np.array([x, y]) + u * (r + 1e-6 + margin))
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    for rad in np.linspace(tolerance / 16, tolerance, 16):
        cands.extend(goal + rad * np.stack([np.cos(ang), np.sin(ang)], -1))
    cands = np.array(cands)
    d = np.hypot(*(cands - goal).T)
    for i in np.argsort(d):
        p = cands[i]
        if d[i] <= tolerance and inside_bounds(p, bounds) and len(occupied_by(p, discs, margin)) == 0:
            return p
    return None
