"""The crossing scenario of issue 13: a disc crosses the start–goal line while the planner replans at a fixed rate.

``crossing_run`` moves one disc (radius ``radius``) at ``speed`` m/s across the straight start–goal
segment, perpendicular to it through its midpoint, and replans at ``rate`` Hz, either naively (the
cheapest path of every scene: ``MetricPlanner.plan``) or with ``plan.consistency.ConsistentPlanner``.
It counts the *flips*: consecutive plans that pass the moving disc on opposite sides (``plan.homotopy``),
and checks every plan against the discs of the scene it was planned on.

``crossing_map_run`` is the same crossing on a map (issue 18): a walled room with two pillars, the moving
disc an obstacle on top of it (``extra_discs``), a robot radius, each scene a fresh preparation.

    python -m metric_planner_ros.core.research.crossing [--rate 20] [--speed 0.2] [--map] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

import numpy as np

from ..plan.consistency import ConsistentPlanner
from ..plan.homotopy import sides
from ..world.geometry import polyline_clearance
from ..world.scene import Scene


def crossing_scenes(rate: float = 20.0, speed: float = 0.2, radius: float = 0.3, travel: float = 1.6,
                    start=(-1.2, -1.2), goal=(1.2, 1.2), static=((-0.6, 0.5, 0.2), (0.7, -0.4, 0.15)),
                    jitter: float = 0.0, seed: int = 0):
    """The scenes of one crossing: the moving disc first, then the static ones; it travels ``travel`` metres
    centred on the segment's midpoint, ``speed / rate`` metres per scene. ``jitter`` > 0: its observed
    centre gets seeded Gaussian noise of that standard deviation (metres), as a tracker's would."""
    rng = np.random.default_rng(seed)
    s, g = np.asarray(start, float), np.asarray(goal, float)
    d = (g - s) / np.linalg.norm(g - s)
    normal = np.array([d[1], -d[0]])
    mid = 0.5 * (s + g)
    steps = int(round(travel / (speed / rate))) + 1
    lo = np.minimum(s, g) - 0.3
    hi = np.maximum(s, g) + 0.3
    bounds = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    for k in range(steps):
        c = mid + normal * (-0.5 * travel + k * speed / rate) + (rng.normal(0.0, jitter, 2) if jitter > 0 else 0.0)
        obs = np.vstack([[c[0], c[1], radius], np.asarray(static, float).reshape(-1, 3)])
        yield Scene(name=f"crossing-{k}", bounds=bounds, start=s, goal=g, obstacles=obs)


def crossing_room(resolution: float = 0.05):
    """The map of ``crossing_map_run``: a 4 m x 4 m room (a 0.1 m wall), pillars of 0.3 m at (-0.6, 0.5) and
    (0.7, -0.4), centred on (0, 0) like the disc scenario."""
    from ..world.occupancy import OccupancyMap
    n = int(round(4.0 / resolution))
    occ = np.zeros((n, n), np.int8)
    w = max(1, int(round(0.1 / resolution)))
    occ[:w], occ[-w:], occ[:, :w], occ[:, -w:] = 100, 100, 100, 100
    ii, jj = np.mgrid[0:n, 0:n]
    for cx, cy, r in ((-0.6, 0.5, 0.15), (0.7, -0.4, 0.15)):
        x, y = -2.0 + (jj + 0.5) * resolution, -2.0 + (ii + 0.5) * resolution
        occ[(x - cx) ** 2 + (y - cy) ** 2 <= r * r] = 100
    return OccupancyMap(occ, resolution, (-2.0, -2.0, 0.0))


