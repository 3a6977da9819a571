"""Per-scene evaluation with the definitions of docs/RESULTS.md (issue "Training ... reproduction").

Definitions (used everywhere in this project):

* **feasible**: a collision-free start-goal path exists (exact shortest path, core.exact, is finite).
  Infeasible scenes are reported as infeasible, never as a success or a failure.
* **success**: the planner returned a path from start to goal that is collision-free against the
  exact discs: clearance > 0.
* **pos cost**: the metric cost (Eq. path_cost) of the planner's path.
* **neg cost**: the minimum metric cost over obstacle-penetrating reference paths: the straight
  segment start -> goal when it penetrates, and start -> obstacle centre -> goal for every obstacle.
  **separation** = neg cost / pos cost (undefined without obstacles).
* **length ratio**: Euclidean length of the planner's path / exact shortest collision-free length.
* **clearance**: exact minimum distance of the path to the disc rims (negative = penetrates).
* modes: ``metric`` (geometric guard off: the metric alone must avoid the discs) and ``guarded``
  (the product default: grid edges that clip a disc are removed).
"""
from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..world.exact import shortest_path
from ..world.geometry import polyline_clearance, segment_point_distance, segments_clearance
from ..world.scene import Scene

MODES = ("guarded", "metric")


# ---------------------------------------------------------------------------- reference paths
def straight_penetrates(scene: Scene) -> bool:
    """True when the straight start-goal segment enters a disc."""
    if len(scene.obstacles) == 0:
        return False
    return bool(segments_clearance(scene.start[None], scene.goal[None], scene.obstacles)[0] < 0)


DEEP_CROSSING = 0.02   # straight_depth above this: the straight segment crosses a disc "deeply"


def straight_depth(scene) -> float:
    """How deep the straight start-goal segment enters a disc: max over discs of (r - d) / r, else 0.

    d is the distance from the disc centre to the segment; 1 means through a centre.  Accepts a
    :class:`Scene` or a scene dict.
    """
    if isinstance(scene, dict):
        start, goal = np.asarray(scene["start"], float), np.asarray(scene["goal"], float)
        discs = np.asarray(scene["obstacles"] or [], float).reshape(-1, 3)
    else:
        start, goal, discs = scene.start, scene.goal, scene.obstacles
    if len(discs) == 0:
        return 0.0
    d = segment_point_distance(start[None], goal[None], discs[:, :2])
    return max(0.0, float(np.max((discs[:, 2] - d) / discs[:, 2])))


def negative_paths(scene: Scene) -> list[tuple[str, np.ndarray]]:
    """The penetrating reference paths of the neg-cost definition, with labels."""
    out = []
    if straight_penetrates(scene):
        out.append(("straight", np.stack([scene.start, scene.goal])))
    for i, (x, y, _) in enumerate(scene.obstacles):
        out.append((f"centre{i}", np.stack([scene.start, np.array([x, y]), scene.goal])))
    return out


