"""``python -m bench``: every workload, stage and peer in one run; writes docs/PERFORMANCE.md."""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import machine, peers, report, workloads
from .measure import Runs, median, p90, pair_ratios, summarise, verify

REPO = Path(__file__).resolve().parents[1]


@dataclass
class Config:
    """What one run measures. ``quick()`` and ``tiny()`` shrink it."""

    grid: int = 101                       # our planner's grid and the grid peers' for the suites
    paper_scenes: int | None = None       # None = all 12
    paper_reps: int = 7
    random_scenes: int | None = None      # None = all 100
    random_reps: int = 1
    warmup: int = 2
    grid_sizes: tuple = (51, 101, 201, 401)
    obstacle_counts: tuple = (1, 4, 16, 64)
    scaling_reps: int = 5
    peers: tuple = ("grid_dijkstra", "pyastar2d", "ompl")
    rrtstar_budgets: tuple = (0.05, 0.5)
    rrtstar_random: tuple = (0.05, 0.5)   # budgets also run on the random suite
    connect_budget: float = 1.0
    ompl_reps: int = 3                    # per paper scene (randomised planners)
    ros: bool = True
    ros_calls: int = 300
    mem_requests: int = 10000
    profile: bool = True
    checkpoint: str | None = None
    scaling: bool = True

    @classmethod
    def quick(cls) -> "Config":
        return cls(paper_reps=3, random_scenes=30, grid_sizes=(51, 101, 201, 401), scaling_reps=3,
                   rrtstar_budgets=(0.05, 0.5), rrtstar_random=(0.05,), ompl_reps=1, ros_calls=100,
                   mem_requests=1000, warmup=1)

    @classmethod
    def tiny(cls) -> "Config":
        """The smoke test's run: 2 scenes, 51² grid, no ROS, no scaling, no profile."""
        return cls(grid=51, paper_scenes=2, paper_reps=2, random_scenes=2, random_reps=1, warmup=1,
                   grid_sizes=(51,), obstacle_counts=(1, 4), scaling_reps=1, rrtstar_budgets=(0.05,),
                   rrtstar_random=(), connect_budget=0.5, ompl_reps=1, ros=False, profile=False)


# ---------------------------------------------------------------------------- methods
class Ours:
    """Our planner, cold (per-scene cache cleared before the call) or warm (cached scene)."""

    def __init__(self, checkpoint=None, **options):
        from metric_planner_ros.core import MetricPlanner
        self.planner = MetricPlanner.load(checkpoint, **options)

    def cold(self, scene):
        self.planner.clear_cache()
        return self._plan(scene, stages=True)

    def warm(self, scene):
        return self._plan(scene, stages=False)

    def _plan(self, scene, stages):
        t0 = time.perf_counter()
        r = self.planner.plan(scene)
        ms = (time.perf_counter() - t0) * 1e3
        st = {k: r.timings.get(k, math.nan) for k in ("field", "graph", "search", "refine", "verify")} if stages else {}
        if stages:
            st["total"] = ms
        return (r.path if r.success else np.zeros((0, 2))), ms, st


def peer_methods(cfg: Config, avail: dict, n: int, rrt_budgets, with_ompl=True) -> dict:
    """name -> callable(scene) -> (path, ms, stages)."""
    out = {}
    if "grid_dijkstra" in cfg.peers:
        def gd(scene, n=n):
            r = peers.grid_dijkstra(scene, n)
            return r.path, r.ms, {"search": r.search_ms}
        out[f"grid Dijkstra {n}² (scipy, NavFn-style)"] = gd
    if "pyastar2d" in cfg.peers and not avail["pyastar2d"]:
        def pa(scene, n=n):
            r = peers.pyastar(scene, n)
            return r.path, r.ms, {}
        out[f"pyastar2d {n}²"] = pa
    if with_ompl and "ompl" in cfg.peers and not avail["ompl"]:
        for b in rrt_budgets:
            def rs(scene, b=b):
                r = peers.ompl_plan(scene, "RRTstar", b)
                return r.path, r.ms, {}
            out[f"OMPL RRT* {b:g} s"] = rs

        def rc(scene):
            r = peers.ompl_plan(scene, "RRTConnect", cfg.connect_budget, simplify=True)
            return r.path, r.ms, {}
        out["OMPL RRTConnect + simplify"] = rc
    return out


