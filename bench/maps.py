"""``python -m bench.maps [--quick] [--out DIR]``: planning on real maps (issue 12), ours and peers, same run.

Maps: Nav2's TurtleBot3 sandbox (``config/maps/tb3_sandbox.yaml``), generated maps of every kind
(``core.research.maps``: rooms, corridors, warehouse, blobs, doorways) with several seeds, sizes (not square),
resolutions and origins far from 0, ``warehouse_large`` (1000 x 1700 cells at 3 cm), doorways maps up to 2000 x
2000 cells at 0.05 and 0.025 m (doors 0.5-4 free cells wider than the inflated robot) and a 2000 x 2000 blobs map
(random obstacles, like Nav2's planner-benchmark maps). Robot radius 0.2 m.

Per map, seeded random feasible queries between cell centres: start and goal in *safe* cells (exact distance
from the centre to every blocked square > robot_radius: Nav2's inscribed-radius convention) that the length
reference connects; a quarter of the starts and of the other goals are near walls (centre clearance < r + 2
cells), every second goal is a long one (among the farthest fifth of the reachable cells). For every query:

* ours, first plan: ``prepare_map`` + ``plan_map`` on a fresh planner cache (the first ``first`` queries of a
  map, each with its own preparation), and later plans: ``plan_map`` on a prepared map (every query);
* the length reference: the 16-neighbour grid optimum at map resolution (scipy csgraph Dijkstra on the safe
  cells, 16-neighbour edges whose segments stay in safe cells);
* the speed baseline: a bare scipy 8-neighbour Dijkstra on the same safe cells (CSR graph build + one
  single-source search; the safe-cell mask, like a costmap, is given);
* pyastar2d (8-connected A* on the same safe cells) and OMPL RRTConnect + simplify (a grid validity checker
  with a margin for the motion-checking step, so its checked motions are collision-free);
* every returned path is checked by ``bench.map_geometry.DenseChecker`` (independent of the planner's
  collision code) against the blocked squares grown by the robot radius: a *false claim* is a path reported
  successful that this check does not certify collision-free.

Writes ``DIR/maps.json`` (every figure) and ``DIR/maps.md`` (the "Real maps (issue 12)" section);
``--update-doc docs/PERFORMANCE.md`` puts that section into the page (``python -m bench`` keeps it there).
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import json
import math
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra

from . import machine
from .map_geometry import OFFSETS_8, DenseChecker, _point_distance, centre_clearance, chain, grid_graph, \
    reference_graph
from .maps_report import render, summaries, update_doc
from .measure import median

REPO = Path(__file__).resolve().parents[1]
SANDBOX = REPO / "config" / "maps" / "tb3_sandbox.yaml"
ROBOT = 0.2


@dataclass
class MapSpec:
    """One map of the bench: a map_server YAML (``path``) or a generated map (kind, seed, size, origin)."""

    name: str
    kind: str
    seed: int = 0
    kw: dict = field(default_factory=dict)     # width, height, resolution for the generator
    origin: tuple | None = None                # None: as generated (centred on 0) or as in the YAML
    path: str | None = None
    queries: int = 12
    first: int = 3                             # first plans (each a fresh preparation) on the first queries

    def build(self):
        from metric_planner_ros.core.research import maps
        from metric_planner_ros.core.world.occupancy import load_map
        m = load_map(self.path) if self.path else maps.generate(self.kind, self.seed, **self.kw)
        return m.with_(origin=(float(self.origin[0]), float(self.origin[1]), 0.0)) if self.origin else m


def full_specs(queries: int = 12, first: int = 3) -> list[MapSpec]:
    g = lambda kind, seed, w, h, res, origin=None: MapSpec(f"{kind} s{seed} {w}x{h}@{res:g}", kind, seed,
                                                           {"width": w, "height": h, "resolution": res}, origin,
                                                           queries=queries, first=first)
    specs = []
    if SANDBOX.is_file():
        specs.append(MapSpec("tb3_sandbox 384x384@0.05", "tb3_sandbox", path=str(SANDBOX), queries=queries,
                             first=first))
    specs += [
        g("rooms", 0, 400, 300, 0.05), g("rooms", 1, 257, 611, 0.05, (1523.7, -847.2)),
        g("rooms", 2, 700, 450, 0.04, (-3000.15, 12.3)),
        g("corridors", 0, 400, 400, 0.05), g("corridors", 1, 333, 517, 0.05, (250.0, 4000.5)),
        g("corridors", 2, 600, 260, 0.04, (-812.4, -1999.9)),
        g("warehouse", 0, 600, 400, 0.05), g("warehouse", 1, 380, 720, 0.05, (10000.0, -50.5)),
        g("warehouse", 2, 900, 500, 0.03, (-123.45, 678.9)),
        g("blobs", 0, 400, 400, 0.05), g("blobs", 1, 300, 500, 0.05, (-5000.0, 5000.0)),
        g("blobs", 2, 650, 350, 0.04, (77.7, -8888.8)),
        MapSpec("warehouse_large s0 1000x1700@0.03", "warehouse_large", 0, queries=queries, first=first),
        # issue 17: doors and corridors a 0.2 m robot barely fits through (0.5-4 free cells), up to 2000 x 2000
        g("doorways", 0, 400, 300, 0.05), g("doorways", 1, 333, 517, 0.025, (250.3, -40.1)),
        g("doorways", 2, 1000, 1000, 0.05, (-512.0, 77.7)), g("doorways", 3, 2000, 2000, 0.025, (10.0, 10.0)),
        g("doorways", 4, 2000, 2000, 0.05),
        # a random-obstacle world like Nav2's planner benchmark maps (2000 x 2000 cells at 0.05 m)
        g("blobs", 3, 2000, 2000, 0.05),
    ]
    return specs


def quick_specs() -> list[MapSpec]:
    """The smoke test's run: one tiny generated map off the origin, 3 queries."""
    return [MapSpec("rooms s0 96x64@0.05", "rooms", 0, {"width": 96, "height": 64, "resolution": 0.05},
                    (512.3, -207.9), queries=3, first=1)]