def crossing_map_run(planner, consistent: bool, switch_margin: float = 0.05, robot_radius: float = 0.15,
                     **scene_kw) -> dict:
    """``crossing_run`` on ``crossing_room``: each scene's moving disc on top of the map (its static discs are
    the pillars, here cells); every plan is checked exactly against the cells and the moving disc."""
    from ..plan.map_refine import path_clearance as _clearance
    room = crossing_room()
    replanner = ConsistentPlanner(planner, switch_margin) if consistent else None
    side_seq, costs, failures, collisions, how = [], [], 0, 0, []
    for scene in crossing_scenes(**{"static": (), **scene_kw}):
        moving = scene.obstacles[:1]
        prep = planner.prepare_map(room, robot_radius=robot_radius, extra_discs=moving)
        res = (replanner.plan_map(prep, scene.start, scene.goal) if consistent
               else planner.plan_map(prep, scene.start, scene.goal))
        if not res.success:
            failures += 1
            continue
        if _clearance(prep, res.path) <= 0:
            collisions += 1
        side_seq.append(int(sides(res.path, moving)[0]))
        costs.append(res.cost)
        how.append(res.homotopy or "naive")
    flips = int(sum(a != b for a, b in zip(side_seq, side_seq[1:])))
    return {"mode": f"consistent (switch_margin {switch_margin})" if consistent else "naive", "plans": len(side_seq),
            "flips": flips, "failures": failures, "collisions": collisions, "sides": side_seq, "costs": costs,
            "homotopy": {k: how.count(k) for k in sorted(set(how))}}


def crossing_run(planner, consistent: bool, switch_margin: float = 0.05, **scene_kw) -> dict:
    """Replan every scene of ``crossing_scenes``; flips of side of the moving disc, failures, collisions, costs."""
    replanner = ConsistentPlanner(planner, switch_margin) if consistent else None
    side_seq, costs, failures, collisions, how = [], [], 0, 0, []
    planner.clear_cache()
    for scene in crossing_scenes(**scene_kw):
        res = replanner.plan(scene) if consistent else planner.plan(scene)
        if not res.success:
            failures += 1
            continue
        if polyline_clearance(res.path, scene.obstacles) <= 0:
            collisions += 1
        side_seq.append(int(sides(res.path, scene.obstacles[:1])[0]))
        costs.append(res.cost)
        how.append(res.homotopy or "naive")
    flips = int(sum(a != b for a, b in zip(side_seq, side_seq[1:])))
    return {"mode": f"consistent (switch_margin {switch_margin})" if consistent else "naive", "plans": len(side_seq),
            "flips": flips, "failures": failures, "collisions": collisions, "sides": side_seq, "costs": costs,
            "homotopy": {k: how.count(k) for k in sorted(set(how))}}


def main(argv: Sequence[str] | None = None) -> int:
    from ..plan.planner import MetricPlanner
    ap = argparse.ArgumentParser(prog="python -m metric_planner_ros.core.research.crossing", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=20.0, help="replans per second (default 20)")
    ap.add_argument("--speed", type=float, default=0.2, help="speed of the moving disc, m/s (default 0.2)")
    ap.add_argument("--switch-margin", type=float, default=0.05)
    ap.add_argument("--jitter", type=float, nargs="+", default=[0.0, 0.02],
                    help="noise (m) on the moving disc's observed centre; one pair of runs per value (default 0 0.02)")
    ap.add_argument("--weights", default=None, help="a checkpoint (default: the shipped weights)")
    ap.add_argument("--map", action="store_true", help="the crossing on a map (crossing_map_run)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    planner = MetricPlanner.load(args.weights)
    run = crossing_map_run if args.map else crossing_run
    runs = [dict(run(planner, c, args.switch_margin, rate=args.rate, speed=args.speed, jitter=j), jitter=j)
            for j in args.jitter for c in (False, True)]
    if args.json:
        print(json.dumps([{k: v for k, v in r.items() if k not in ("sides", "costs")} for r in runs], indent=1))
    else:
        for r in runs:
            print(f"jitter {r['jitter']:.3f} m, {r['mode']:>30}: {r['plans']} plans, {r['flips']} flips of side, "
                  f"{r['failures']} failures, {r['collisions']} collisions, {r['homotopy']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