def run_suite(scenes, methods: dict, reps: int, warmup: int, reps_of=None, log=print) -> dict[str, dict[str, Runs]]:
    """Interleaved: for each scene, warm-up every method, then rep after rep run every method once.

    Interleaving keeps ours and each peer under the same machine load, so pair ratios are fair.
    """
    res = {m: {} for m in methods}
    for i, scene in enumerate(scenes):
        for name, fn in methods.items():
            res[name][scene.name] = Runs()
            if "OMPL" not in name:
                for _ in range(warmup):
                    fn(scene)
        for rep in range(reps):
            for name, fn in methods.items():
                if reps_of and rep >= reps_of(name, reps):
                    continue
                c0 = time.thread_time()
                path, ms, st = fn(scene)
                cpu = (time.thread_time() - c0) * 1e3
                res[name][scene.name].add(ms, verify(scene, path), st, cpu)
        if log and (i + 1) % 10 == 0:
            log(f"    {i + 1}/{len(scenes)} scenes")
    return res


# ---------------------------------------------------------------------------- sections
def section_suite(cfg, avail, ours: Ours, scenes, reps, rrt_budgets, log, floor=False) -> dict:
    methods = {"ours (cold: field+graph+search+refine+verify)": ours.cold, "ours (warm: cached scene)": ours.warm}
    if ours.planner.compiled:       # the same planner with the torch reference field (backend="torch")
        plain = Ours(cfg.checkpoint, grid_size=cfg.grid, backend="torch")
        methods["torch reference field (ours, backend=torch), cold"] = plain.cold
    methods.update(peer_methods(cfg, avail, cfg.grid, rrt_budgets))
    if floor:
        bare = {}

        def floor_fn(scene):
            if scene.name not in bare:
                bare[scene.name] = peers.BareDijkstra(scene, 101)
            return np.zeros((0, 2)), bare[scene.name](), {}
        methods["bare scipy Dijkstra 101² (search only, floor)"] = floor_fn
    ompl_reps = lambda name, r: min(r, cfg.ompl_reps) if "OMPL" in name else r
    raw = run_suite(scenes, methods, reps, cfg.warmup, reps_of=ompl_reps, log=log)
    ours_cold, ours_warm = raw[list(methods)[0]], raw[list(methods)[1]]
    out = {"scenes": [s.name for s in scenes], "methods": {}}
    for name, per_scene in raw.items():
        summ = summarise(per_scene)
        if "floor" in name:        # no path: a timing reference only
            summ.update(success_rate=math.nan, verified=0, returned=0, free=0)
        summ["cold_over_peer"] = pair_ratios(ours_cold, per_scene)
        summ["warm_over_peer"] = pair_ratios(ours_warm, per_scene)
        summ["cold_over_peer_cpu"] = pair_ratios(ours_cold, per_scene, "cpu")
        summ["warm_over_peer_cpu"] = pair_ratios(ours_warm, per_scene, "cpu")
        summ["per_scene"] = {s: {"median_ms": median(r.times), "p90_ms": p90(r.times),
                                 "free": sum(c.free for c in r.checks), "runs": len(r.checks),
                                 "ratio": median([c.ratio for c in r.checks if c.free]),
                                 "clearance": min([c.clearance for c in r.checks if c.returned], default=math.nan),
                                 "stages": {k: median(v) for k, v in r.stages.items()}}
                             for s, r in per_scene.items()}
        out["methods"][name] = summ
    return out


def section_grid(cfg, avail, log) -> dict:
    scene = workloads.grid_scene()
    out = {"scene": scene.name, "sizes": list(cfg.grid_sizes), "methods": {}}
    for n in cfg.grid_sizes:
        ours = Ours(cfg.checkpoint, grid_size=n)
        methods = {"ours cold": ours.cold, "ours warm": ours.warm}
        for name, fn in peer_methods(cfg, avail, n, (), with_ompl=False).items():
            methods[name.split(" ")[0] if "Dijkstra" not in name else "grid Dijkstra"] = fn
        raw = run_suite([scene], methods, cfg.scaling_reps, cfg.warmup, log=None)
        for name, per_scene in raw.items():
            s = summarise(per_scene)
            s.pop("stages", None) if name != "ours cold" else None
            out["methods"].setdefault(name, {})[str(n)] = s
        log(f"    grid {n}²: ours cold {out['methods']['ours cold'][str(n)]['median_ms']:.1f} ms")
    return out


