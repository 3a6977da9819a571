"""The incremental field's cost against the number of moved discs (issue 13), with a figure.

    python -m bench.incremental [--reps 15] [--out docs/figures/incremental_field.png] [--json FILE]

Scenes: N discs (r 0.1-0.3, seeded) on a 3 x 3 m map (N = 20, the issue's load scenario) and on a
12 x 12 m map (N = 80). Per k (discs moved by 2-5 cm, as between two 20 Hz updates of moving
obstacles) the field stage of a plan is timed three ways in the same process, interleaved:
incremental (the planner's default: the previous scene's field updated where the moved discs'
kernels reach), full (``incremental=False``: the whole lattice composed again) and the share of
tiles recomputed (an unchanged scene is not recomputed at all: its field is cached). Medians over ``--reps`` scenes per k; the ratio incremental / full is taken per
scene.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from bench.machine import info
from bench.measure import median, p90
from metric_planner_ros.core import MetricPlanner, Scene

CASES = (("3 x 3 m, 20 discs", 3.0, 20, (1, 2, 4, 8, 12, 20)),
         ("12 x 12 m, 80 discs", 12.0, 80, (1, 2, 4, 8, 16, 40, 80)))


def _scene(rng, side: float, n: int) -> Scene:
    h = side / 2
    obs = np.column_stack([rng.uniform(-h + 0.4, h - 0.4, (n, 2)), rng.uniform(0.1, 0.3, n)])
    start, goal = np.array([-h + 0.1, -h + 0.1]), np.array([h - 0.1, h - 0.1])
    return Scene(name="inc", bounds=(-h, h, -h, h), start=start, goal=goal, obstacles=obs)


def _move(rng, scene: Scene, k: int) -> Scene:
    obs = scene.obstacles.copy()
    idx = rng.choice(len(obs), k, replace=False)
    step = rng.uniform(0.02, 0.05, k)
    ang = rng.uniform(0, 2 * np.pi, k)
    obs[idx, 0] += step * np.cos(ang)
    obs[idx, 1] += step * np.sin(ang)
    return Scene(name="inc", bounds=scene.bounds, start=scene.start, goal=scene.goal, obstacles=obs)


def run(reps: int) -> dict:
    inc, full = MetricPlanner.load(), MetricPlanner.load(incremental=False)
    out = {"machine": info(), "weights": inc.meta.get("source"), "cases": []}
    for name, side, n, ks in CASES:
        rng = np.random.default_rng(0)
        rows = []
        for k in ks:
            t_inc, t_full, ratio, share = [], [], [], []
            for _ in range(reps):
                base = _scene(rng, side, n)
                inc.clear_cache()
                inc.plan(base)                      # the previous scene's field
                moved = _move(rng, base, k)
                r_inc = inc.plan(moved)
                u = inc.last_field_update
                full.clear_cache()
                r_full = full.plan(moved)
                t_inc.append(r_inc.timings["field"])
                t_full.append(r_full.timings["field"])
                ratio.append(r_inc.timings["field"] / r_full.timings["field"])
                share.append(u.tiles / max(u.of, 1) if u.mode == "incremental" else 1.0)
            rows.append({"k": k, "incremental_ms": median(t_inc), "incremental_p90_ms": p90(t_inc),
                         "full_ms": median(t_full), "full_p90_ms": p90(t_full), "ratio": median(ratio),
                         "ratio_p90": p90(ratio), "tiles_share": median(share)})
            print(f"{name}: k={k:3d} incremental {rows[-1]['incremental_ms']:.2f} ms, full {rows[-1]['full_ms']:.2f} ms,"
                  f" ratio {rows[-1]['ratio']:.2f}, tiles {100 * rows[-1]['tiles_share']:.0f}%", flush=True)
        out["cases"].append({"name": name, "discs": n, "rows": rows})
    return out


def figure(res: dict, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(res["cases"]), figsize=(5.2 * len(res["cases"]), 3.6))
    for ax, case in zip(np.atleast_1d(axes), res["cases"]):
        k = [r["k"] for r in case["rows"]]
        ax.plot(k, [r["full_ms"] for r in case["rows"]], "s--", color="0.4", label="full field")
        ax.plot(k, [r["incremental_ms"] for r in case["rows"]], "o-", color="C0", label="incremental")
        ax2 = ax.twinx()
        ax2.plot(k, [100 * r["tiles_share"] for r in case["rows"]], ":", color="C3", label="tiles recomputed")
        ax2.set_ylabel("tiles recomputed (%)", color="C3")
        ax2.set_ylim(0, 105)
        ax.set_xlabel("discs moved (k)")
        ax.set_ylabel("field stage (ms, median)")
        ax.set_title(case["name"])
        ax.set_ylim(bottom=0)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.incremental", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--out", default="docs/figures/incremental_field.png")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    res = run(args.reps)
    figure(res, args.out)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
