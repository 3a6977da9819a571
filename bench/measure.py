"""Timing, verification and statistics shared by every section of the bench."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from metric_planner_ros.core.world.exact import shortest_path
from metric_planner_ros.core.world.geometry import polyline_clearance, polyline_length

STAGES = ("field", "graph", "search", "refine", "verify")


def median(xs) -> float:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.median(xs)) if xs else math.nan


def p90(xs) -> float:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.percentile(xs, 90)) if xs else math.nan


_EXACT: dict[bytes, float] = {}


def exact_length(scene) -> float:
    """Length of the exact shortest collision-free path (core.exact), cached per scene."""
    key = scene.key() + np.asarray(scene.start, float).tobytes()
    if key not in _EXACT:
        _EXACT[key] = float(shortest_path(scene.start, scene.goal, scene.obstacles, scene.bounds)[0])
    return _EXACT[key]


@dataclass
class Check:
    """Verification of one returned path against the exact discs (the same test for every planner)."""

    verified: bool = True      # the check ran (always, for every path that is reported)
    returned: bool = False     # the planner returned a path
    free: bool = False         # collision-free vs exact discs, inside bounds, joins start and goal
    clearance: float = -math.inf
    length: float = math.inf
    ratio: float = math.nan    # length / exact shortest length


def verify(scene, path: np.ndarray) -> Check:
    path = np.asarray(path, float).reshape(-1, 2)
    if len(path) < 2:
        return Check()
    xmin, xmax, ymin, ymax = scene.bounds
    tol = 1e-9
    inside = bool(np.all((path[:, 0] >= xmin - tol) & (path[:, 0] <= xmax + tol)
                         & (path[:, 1] >= ymin - tol) & (path[:, 1] <= ymax + tol)))
    ends = bool(np.allclose(path[0], scene.start, atol=1e-9) and np.allclose(path[-1], scene.goal, atol=1e-9))
    clear = polyline_clearance(path, scene.obstacles)
    length = polyline_length(path)
    ref = exact_length(scene)
    return Check(True, True, bool(inside and ends and clear > 0), clear, length,
                 length / ref if math.isfinite(ref) and ref > 0 else math.nan)


@dataclass
class Runs:
    """All runs of one planner (method) on one scene."""

    times: list = field(default_factory=list)      # ms, wall time of each call
    checks: list = field(default_factory=list)     # one Check per run
    stages: dict = field(default_factory=dict)     # stage -> list of ms (ours only)
    cpu: list = field(default_factory=list)        # ms, CPU time of the calling thread (less load-sensitive)

    def add(self, ms: float, check: Check, stages: dict | None = None, cpu: float = math.nan):
        self.times.append(ms)
        self.cpu.append(cpu)
        self.checks.append(check)
        for k, v in (stages or {}).items():
            self.stages.setdefault(k, []).append(v)

    def to_dict(self) -> dict:
        return {"times": self.times, "stages": self.stages,
                "checks": [c.__dict__ for c in self.checks]}


def summarise(per_scene: dict[str, Runs]) -> dict:
    """Suite-level figures of one method: every run of every scene pooled."""
    times = [t for r in per_scene.values() for t in r.times]
    checks = [c for r in per_scene.values() for c in r.checks]
    ok = [c for c in checks if c.free]
    stages = {}
    for r in per_scene.values():
        for k, v in r.stages.items():
            stages.setdefault(k, []).extend(v)
    return {
        "runs": len(checks), "verified": sum(c.verified for c in checks),
        "returned": sum(c.returned for c in checks), "free": len(ok),
        "success_rate": len(ok) / len(checks) if checks else math.nan,
        "median_ms": median(times), "p90_ms": p90(times),
        "median_cpu_ms": median([t for r in per_scene.values() for t in r.cpu]),
        "median_ratio": median([c.ratio for c in ok]), "p90_ratio": p90([c.ratio for c in ok]),
        "max_ratio": max([c.ratio for c in ok], default=math.nan),
        "min_clearance": min([c.clearance for c in checks if c.returned], default=math.nan),
        "stages": {k: {"median": median(v), "p90": p90(v)} for k, v in stages.items()},
    }


def pair_ratios(ours: dict[str, Runs], peer: dict[str, Runs], attr: str = "times") -> dict:
    """ours/peer time ratio per scene (median of ours / median of peer, same run), then summarised.

    ``attr`` "times" pairs wall times, "cpu" the CPU times of the calling thread.
    """
    def med(r):
        return median(getattr(r, attr))
    r = [med(ours[s]) / med(peer[s]) for s in ours if s in peer and med(peer[s]) > 0]
    r = [x for x in r if math.isfinite(x)]
    return {"median": median(r), "min": min(r, default=math.nan), "max": max(r, default=math.nan), "n": len(r)}


def timed(fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, (time.perf_counter() - t0) * 1e3
