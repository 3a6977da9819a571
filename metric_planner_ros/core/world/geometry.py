"""Exact disc geometry: segment/polyline clearance against discs (x, y, r). Vectorised numpy."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["segment_point_distance", "segments_clearance", "polyline_clearance", "polyline_length", "inflate",
           "resample_polyline"]


def segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b]; all (..., 2), broadcasting."""
    ab = b - a
    ap = p - a
    den = np.sum(ab * ab, -1)
    t = np.where(den > 0, np.sum(ap * ab, -1) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.hypot(p[..., 0] - q[..., 0], p[..., 1] - q[..., 1])


def segments_clearance(a: np.ndarray, b: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Per segment (E,), the exact minimum over discs of (distance to centre - radius); +inf if no discs."""
    a = np.asarray(a, float).reshape(-1, 2)
    b = np.asarray(b, float).reshape(-1, 2)
    discs = np.asarray(discs, float).reshape(-1, 3)
    out = np.full(len(a), math.inf)
    if len(discs) and len(a) * len(discs) <= 1 << 18:   # all pairs at once (same formula, same minimum)
        d = segment_point_distance(a[:, None], b[:, None], discs[None, :, :2]) - discs[None, :, 2]
        return np.minimum(out, d.min(1))
    for x, y, r in discs:
        np.minimum(out, segment_point_distance(a, b, np.array([x, y])) - r, out=out)
    return out


def polyline_clearance(path: np.ndarray, discs: np.ndarray) -> float:
    """Exact minimum distance from a polyline (N,2) to the disc rims; negative when it penetrates."""
    path = np.asarray(path, float).reshape(-1, 2)
    discs = np.asarray(discs, float).reshape(-1, 3)
    if len(discs) == 0 or len(path) == 0:
        return math.inf
    if len(path) == 1:
        return float(np.min(np.hypot(discs[:, 0] - path[0, 0], discs[:, 1] - path[0, 1]) - discs[:, 2]))
    return float(np.min(segments_clearance(path[:-1], path[1:], discs)))


def polyline_length(path: np.ndarray) -> float:
    """Euclidean length of a polyline (N,2)."""
    path = np.asarray(path, float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0


def inflate(discs: np.ndarray, robot_radius: float) -> np.ndarray:
    """Discs with radii grown by the robot radius (planning and checking use the same discs)."""
    d = np.array(discs, float).reshape(-1, 3)
    d[:, 2] += robot_radius
    return d


def resample_polyline(path: np.ndarray, n: int) -> np.ndarray:
    """n points evenly spaced by arc length along a polyline (endpoints kept)."""
    path = np.asarray(path, float).reshape(-1, 2)
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(path[:1], n, 0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], -1)