def section_obstacles(cfg, avail, log) -> dict:
    ours = Ours(cfg.checkpoint, grid_size=cfg.grid)
    out = {"counts": list(cfg.obstacle_counts), "methods": {}}
    for k in cfg.obstacle_counts:
        scene = workloads.obstacle_scene(k)
        methods = {"ours cold": ours.cold, "ours warm": ours.warm}
        for name, fn in peer_methods(cfg, avail, cfg.grid, (), with_ompl=True).items():
            methods[name] = fn
        raw = run_suite([scene], methods, cfg.scaling_reps, cfg.warmup, reps_of=lambda nm, r: r, log=None)
        for name, per_scene in raw.items():
            out["methods"].setdefault(name, {})[str(k)] = summarise(per_scene)
        out.setdefault("composer", {})[str(k)] = composer_times(ours.planner, scene, cfg.scaling_reps * 4)
        log(f"    {k} discs: ours cold {out['methods']['ours cold'][str(k)]['median_ms']:.1f} ms, field "
            f"{out['methods']['ours cold'][str(k)]['stages']['field']['median']:.2f} ms")
    return out


def composer_times(planner, scene, reps: int) -> dict:
    """The compiled Composer alone on the 101² lattice (float32, one thread): exact, and with the planner's cut-off."""
    if not planner.compiled:
        return {}
    from metric_planner_ros.core.metric.composer_kernel import compose_rows, lattice_tiles
    from metric_planner_ros.core.metric.field import FIELD_CUTOFF, TILE
    tab = planner.field.tables(scene.obstacles, scene.goal)
    xs = np.linspace(scene.bounds[0], scene.bounds[1], 101)
    ys = np.linspace(scene.bounds[2], scene.bounds[3], 101)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    perm, ranges = lattice_tiles(101, TILE)    # as the planner tiles
    tiled = pts[perm]
    res = {}
    for name, fn in (("exact", lambda: compose_rows(tab, pts, np.float32)),
                     ("cutoff", lambda: compose_rows(tab, tiled, np.float32, ranges=ranges, cutoff=FIELD_CUTOFF))):
        fn()
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            ts.append((time.perf_counter() - t0) * 1e3)
        res[name] = median(ts)
    res["keypoints"] = tab.K
    return res


def section_profile(cfg, log) -> dict:
    try:
        from pyinstrument import Profiler
    except Exception as e:  # noqa: BLE001
        return {"available": False, "error": f"{type(e).__name__}: {e}"}
    ours = Ours(cfg.checkpoint, grid_size=cfg.grid)
    scenes = workloads.paper()
    for s in scenes[:2]:
        ours.cold(s)
    prof = Profiler(interval=0.0005)
    prof.start()
    for _ in range(3):
        for s in scenes:
            ours.cold(s)
    prof.stop()
    # self time per function and inclusive time of the planner's main functions, from the frame tree
    sess = prof.last_session
    root = sess.root_frame()
    total = root.time if root else 0.0
    selft: dict[str, float] = {}
    stage_time: dict[str, float] = {}
    names = {"_prepare", "_search", "smooth", "_exact_cost", "exact_cost", "path_cost", "compose_lie", "lie_field",
             "slot_params", "tables", "lattice", "compose_rows", "lattice_metric", "guarded_edges", "edge_costs",
             "shortest_tree", "refine_lbfgs", "path_samples", "metric_length", "entry_node", "polyline_clearance",
             "expsym"}

    def key(frame):
        return f"{frame.function} ({Path(frame.file_path or '?').name}:{frame.line_no})"

    def walk(frame, parent, open_names):
        if frame.function == "[self]" or frame.identifier.startswith("[self]"):
            if parent is not None:
                selft[key(parent)] = selft.get(key(parent), 0.0) + frame.time
            return
        own = frame.time - sum(c.time for c in frame.children)
        selft[key(frame)] = selft.get(key(frame), 0.0) + max(own, 0.0)
        if frame.function in names and frame.function not in open_names:
            stage_time[frame.function] = stage_time.get(frame.function, 0.0) + frame.time
            open_names = open_names | {frame.function}
        for c in frame.children:
            walk(c, frame, open_names)
    if root is not None:
        walk(root, None, frozenset())
    top = sorted(selft.items(), key=lambda kv: -kv[1])[:15]
    text = prof.output_text(unicode=False, color=False, show_all=False)
    return {"available": True, "total_s": total, "plans": 3 * len(scenes),
            "top_self": [(k, v, v / total if total else math.nan) for k, v in top],
            "inclusive": sorted(([k, v, v / total if total else math.nan] for k, v in stage_time.items()),
                                key=lambda r: -r[1]),
            "per_plan_ms": {k: 1e3 * v / (3 * len(scenes)) for k, v in stage_time.items()},
            "tree": text[:12000]}