def through_gap(path: np.ndarray, scene: Scene) -> bool | None:
    """Corridor scenes (2 discs): does the path cross the centre-centre segment inside the gap?"""
    if len(scene.obstacles) != 2 or len(path) < 2:
        return None
    (x1, y1, r1), (x2, y2, r2) = scene.obstacles
    c1, c2 = np.array([x1, y1]), np.array([x2, y2])
    a, b = path[:-1], path[1:]
    # segment-segment intersection of each path segment with c1-c2
    d1, d2 = b - a, c2 - c1
    den = d1[:, 0] * d2[1] - d1[:, 1] * d2[0]
    ok = np.abs(den) > 1e-15
    w = c1 - a
    t = np.where(ok, (w[:, 0] * d2[1] - w[:, 1] * d2[0]) / np.where(ok, den, 1), -1)
    u = np.where(ok, (w[:, 0] * d1[:, 1] - w[:, 1] * d1[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    if not hit.any():
        return False
    L = float(np.hypot(*d2))
    s = u[hit] * L
    return bool(np.any((s >= r1) & (s <= L - r2)))


# ---------------------------------------------------------------------------- one scene
_EXACT_CACHE: dict[bytes, float] = {}


def exact_length(scene: Scene) -> float:
    key = scene.key()
    if key not in _EXACT_CACHE:
        _EXACT_CACHE[key] = float(shortest_path(scene.start, scene.goal, scene.obstacles, scene.bounds)[0])
    return _EXACT_CACHE[key]


def _num(v) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def evaluate_scene(planner, scene: Scene, mode: str = "guarded", with_path: bool = False) -> dict[str, Any]:
    """Plan one scene in ``mode`` and measure it; JSON-able dict (None for undefined numbers)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    planner.configure(guard=(mode == "guarded"))
    ref = exact_length(scene)
    feasible = math.isfinite(ref)
    t0 = time.perf_counter()
    res = planner.plan(scene)
    t_plan = (time.perf_counter() - t0) * 1e3
    have_path = len(res.path) >= 2
    clearance = polyline_clearance(res.path, scene.obstacles) if have_path else None
    success = bool(have_path and clearance is not None and clearance > 0) if feasible else None
    pos = res.cost if have_path else None
    negs = {label: planner.path_cost(scene, p) for label, p in negative_paths(scene)}
    neg = min(negs.values()) if negs else None
    length = res.length if have_path else None
    out = {
        "name": scene.name, "obstacles": int(len(scene.obstacles)), "mode": mode,
        "feasible": feasible, "success": success,
        "pos_cost": _num(pos), "neg_cost": _num(neg),
        "separation": _num(neg / pos) if (neg is not None and pos is not None and pos > 0) else None,
        "neg_paths": {k: _num(v) for k, v in negs.items()},
        "straight_penetrates": straight_penetrates(scene),
        "straight_depth": round(straight_depth(scene), 6), "empty": len(scene.obstacles) == 0,
        "length": _num(length), "exact_length": _num(ref),
        "length_ratio": _num(length / ref) if (length is not None and feasible and ref > 0) else None,
        "clearance": _num(clearance) if clearance is not None and math.isfinite(clearance) else
        (None if clearance is None else "inf"),
        "planner_reason": res.reason, "time_ms": round(t_plan, 2),
    }
    if "corridor" in scene.name:
        out["through_gap"] = through_gap(res.path, scene) if have_path else None
        if len(scene.obstacles) == 2:
            (x1, y1, r1), (x2, y2, r2) = scene.obstacles
            out["gap"] = round(float(math.hypot(x2 - x1, y2 - y1) - r1 - r2), 6)
    if with_path:
        out["path"] = res.path.tolist()
    return out


# ---------------------------------------------------------------------------- summaries
def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _quantile(xs, q: float):
    """Linear-interpolation quantile (numpy's default) of the non-None values, None when there are none."""
    xs = [x for x in xs if x is not None]
    return float(np.quantile(xs, q)) if xs else None


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Suite summary: success over feasible scenes (always with the length ratio beside it)."""
    feas = [r for r in rows if r["feasible"]]
    ok = [r for r in feas if r["success"]]
    ratios = [r["length_ratio"] for r in ok if r["length_ratio"] is not None]
    clear = [r["clearance"] for r in feas if isinstance(r["clearance"], float)]
    seps = [r["separation"] for r in feas if r["separation"] is not None]
    cross = [r for r in feas if r["straight_penetrates"]]
    cross_sep = [r["separation"] for r in cross if r["separation"] is not None]
    pos = [r["pos_cost"] for r in ok if r["pos_cost"] is not None]
    deep = [r for r in feas if (r.get("straight_depth") or 0.0) > DEEP_CROSSING]   # rows before the key: 0
    deep_sep = [r["separation"] for r in deep if r["separation"] is not None]
    return {
        "scenes": len(rows), "feasible": len(feas), "infeasible": len(rows) - len(feas),
        "success": len(ok), "success_rate": (len(ok) / len(feas)) if feas else None,
        "failed": [r["name"] for r in feas if not r["success"]],
        "median_length_ratio": _median(ratios), "max_length_ratio": max(ratios) if ratios else None,
        "mean_length_ratio": (sum(ratios) / len(ratios)) if ratios else None,
        "min_clearance": min(clear) if clear else None, "median_clearance": _median(clear),
        "median_pos_cost": _median(pos),
        "geomean_separation": math.exp(sum(math.log(s) for s in seps if s > 0) / len(seps)) if seps else None,
        "min_separation": min(seps) if seps else None,
        "crossing_scenes": len(cross),
        "crossing_sep_ge_1e3": sum(1 for s in cross_sep if s >= 1e3),
        "min_crossing_separation": min(cross_sep) if cross_sep else None,
        "median_time_ms": _median([r["time_ms"] for r in rows]),
        "p90_length_ratio": _quantile(ratios, 0.9), "p10_clearance": _quantile(clear, 0.1),
        "crossing_deep_scenes": len(deep),
        "crossing_deep_sep_ge_1e3": sum(1 for s in deep_sep if s >= 1e3),
        "min_crossing_deep_separation": min(deep_sep) if deep_sep else None,
        "empty_scenes": sum(1 for r in rows if r.get("empty", r["obstacles"] == 0)),
        "max_empty_length_ratio": max((r["length_ratio"] for r in ok if r.get("empty", r["obstacles"] == 0)
                                       and r["length_ratio"] is not None), default=None),
    }


def evaluate_suite(planner, scenes: Iterable[Scene], mode: str = "guarded", with_path: bool = False,
                   suite: str = "") -> dict[str, Any]:
    rows = [evaluate_scene(planner, s, mode, with_path) for s in scenes]
    out = {"suite": suite, "mode": mode, "scenes": rows, "summary": summarize(rows)}
    if any("through_gap" in r for r in rows):
        out["corridor"] = {str(r.get("gap")): r.get("through_gap") for r in rows if "through_gap" in r}
    return out


def load_scenes(suite: str) -> list[Scene]:
    """Scenes of a named suite (core.suites) or a YAML suite / scene file."""
    from .suites import load_named_suite
    return [Scene.from_dict(d) for d in load_named_suite(suite)]


def evaluate_checkpoint(checkpoint: str | Path | None, suites: Sequence[str], modes: Sequence[str] = MODES,
                        with_path: bool = False, **planner_options) -> dict[str, Any]:
    """Evaluate one checkpoint (None = shipped) on several suites and modes: {suite: {mode: result}}."""
    from ..plan.planner import MetricPlanner
    planner = MetricPlanner.load(checkpoint, **planner_options)
    out: dict[str, Any] = {"checkpoint": str(checkpoint) if checkpoint else planner.meta.get("source"),
                           "meta": {k: planner.meta.get(k) for k in ("recipe", "seed", "epochs", "wall_time_s",
                                                                      "train_config")},
                           "suites": {}}
    for suite in suites:
        scenes = load_scenes(suite)
        out["suites"][suite] = {m: evaluate_suite(planner, scenes, m, with_path, suite) for m in modes}
    return out


# ---------------------------------------------------------------------------- printing
def _f(v, fmt="{:.3g}", none="-"):
    if v is None:
        return none
    if isinstance(v, str):
        return v
    return fmt.format(v)


def format_table(result: dict[str, Any]) -> str:
    lines = [f"suite {result['suite']}  mode {result['mode']}",
             f"{'scene':<22}{'obs':>4} {'status':<11}{'len.ratio':>10}{'clear':>9}{'pos':>9}{'neg':>10}"
             f"{'sep':>10}{'ms':>8}"]
    for r in result["scenes"]:
        status = "infeasible" if not r["feasible"] else ("ok" if r["success"] else "FAIL")
        if "through_gap" in r:
            status += " gap" if r["through_gap"] else " round"
        lines.append(f"{r['name']:<22}{r['obstacles']:>4} {status:<11}{_f(r['length_ratio'], '{:.4f}'):>10}"
                     f"{_f(r['clearance'], '{:+.3f}'):>9}{_f(r['pos_cost']):>9}{_f(r['neg_cost']):>10}"
                     f"{_f(r['separation'], '{:.2e}'):>10}{r['time_ms']:>8.0f}")
    s = result["summary"]
    lines.append(f"summary: success {s['success']}/{s['feasible']} feasible ({s['infeasible']} infeasible), "
                 f"length ratio median {_f(s['median_length_ratio'], '{:.4f}')} max {_f(s['max_length_ratio'], '{:.3f}')}, "
                 f"min clearance {_f(s['min_clearance'], '{:+.4f}')}, median pos cost {_f(s['median_pos_cost'])}, "
                 f"separation geomean {_f(s['geomean_separation'], '{:.2e}')} min {_f(s['min_separation'], '{:.2e}')}; "
                 f"straight-crossing scenes with separation >= 1e3: {s['crossing_sep_ge_1e3']}/{s['crossing_scenes']}")
    if s["failed"]:
        lines.append(f"failed: {' '.join(s['failed'])}")
    if result.get("corridor"):
        lines.append("corridor (gap: through): " + ", ".join(f"{g}: {'yes' if v else 'no'}"
                                                             for g, v in result["corridor"].items()))
    return "\n".join(lines)


def cmd_eval(args) -> int:
    from ..plan.planner import MetricPlanner
    try:
        scenes = load_scenes(args.suite)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    planner = MetricPlanner.load(args.checkpoint)
    modes = MODES if args.mode == "both" else (args.mode,)
    results = [evaluate_suite(planner, scenes, m, with_path=args.paths, suite=args.suite) for m in modes]
    if args.json:
        payload = {"checkpoint": planner.meta.get("source", args.checkpoint), "suite": args.suite,
                   "results": results}
        print(json.dumps(payload, indent=1))
    else:
        print(f"checkpoint: {planner.meta.get('source', args.checkpoint)}")
        for r in results:
            print(format_table(r))
            print()
    return 0


def add_cli(subparsers) -> None:
    p = subparsers.add_parser("eval", help="evaluate the planner on a scene suite")
    p.add_argument("suite", help="paper, stress, random, corridor, validation, train, or a YAML suite path")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--mode", choices=("guarded", "metric", "both"), default="guarded")
    p.add_argument("--checkpoint", default=None, help="checkpoint path (default: the shipped weights)")
    p.add_argument("--paths", action="store_true", help="include the planned paths in --json output")
    p.set_defaults(func=cmd_eval)