# ---------------------------------------------------------------------------- queries
def make_queries(rng, safe, near, graph, n: int):
    """n feasible queries (start cell, goal cell, reference length m, reference path nodes)."""
    safe_idx, near_idx = np.flatnonzero(safe.ravel()), np.flatnonzero(near.ravel())
    out = []
    tries = 0
    while len(out) < n and tries < 50 * n:
        tries += 1
        pool = near_idx if (len(near_idx) and rng.random() < 0.25) else safe_idx
        s = int(pool[rng.integers(len(pool))])
        dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
        reach = np.isfinite(dist)
        reach[s] = False
        cand = np.flatnonzero(reach)
        if len(cand) == 0:
            continue
        if len(out) % 2 == 1:                                   # a long query: the farthest fifth
            cand = cand[dist[cand] >= np.quantile(dist[cand], 0.8)]
        elif rng.random() < 0.25 and near.ravel()[cand].any():
            cand = cand[near.ravel()[cand]]
        t = int(cand[rng.integers(len(cand))])
        out.append((s, t, float(dist[t]), chain(pred, s, t)))
    return out


def cell_xy(m, flat: int) -> np.ndarray:
    i, j = divmod(int(flat), m.width)
    return np.array(m.map_to_world(j, i), dtype=float)


# ---------------------------------------------------------------------------- peers
def baseline(safe, res, s: int, t: int) -> dict:
    """Bare scipy 8-neighbour Dijkstra: CSR graph build over the safe cells + one single-source search."""
    c0, t0 = time.thread_time(), time.perf_counter()
    g = grid_graph(safe, res, OFFSETS_8, through=False)
    t1 = time.perf_counter()
    dist = dijkstra(g, indices=s, return_predecessors=False)
    t2, c2 = time.perf_counter(), time.thread_time()
    return {"ms": (t2 - t0) * 1e3, "cpu_ms": (c2 - c0) * 1e3, "build_ms": (t1 - t0) * 1e3, "search_ms": (t2 - t1) * 1e3,
            "length": float(dist[t]) if math.isfinite(dist[t]) else None}


