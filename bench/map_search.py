"""The map search alone: expanded nodes and times of later plans on fixed queries (a before/after of search changes).

    python -m bench.map_search [--maps doorways:2:1000:1000:0.05,blobs:3:2000:2000:0.05] [--cost-weight 0]

Per map (kind:seed:width:height:resolution of ``research.maps.generate``): 12 queries between random usable cell
centres that the planner solves (seeded by the map's seed), each planned 3 times on the prepared map; the best of
the 3 per query, then the median and p90 over the queries of the total time, the search's time and the expanded
nodes. Run it on two checkouts (``PYTHONPATH=<checkout> python -m bench.map_search``) to compare them: the queries
depend only on the map and the seed, and the expanded nodes do not depend on the machine's load.
"""
from __future__ import annotations

import argparse

import numpy as np

DEFAULT_MAPS = "rooms:0:400:300:0.05,corridors:1:333:517:0.05,doorways:2:1000:1000:0.05,blobs:3:2000:2000:0.05"


def run_map(planner, spec: str, queries: int = 12, repeats: int = 3) -> dict:
    from metric_planner_ros.core.research import maps
    kind, seed, w, h, res = spec.split(":")
    m = maps.generate(kind, int(seed), width=int(w), height=int(h), resolution=float(res))
    prep = planner.prepare_map(m, robot_radius=0.2)
    rng = np.random.default_rng(int(seed))
    usable = np.flatnonzero(prep.usable)
    qs = []
    for _ in range(50 * queries):
        if len(qs) == queries:
            break
        a, b = prep.lattice.half_points[rng.choice(usable, 2)]
        if planner.plan_map(prep, a, b).success:
            qs.append((a, b))
    total, search, expanded = (np.full(len(qs), np.inf) for _ in range(3))
    for _ in range(repeats):
        for i, (a, b) in enumerate(qs):
            r = planner.plan_map(prep, a, b)
            total[i], search[i] = min(total[i], r.timings["total"]), min(search[i], r.timings["search"])
            expanded[i] = r.expanded
    stat = lambda x: (float(np.median(x)), float(np.percentile(x, 90)))
    return {"map": spec, "queries": len(qs), "total_ms": stat(total), "search_ms": stat(search),
            "expanded": stat(expanded)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.map_search", description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default=DEFAULT_MAPS, help="comma-separated kind:seed:width:height:resolution")
    ap.add_argument("--cost-weight", type=float, default=0.0)
    args = ap.parse_args(argv)
    from metric_planner_ros.core import MetricPlanner
    planner = MetricPlanner.load(cost_weight=args.cost_weight)
    print("| map | queries | total ms median / p90 | search ms median / p90 | expanded median / p90 |")
    print("|---|--:|---|---|---|")
    for spec in args.maps.split(","):
        r = run_map(planner, spec)
        print(f"| {r['map']} | {r['queries']} | {r['total_ms'][0]:.1f} / {r['total_ms'][1]:.1f} | "
              f"{r['search_ms'][0]:.1f} / {r['search_ms'][1]:.1f} | {r['expanded'][0]:.0f} / {r['expanded'][1]:.0f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
