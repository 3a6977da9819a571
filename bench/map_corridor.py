"""The search's block corridor against the whole graph: how often it returns the shortest path's cost.

    python -m bench.map_corridor [--settings 0.02:2,0.1:3] [--cost-weight 0] [--seeds 100,101,102] [--queries 25]
    python -m bench.map_corridor --large [--settings 0.02:2,0:2] [--queries 25]

Per map kind (rooms, corridors, doorways, warehouse, blobs), seed and resolution (0.05 and 0.025 m; seed s: a
(300 + 150 (s mod 3)) × 0.8 of it cell map of ``research.maps.generate``), and Nav2's sandbox map
(``config/maps/tb3_sandbox.yaml``, cramped: inflation costs nearly everywhere), robot radius 0.2 m: random pairs of
connected graph nodes, each searched as ``plan_map`` searches (from the goal, on the field with the goal's windowed
term and with ``heuristic.goal_bound``) on the whole graph and with each corridor setting (eps:slack of
``MapGraph.search``). Prints per setting the fraction of queries whose cost equals the whole graph's, the largest
cost ratio, the worst queries, the expanded nodes and the search's time (median and p90, best of 2 runs).
``--large``: instead, eight larger maps (``LARGE``: 600 x 500 to 2000 x 2000 cells, seeds 21-28), where routes of
100-300 m make the corridor's eps·d term metres wide. docs/DESIGN.md "The corridor" quotes its output.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

KINDS = ("rooms", "corridors", "doorways", "warehouse", "blobs", "tb3_sandbox")
SANDBOX = Path(__file__).resolve().parents[1] / "config" / "maps" / "tb3_sandbox.yaml"
LARGE = (("doorways", 21, 2000, 2000, 0.05), ("doorways", 22, 2000, 2000, 0.025), ("rooms", 23, 1500, 1200, 0.05),
         ("corridors", 24, 1200, 1000, 0.05), ("warehouse", 25, 1500, 1000, 0.05), ("blobs", 26, 2000, 2000, 0.05),
         ("doorways", 27, 800, 600, 0.05), ("rooms", 28, 600, 500, 0.025))   # kind, seed, width, height, resolution


def _maps(kinds, seeds, resolutions):
    from metric_planner_ros.core.research import maps
    from metric_planner_ros.core.world.occupancy import load_map
    for kind in kinds:
        if kind == "tb3_sandbox":
            for seed in seeds:                      # one map; the seeds draw other queries
                yield kind, seed, 0.05, load_map(SANDBOX)
            continue
        for seed in seeds:
            for res in resolutions:
                w = 300 + 150 * (seed % 3)
                yield kind, seed, res, maps.generate(kind, seed, width=w, height=int(w * 0.8), resolution=res)


def _large(specs):
    from metric_planner_ros.core.research import maps
    for kind, seed, w, h, res in specs:
        yield kind, seed, res, maps.generate(kind, seed, width=w, height=h, resolution=res)


def _timed(search, repeats: int = 2):
    """search()'s result and its best time of ``repeats`` runs (ms)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        got = search()
        best = min(best, (time.perf_counter() - t0) * 1e3)
    return got, best


def run(settings, cost_weight: float, seeds, queries: int, kinds=KINDS, resolutions=(0.05, 0.025),
        large=None) -> dict:
    """{setting: [(cost ratio, kind, seed, resolution, expanded, search ms), ...]} and under None the whole
    graph's expanded nodes; ``large``: map specs of ``LARGE``'s form instead of the kinds, seeds and
    resolutions."""
    from metric_planner_ros.core import MetricPlanner
    from metric_planner_ros.core.plan.heuristic import goal_bound
    from metric_planner_ros.core.plan.map_field import field_for
    planner = MetricPlanner.load(cost_weight=cost_weight)
    out = {s: [] for s in settings}
    out[None] = []
    for kind, seed, res, m in (_maps(kinds, seeds, resolutions) if large is None else _large(large)):
        prep = planner.prepare_map(m, robot_radius=0.2)
        gr, lat = prep.graph, prep.lattice
        rng = np.random.default_rng(seed)
        nodes = np.flatnonzero(gr.bits != 0)
        n = 0
        while n < queries:
            a, b = (int(x) for x in rng.choice(nodes, 2))         # start a, goal b
            if a == b or gr.components[a] != gr.components[b]:
                continue
            n += 1
            _, _, g, lam, window, undo = field_for(planner, prep, lat.half_points[b])
            try:
                bound = goal_bound(lat.half_points[a], lat.half_points[b], gr, math.sqrt(max(lam, 0.0)),
                                   prep.deficits, window)
                ref, expanded, _ = gr.search(g, prep.weight, b, a, lam, bound)
                out[None].append(expanded)
                for s in settings:
                    (cost, expanded, _), ms = _timed(lambda: gr.search(g, prep.weight, b, a, lam, bound, s))
                    out[s].append((cost / ref, kind, seed, res, expanded, ms))
            finally:
                undo()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.map_corridor", description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="0.02:2,0.1:3", help="comma-separated eps:slack")
    ap.add_argument("--cost-weight", type=float, default=0.0)
    ap.add_argument("--seeds", default="100,101,102")
    ap.add_argument("--queries", type=int, default=25, help="per map")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--large", action="store_true", help="the larger maps of LARGE instead of kinds and seeds")
    args = ap.parse_args(argv)
    settings = [tuple(float(v) for v in s.split(":")) for s in args.settings.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    res = run(settings, args.cost_weight, seeds, args.queries, kinds=tuple(args.kinds.split(",")),
              large=LARGE if args.large else None)
    print(f"cost_weight {args.cost_weight}, " + ("the large maps" if args.large else f"seeds {seeds}")
          + f", {args.queries} queries per map")
    print(f"whole graph: expanded median {np.median(res.pop(None)):.0f}")
    print("| eps, slack | queries | whole graph's cost | cost ratio max | expanded median / p90 | search ms median / "
          "p90 | worst (ratio, kind, seed, resolution) |")
    print("|---|--:|--:|--:|--:|--:|---|")
    for s, rows in res.items():
        r = np.array([x[0] for x in rows])
        worst = sorted((x for x in rows if x[0] > 1 + 1e-9), reverse=True)[:3]
        print(f"| {s[0]:g}, {s[1]:g} | {len(r)} | {np.sum(r <= 1 + 1e-9)} / {len(r)} | {r.max():.4f} | "
              f"{np.median([x[4] for x in rows]):.0f} / {np.percentile([x[4] for x in rows], 90):.0f} | "
              f"{np.median([x[5] for x in rows]):.1f} / {np.percentile([x[5] for x in rows], 90):.1f} | "
              + "; ".join(f"{x[0]:.4f} {x[1]} {x[2]} {x[3]}" for x in worst)
              + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