# ---------------------------------------------------------------------------- main
def run(cfg: Config, log=print) -> dict:
    t_start = time.perf_counter()
    avail = peers.available()
    results = {"config": asdict(cfg), "machine": machine.info(), "peers_available": avail}
    ours = Ours(cfg.checkpoint, grid_size=cfg.grid)
    results["planner"] = {k: getattr(ours.planner, k) for k in ours.planner.OPTIONS}
    results["planner"]["weights"] = ours.planner.meta.get("source", "?")
    results["planner"]["untrained"] = bool(ours.planner.meta.get("untrained", False))
    results["planner"]["compiled"] = bool(getattr(ours.planner, "compiled", False))
    def section(name, fn):
        log(f"{name} ...")
        try:
            results[name] = fn()
        except Exception as e:  # noqa: BLE001 - one failing section must not lose the others
            import traceback
            results.setdefault("errors", {})[name] = traceback.format_exc()
            log(f"    {name} FAILED: {type(e).__name__}: {e}")

    if cfg.profile:
        section("profile", lambda: section_profile(cfg, log))
    section("paper", lambda: section_suite(cfg, avail, ours, workloads.paper(cfg.paper_scenes), cfg.paper_reps,
                                           cfg.rrtstar_budgets, log, floor=True))
    section("random", lambda: section_suite(cfg, avail, ours, workloads.random(cfg.random_scenes),
                                            cfg.random_reps, cfg.rrtstar_random, log))
    if cfg.scaling:
        section("grid", lambda: section_grid(cfg, avail, log))
        section("obstacles", lambda: section_obstacles(cfg, avail, log))
    if cfg.ros:
        from . import ros_bench
        section("ros", lambda: ros_bench.run(cfg, log))
    results["machine"]["load_average_at_end"] = [round(x, 2) for x in __import__("os").getloadavg()]
    results["wall_s"] = time.perf_counter() - t_start
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer scenes/repeats (a few minutes)")
    ap.add_argument("--tiny", action="store_true", help="the smoke-test configuration (seconds)")
    ap.add_argument("--out", default="docs/PERFORMANCE.md", help="Markdown report to write")
    ap.add_argument("--json", default=None, help="raw results (default: docs/results/bench.json beside --out's docs)")
    ap.add_argument("--before", default=None, help="results JSON of a run before the speed work, shown beside")
    ap.add_argument("--checkpoint", default=None, help="model checkpoint (default: the shipped weights)")
    ap.add_argument("--no-ros", action="store_true")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--mem-requests", type=int, default=None, help="plan requests for the memory test (0: skip)")
    ap.add_argument("--render", default=None, metavar="JSON",
                    help="only re-render --out from the raw results of an earlier run (no measuring)")
    args = ap.parse_args(argv)
    if args.render:
        results = json.loads(Path(args.render).read_text())
        before = json.loads(Path(args.before).read_text()) if args.before else None
        report.write(results, Path(args.out), before=before, json_path=Path(args.render))
        print(f"rendered {args.out} from {args.render}", file=sys.stderr)
        return 0
    cfg = Config.tiny() if args.tiny else Config.quick() if args.quick else Config()
    cfg.checkpoint = args.checkpoint
    if args.no_ros:
        cfg.ros = False
    if args.no_profile:
        cfg.profile = False
    if args.mem_requests is not None:
        cfg.mem_requests = args.mem_requests
    command = "python -m bench " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    log = lambda m: print(m, file=sys.stderr, flush=True)
    results = run(cfg, log)
    results["command"] = command.strip()
    out = Path(args.out)
    json_path = Path(args.json) if args.json else out.parent / "results" / (out.stem.lower() + ".json")
    before = json.loads(Path(args.before).read_text()) if args.before else None
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(results, indent=1, default=_jsonable))
    report.write(results, out, before=before, json_path=json_path)
    log(f"wrote {out} and {json_path} in {results['wall_s']:.1f} s")
    return 0


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)