def run_pyastar(m, safe, s: int, t: int):
    import pyastar2d
    t0 = time.perf_counter()
    weights = np.where(safe, np.float32(1.0), np.float32(np.inf)).astype(np.float32)
    ij = pyastar2d.astar_path(weights, divmod(s, m.width), divmod(t, m.width), allow_diagonal=True)
    ms = (time.perf_counter() - t0) * 1e3
    if ij is None or not len(ij):
        return np.zeros((0, 2)), ms, False
    x, y = m.map_to_world(ij[:, 1], ij[:, 0])
    return np.stack([x, y], -1), ms, True


class OmplGrid:
    """OMPL RRTConnect + simplify on the map's bounds with a plain-Python grid validity checker.

    Motions are checked every ``step`` = half a cell (validity checking resolution step / the space's
    extent: a fixed fraction such as 0.001 would be 5 cm on a 50 m map and let motions cut corners). A state
    is valid when its exact distance to the blocked squares exceeds r + step/2, so every point of a checked
    motion clears r. The check is a table lookup for the cells that are surely clear (centre clearance >
    r + step/2 + half a cell diagonal) or surely not, the exact point distance otherwise."""

    def __init__(self, m, cc, r: float):
        self.m, self.r = m, r
        res = m.resolution
        self.step = res / 2
        margin = self.step / 2
        diag = res * math.sqrt(0.5)
        self.ok = (cc > r + margin + diag).ravel().tobytes()
        self.bad = (cc <= r + margin - diag).ravel().tobytes()
        self.blocked = np.ascontiguousarray(m.blocked)
        self.K = int(math.ceil((r + margin) / res)) + 2
        self.limit = r + margin

    def plan(self, start, goal, budget: float):
        from .peers import _ompl, ompl_problem, ompl_solution
        _, og, _ = _ompl(1)
        m, res = self.m, self.m.resolution
        ox, oy = m.origin[:2]
        W, H = m.width, m.height
        ok, bad, blocked, K, limit = self.ok, self.bad, self.blocked, self.K, self.limit
        pd = _point_distance

        def valid(state) -> bool:
            x, y = state[0], state[1]
            j, i = int((x - ox) // res), int((y - oy) // res)
            if i < 0 or j < 0 or i >= H or j >= W:
                return False
            k = i * W + j
            if ok[k]:
                return True
            if bad[k]:
                return False
            return pd(blocked, res, ox, oy, x, y, K) > limit

        t0 = time.perf_counter()
        xmin, xmax, ymin, ymax = m.bounds
        ss, si, st, gl = ompl_problem(m.bounds, valid, self.step / math.hypot(xmax - xmin, ymax - ymin), start, goal)
        ss.setPlanner(og.RRTConnect(si))
        path, solved = np.zeros((0, 2)), False
        self.endpoints_valid = valid(st) and valid(gl)
        if self.endpoints_valid:
            ss.solve(budget)
            solved = bool(ss.haveExactSolutionPath())
        if solved:
            path = ompl_solution(ss, simplify=True)
        return path, (time.perf_counter() - t0) * 1e3, solved


# ---------------------------------------------------------------------------- one map
def _plan_row(r, ms: float, check: dict) -> dict:
    return {"ms": ms, "success": bool(r.success), "reason": r.reason, "length": float(r.length) if r.success else None,
            "clearance_reported": float(r.clearance) if r.success and math.isfinite(r.clearance) else None,
            "refined": bool(getattr(r, "refined", False)), "timings": {k: float(v) for k, v in r.timings.items()},
            "expanded": int(getattr(r, "expanded", 0)), "check": check}


def run_map(spec: MapSpec, planner, avail: dict, cfg, log, m=None) -> dict:
    """Every figure of one map (``m``: the map, when the caller has built it already)."""
    m = spec.build() if m is None else m
    res, r = m.resolution, cfg.robot_radius
    t0 = time.perf_counter()
    cc = centre_clearance(m.blocked, res, r + 4 * res)
    safe = cc > r
    near = safe & (cc <= r + 2 * res)
    ref = reference_graph(safe, res)
    rng = np.random.default_rng(int(hashlib.sha256(f"{cfg.seed}:{spec.name}".encode()).hexdigest()[:8], 16))
    queries = make_queries(rng, safe, near, ref, spec.queries)
    checker = DenseChecker(m.blocked, res, m.origin[:2], r)
    ompl = OmplGrid(m, cc, r) if "ompl" in cfg.peers and not avail["ompl"] else None
    setup_s = time.perf_counter() - t0
    out = {"name": spec.name, "kind": spec.kind, "seed": spec.seed, "width": m.width, "height": m.height,
           "resolution": res, "origin": list(m.origin[:2]), "cells": m.width * m.height,
           "blocked": int(m.blocked.sum()), "safe_cells": int(safe.sum()), "setup_s": setup_s, "first": [],
           "queries": []}
    # first plans: a fresh preparation each (planner cache cleared), on the first queries
    prep = None
    for k, (s, t, _, _) in enumerate(queries[:spec.first]):
        planner.clear_cache()
        prep = None
        gc.collect()
        a, b = cell_xy(m, s), cell_xy(m, t)
        c1, t1 = time.thread_time(), time.perf_counter()
        prep = planner.prepare_map(m, robot_radius=r)
        t2 = time.perf_counter()
        pr = planner.plan_map(prep, a, b)
        t3, c3 = time.perf_counter(), time.thread_time()
        out["first"].append({"query": k, "ms": (t3 - t1) * 1e3, "cpu_ms": (c3 - c1) * 1e3, "prepare_ms": (t2 - t1) * 1e3,
                             "plan_ms": (t3 - t2) * 1e3, "prepare_timings": dict(prep.timings),
                             "success": bool(pr.success)})
    if prep is None:
        prep = planner.prepare_map(m, robot_radius=r)
    out["n_discs"], out["reusable"] = int(prep.n_discs), bool(prep.reusable)
    out["lattice"] = [prep.lattice.nx, prep.lattice.ny]
    for k, (s, t, ref_len, ref_nodes) in enumerate(queries):
        a, b = cell_xy(m, s), cell_xy(m, t)
        q = {"start": a.tolist(), "goal": b.tolist(), "start_cell": int(s), "goal_cell": int(t),
             "euclid": float(np.hypot(*(b - a))), "ref_length": ref_len,
             "start_clearance": float(cc.ravel()[s] - r), "goal_clearance": float(cc.ravel()[t] - r)}
        ref_path = np.array([cell_xy(m, v) for v in ref_nodes])
        q["ref_check"] = {k2: v for k2, v in checker.check(ref_path, a, b).items() if k2 in ("free", "clearance")}
        c1, t1 = time.thread_time(), time.perf_counter()
        pr = planner.plan_map(prep, a, b)
        ms, cpu = (time.perf_counter() - t1) * 1e3, (time.thread_time() - c1) * 1e3
        q["ours"] = _plan_row(pr, ms, checker.check(pr.path, a, b) if len(pr.path) >= 2 else checker.check([]))
        q["ours"]["cpu_ms"] = cpu
        q["baseline"] = baseline(safe, res, s, t)
        if "pyastar2d" in cfg.peers and not avail["pyastar2d"]:
            path, pms, solved = run_pyastar(m, safe, s, t)
            q["pyastar2d"] = {"ms": pms, "success": solved, "check": checker.check(path, a, b)}
        if ompl is not None:
            path, oms, solved = ompl.plan(a, b, cfg.ompl_budget)
            q["ompl"] = {"ms": oms, "success": solved, "endpoints_valid": ompl.endpoints_valid,
                         "check": checker.check(path, a, b)}
        out["queries"].append(q)
    first_ms = [f["ms"] for f in out["first"]]
    later = [q["ours"]["ms"] for q in out["queries"]]
    ok = sum(q["ours"]["success"] for q in out["queries"])
    log(f"  {spec.name}: {m.width}x{m.height} cells, {out['n_discs']} discs, {len(queries)} queries, ours {ok} ok; "
        f"first plan {median(first_ms):.0f} ms, later {median(later):.1f} ms (median); "
        f"baseline {median([q['baseline']['ms'] for q in out['queries']]):.0f} ms")
    return out


# ---------------------------------------------------------------------------- run
@dataclass
class Config:
    quick: bool = False
    out: str = str(REPO / "docs" / "results")
    checkpoint: str | None = None
    seed: int = 0
    queries: int = 12
    first: int = 3
    robot_radius: float = ROBOT
    peers: tuple = ("pyastar2d", "ompl")
    ompl_budget: float = 10.0
    only: str | None = None                   # substring of map names to run
    cost_weight: float | None = None          # the planner's cost_weight (None: its default; 0: the metric alone)
    max_cells_goal_dependent: int = 400_000   # a model whose field sees the goal recomputes it per query


def _warm_up(planner, r):
    """Compile (or load) every kernel a map plan and the bench's checks use, on a tiny map."""
    from metric_planner_ros.core.plan.map_collision import segments_within
    from metric_planner_ros.core.research import maps
    from metric_planner_ros.core.world.occupancy import OccupancyMap
    m = maps.generate("rooms", 0, width=40, height=32, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=r * 0.25)
    free = np.argwhere(~prep.unsafe)
    a = np.array(m.map_to_world(free[0][1], free[0][0]))
    b = np.array(m.map_to_world(free[-1][1], free[-1][0]))
    planner.plan_map(prep, a, b)
    segments_within(prep.grid, np.stack([a, b]), r)         # the smoother's repair (its first use would pay the load)
    DenseChecker(m.blocked, m.resolution, m.origin[:2], r).check(np.stack([a, b]))
    centre_clearance(m.blocked, m.resolution, 0.3)
    # and a map with an unknown border (the planned part is a copy of a sub-block: a writeable array, another
    # kernel signature than a whole read-only map's) and more discs than the features' brute-force sums take
    big = maps.generate("rooms", 1, width=320, height=260, resolution=0.05)
    planner.prepare_map(OccupancyMap(np.pad(big.occupancy, 40, constant_values=-1), big.resolution, big.origin),
                        robot_radius=r)
    return prep.reusable


def run(cfg: Config, log=print) -> dict:
    from metric_planner_ros.core import MetricPlanner
    from .peers import available
    t_start = time.perf_counter()
    avail = {k: v for k, v in available().items() if k in cfg.peers}
    planner = MetricPlanner.load(cfg.checkpoint, **({} if cfg.cost_weight is None else
                                                     {"cost_weight": float(cfg.cost_weight)}))
    reusable = _warm_up(planner, cfg.robot_radius)
    src = Path(planner.meta.get("source", "") or "")
    sha = hashlib.sha256(src.read_bytes()).hexdigest() if src.is_file() else "?"
    c = planner.model.cfg
    res = {"meta": machine.info(), "seed": cfg.seed, "robot_radius": cfg.robot_radius, "ompl_budget": cfg.ompl_budget,
           "avail": avail, "config": asdict(cfg), "skipped": [],
           "planner": {"weights": str(src) if src.name else "untrained", "sha256": sha, "reusable": bool(reusable),
                       "config": f"features={c.features}, goal={c.goal}, amplitude={c.amplitude}, h_max={c.h_max}",
                       "options": ", ".join(f"{k}={getattr(planner, k)}" for k in
                                            ("neighbourhood", "guard_margin", "refine_iters", "refine_points",
                                             "cost_step", "cost_weight"))},
           "maps": []}
    specs = quick_specs() if cfg.quick else full_specs(cfg.queries, cfg.first)
    if cfg.only:
        specs = [s for s in specs if cfg.only in s.name]
    for i, spec in enumerate(specs):
        log(f"[{i + 1}/{len(specs)}] {spec.name} ...")
        m = None
        if not reusable:
            m = spec.build()
            if m.width * m.height > cfg.max_cells_goal_dependent:
                note = (f"{spec.name}: the model's obstacle terms see the goal (not goal-free), so every query "
                        f"recomputes the field on {m.width * m.height} cells; over max_cells_goal_dependent")
                res["skipped"].append(note)
                log("  skipped: " + note)
                continue
        res["maps"].append(run_map(spec, planner, avail, cfg, log, m))
    res["summary"] = summaries(res["maps"])
    res["wall_s"] = time.perf_counter() - t_start
    res["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    return res


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.maps", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one tiny map, 3 queries (the smoke test's run)")
    ap.add_argument("--out", default=Config.out, help="directory for maps.json and maps.md (default docs/results)")
    ap.add_argument("--checkpoint", default=None, help="weights (default: the shipped ones)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--queries", type=int, default=Config.queries, help="queries per map (full run)")
    ap.add_argument("--first", type=int, default=Config.first, help="first plans per map (full run)")
    ap.add_argument("--ompl-budget", type=float, default=None, help="OMPL solve time per query, s (10; quick 2)")
    ap.add_argument("--no-peers", action="store_true", help="skip pyastar2d and OMPL")
    ap.add_argument("--only", default=None, help="run only maps whose name contains this")
    ap.add_argument("--update-doc", default=None, help="put the section into this Markdown file (docs/PERFORMANCE.md)")
    ap.add_argument("--before", default=None, help="maps.json of an earlier run: a before/after table")
    ap.add_argument("--cost-weight", type=float, default=None,
                    help="the planner's cost_weight (default: its own; 0: the learned metric's shortest geodesics, "
                         "what the length reference measures)")
    ap.add_argument("--quality", action="store_true",
                    help="also the path-quality section on Nav2's costmap (python -m bench.maps_quality)")
    args = ap.parse_args(argv)
    cfg = Config(quick=args.quick, out=args.out, checkpoint=args.checkpoint, seed=args.seed, queries=args.queries,
                 first=args.first, peers=() if args.no_peers else Config.peers, only=args.only,
                 ompl_budget=args.ompl_budget if args.ompl_budget is not None else (2.0 if args.quick else 10.0),
                 cost_weight=args.cost_weight)
    res = run(cfg, log=lambda s: print(s, file=sys.stderr, flush=True))
    if args.before:
        b = json.loads(Path(args.before).read_text())
        res["before"] = {k: b.get(k) for k in ("command", "meta", "summary", "note")}
        res["before"]["maps"] = [{"kind": mp["kind"], "n_discs": mp["n_discs"]} for mp in b["maps"]]
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    res["command"] = "python -m bench.maps " + " ".join(shlex.quote(a) for a in (argv if argv is not None
                                                                                 else sys.argv[1:]))
    res["command"] = res["command"].strip()
    jpath = out / "maps.json"
    try:
        res["json"] = jpath.resolve().relative_to(REPO).as_posix()
    except ValueError:
        res["json"] = str(jpath)
    jpath.write_text(json.dumps(_jsonable(res), indent=1))
    md = render(res)
    (out / "maps.md").write_text(md)
    if args.update_doc:
        update_doc(Path(args.update_doc), md)
    print(md)
    if args.quality:
        from . import maps_quality
        q = ["--out", str(out), "--ompl-budget", str(min(cfg.ompl_budget, 2.0))]
        return maps_quality.main(q + (["--update-doc", args.update_doc] if args.update_doc else [])
                                 + (["--only", cfg.only] if cfg.only else []))
    return 0


if __name__ == "__main__":
    sys.exit(main())
