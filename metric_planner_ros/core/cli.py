"""`metric-planner` command line: plan a scene file (more subcommands are added by their modules)."""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import sys

from .world.scene import SceneError, load_scene

# modules that register subcommands through add_cli(subparsers), when present
SUBCOMMAND_MODULES = ("core.research.train", "core.research.evaluate", "core.research.figures",
                      "core.research.results")


def _add_planner_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", default=None, help="checkpoint path (default: the shipped weights)")
    p.add_argument("--grid-size", type=int, default=101)
    p.add_argument("--neighbourhood", type=int, default=16, choices=(8, 16))
    p.add_argument("--no-guard", action="store_true", help="metric only: do not remove edges that clip discs")
    p.add_argument("--no-refine", action="store_true", help="skip continuous refinement")
    p.add_argument("--robot-radius", type=float, default=0.0)


def make_planner(args):
    from .plan.planner import MetricPlanner
    return MetricPlanner.load(args.checkpoint, grid_size=args.grid_size, neighbourhood=args.neighbourhood,
                              guard=not args.no_guard, refine=not args.no_refine, robot_radius=args.robot_radius)


def cmd_plan(args) -> int:
    from .world.exact import shortest_path_length
    from .world.geometry import inflate
    try:
        scene = load_scene(args.scene)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    planner = make_planner(args)
    res = planner.plan(scene, goal_tolerance=args.tolerance)
    ref = shortest_path_length(res.start, res.goal, inflate(scene.obstacles, planner.robot_radius), scene.bounds)
    ratio = res.length / ref if res.success and math.isfinite(ref) and ref > 0 else None
    out = res.to_dict(with_path=True)
    out.update(scene=scene.name, exact_length=ref if math.isfinite(ref) else None, length_ratio=ratio)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        status = "ok" if res.success else f"FAILED {res.reason}: {res.message}"
        print(f"{scene.name}: {status}")
        if res.success:
            print(f"  cost {res.cost:.4f} (grid {res.cost_grid:.4f})  length {res.length:.4f}"
                  f"  ratio {ratio if ratio is None else round(ratio, 4)}  clearance {res.clearance:.4f}"
                  f"  waypoints {len(res.path)}  {res.timings['total']:.1f} ms")
    return 0 if res.success else 1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="metric-planner", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("plan", help="plan a scene YAML file")
    p.add_argument("scene")
    p.add_argument("--json", action="store_true")
    p.add_argument("--tolerance", type=float, default=0.0, help="goal tolerance (relax an obstructed goal)")
    _add_planner_args(p)
    p.set_defaults(func=cmd_plan)
    for module in SUBCOMMAND_MODULES:
        if importlib.util.find_spec(f"metric_planner_ros.{module}") is not None:
            mod = importlib.import_module(f"metric_planner_ros.{module}")  # errors in it propagate
            mod.add_cli(sub)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
