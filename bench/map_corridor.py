"""The search's block corridor against the whole graph: how often it returns the shortest path's cost.

    python -m bench.map_corridor [--settings 0.02:2,0.1:3] [--cost-weight 0] [--seeds 100,101,102] [--queries 25]

Per map kind (rooms, corridors, doorways, warehouse, blobs), seed and resolution (0.05 and 0.025 m; seed s: a
(300 + 150 (s mod 3)) × 0.8 of it cell map of ``research.maps.generate``, robot radius 0.2 m): random pairs of
connected graph nodes, each searched on the whole graph and with each corridor setting (eps:slack of
``MapGraph.search``), on the prepared (goal-free) field. Prints per setting the fraction of queries whose cost equals
the whole graph's, the largest cost ratio and the worst queries. docs/DESIGN.md "The corridor" quotes its output.
"""
from __future__ import annotations

import argparse

import numpy as np

KINDS = ("rooms", "corridors", "doorways", "warehouse", "blobs")


def run(settings, cost_weight: float, seeds, queries: int, kinds=KINDS, resolutions=(0.05, 0.025)) -> dict:
    from metric_planner_ros.core import MetricPlanner
    from metric_planner_ros.core.research import maps
    planner = MetricPlanner.load(cost_weight=cost_weight)
    out = {s: [] for s in settings}
    for kind in kinds:
        for seed in seeds:
            for res in resolutions:
                w = 300 + 150 * (seed % 3)
                prep = planner.prepare_map(maps.generate(kind, seed, width=w, height=int(w * 0.8), resolution=res),
                                           robot_radius=0.2)
                gr = prep.graph
                rng = np.random.default_rng(seed)
                nodes = np.flatnonzero(gr.bits != 0)
                n = 0
                while n < queries:
                    a, b = (int(x) for x in rng.choice(nodes, 2))
                    if a == b or gr.components[a] != gr.components[b]:
                        continue
                    n += 1
                    ref = gr.search(prep.g, prep.weight, a, b, prep.lambda_min)[0]
                    for s in settings:
                        cost = gr.search(prep.g, prep.weight, a, b, prep.lambda_min, None, s)[0]
                        out[s].append((cost / ref, kind, seed, res))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.map_corridor", description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="0.02:2,0.1:3", help="comma-separated eps:slack")
    ap.add_argument("--cost-weight", type=float, default=0.0)
    ap.add_argument("--seeds", default="100,101,102")
    ap.add_argument("--queries", type=int, default=25, help="per map")
    ap.add_argument("--kinds", default=",".join(KINDS))
    args = ap.parse_args(argv)
    settings = [tuple(float(v) for v in s.split(":")) for s in args.settings.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    res = run(settings, args.cost_weight, seeds, args.queries, kinds=tuple(args.kinds.split(",")))
    print(f"cost_weight {args.cost_weight}, seeds {seeds}, {args.queries} queries per map")
    print("| eps, slack | queries | whole graph's cost | cost ratio max | worst (ratio, kind, seed, resolution) |")
    print("|---|--:|--:|--:|---|")
    for s, rows in res.items():
        r = np.array([x[0] for x in rows])
        worst = sorted((x for x in rows if x[0] > 1 + 1e-9), reverse=True)[:3]
        print(f"| {s[0]:g}, {s[1]:g} | {len(r)} | {np.mean(r <= 1 + 1e-9):.4f} | {r.max():.4f} | "
              + "; ".join(f"{x[0]:.4f} {x[1]} {x[2]} {x[3]}" for x in worst) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
