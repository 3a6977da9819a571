"""``metric-planner results``: regenerate docs/RESULTS.md (and the figures) in one run.

It evaluates the shipped checkpoint on every suite in both modes, reads the stored per-run
evaluations of the recipe / ablation seed runs (``docs/results/runs/*.json``, written by the
training campaign, see docs/TRAINING.md), writes ``docs/results/summary.csv`` (one row per
run x suite x mode), the figures (``docs/figures``) and ``docs/RESULTS.md``.
"""
from __future__ import annotations

import csv
import json
import re
import statistics
import sys
import time
from pathlib import Path

from .results_sections import PAPER_BATCH, build_markdown

REPO = Path(__file__).resolve().parents[3]
SUITES = ("paper", "stress", "random", "corridor", "validation", "train",     # the paper's kinds
          "anywhere", "rooms", "clicks", "gaps", "traps",                       # issue 10, test splits
          "anywhere_val", "rooms_val", "gaps_val", "traps_val")                 # issue 10, validation splits

# ---------------------------------------------------------------------------- stored runs
RUN_RE = re.compile(r"^(?P<group>.+)_s(?P<seed>\d+)$")


def load_runs(runs_dir: Path) -> dict[str, dict[int, dict]]:
    """{group: {seed: evaluation}} from ``runs_dir/*.json`` (file name ``<group>_s<seed>.json``)."""
    out: dict[str, dict[int, dict]] = {}
    for p in sorted(runs_dir.glob("*.json")):
        m = RUN_RE.match(p.stem)
        if not m:
            continue
        out.setdefault(m["group"], {})[int(m["seed"])] = json.loads(p.read_text())
    return out


def write_summary_csv(runs: dict[str, dict[int, dict]], path: Path) -> Path:
    cols = ["group", "seed", "suite", "mode", "success", "feasible", "median_length_ratio", "max_length_ratio",
            "min_clearance", "median_pos_cost", "geomean_separation", "crossing_sep_ge_1e3", "crossing_scenes",
            "train_wall_s", "failed"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for g in sorted(runs):
            for seed in sorted(runs[g]):
                ev = runs[g][seed]
                for suite, mm in ev["suites"].items():
                    for mode, res in mm.items():
                        s = res["summary"]
                        w.writerow([g, seed, suite, mode, s["success"], s["feasible"], s["median_length_ratio"],
                                    s["max_length_ratio"], s["min_clearance"], s["median_pos_cost"],
                                    s["geomean_separation"], s["crossing_sep_ge_1e3"], s["crossing_scenes"],
                                    (ev.get("meta") or {}).get("wall_time_s"), " ".join(s["failed"])])
    return path


def run_results(out_md: Path, runs_dir: Path, fig_dir: Path, checkpoint=None, command="metric-planner results",
                figures: bool = True) -> Path:
    from ..metric.checkpoint import SHIPPED
    from .evaluate import evaluate_checkpoint
    t0 = time.perf_counter()
    ev = evaluate_checkpoint(checkpoint, SUITES)
    from ..metric.checkpoint import load_checkpoint
    _, meta = load_checkpoint(checkpoint or SHIPPED)
    runs = load_runs(runs_dir)
    # the issue-3 campaign (single-scene recipes; its "default" is today's "single"), for the paper's ablations
    runs3 = {g.replace("default", "single", 1): v for g, v in load_runs(runs_dir.parent / "runs_issue3").items()}
    write_summary_csv(runs, runs_dir.parent / "summary.csv")
    (runs_dir.parent / "shipped_eval.json").write_text(json.dumps(ev, separators=(",", ":")))
    figs: list[str] = []
    if figures:
        from .figures import make_figures
        hist = {}
        for g in ("paper",):
            for seed in sorted(runs.get(g, {})):
                p = runs_dir / f"{g}_s{seed}.csv"
                if p.is_file():
                    hist[f"paper recipe seed {seed} (ratio loss; not the same loss scale)"] = str(p)
                    break
        figs = [str(p) for p in make_figures(fig_dir, checkpoint, None,
                                             evals={s: ev["suites"][s]["guarded"] for s in ("paper", "random")},
                                             paper_numbers=PAPER_BATCH, extra_histories=hist)]
    wall = time.perf_counter() - t0
    meta = dict(meta, _version=planner_version(), _commit=source_commit(),
                _run_versions=sorted({e.get("planner_version", "unknown") for g in runs.values() for e in g.values()}))
    md = build_markdown(ev, runs, figs, wall, command, meta, runs3)
    out_md.write_text(md)
    return out_md


def source_commit() -> str:
    """The git commit of the sources (with "+ uncommitted changes" when the tree differs), or "unknown"."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head + (" + uncommitted changes" if dirty else "")) if head else "unknown"


def planner_version() -> str:
    """Short SHA-256 over the sources that determine evaluation results: the evaluation (``research/evaluate.py``,
    ``research/suites.py``), the planner (``plan/planner.py``), the checkpoint loader, and every core module they
    import at module level, transitively (lazy imports inside functions, such as the map planner's, do not
    count: a disc-scene evaluation never runs them), plus ``compile.py``."""
    import ast
    import hashlib
    core = Path(__file__).resolve().parents[1]
    todo = [core / "research" / "evaluate.py", core / "research" / "suites.py", core / "plan" / "planner.py",
            core / "metric" / "checkpoint.py", core / "compile.py"]
    seen: set = set()
    while todo:
        path = todo.pop()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = path.parent
                for _ in range(node.level - 1):
                    base = base.parent
                parts = (node.module or "").split(".") if node.module else []
                target = base.joinpath(*parts)
                if target.with_suffix(".py").is_file():
                    todo.append(target.with_suffix(".py"))
                elif target.is_dir():            # from . import x / from .pkg import mod
                    todo += [target / f"{a.name}.py" for a in node.names] + [target / "__init__.py"]
    h = hashlib.sha256()
    for p in sorted(seen):
        h.update(str(p.relative_to(core)).encode() + p.read_bytes())
    return h.hexdigest()[:12]


RUN_META_KEYS = ("recipe", "seed", "epochs", "wall_time_s", "data_time_s", "final", "diagnostics", "train_config",
                 "torch_version", "threads")


SCENE_SUITES_KEPT = ("paper", "stress", "corridor")     # per-scene rows stored for these suites only
SCENE_KEYS_KEPT = ("name", "obstacles", "feasible", "success", "pos_cost", "neg_cost", "separation",
                   "straight_penetrates", "length", "length_ratio", "clearance", "time_ms", "through_gap", "gap")


def compact_run(ev: dict) -> dict:
    """A stored run: every suite's summary; per-scene rows (fewer fields) only for SCENE_SUITES_KEPT."""
    out = {k: v for k, v in ev.items() if k != "suites"}
    out["suites"] = {}
    for suite, modes in ev["suites"].items():
        out["suites"][suite] = {}
        for mode, res in modes.items():
            r = {k: v for k, v in res.items() if k != "scenes"}
            if suite in SCENE_SUITES_KEPT:
                r["scenes"] = [{k: row[k] for k in SCENE_KEYS_KEPT if k in row} for row in res["scenes"]]
            out["suites"][suite][mode] = r
    return out


def store_run(checkpoint: str | Path, name: str, runs_dir: Path, copy_history: bool = True) -> Path:
    """Evaluate one trained checkpoint on every suite, both modes, into ``runs_dir/<name>.json``.

    ``name`` must be ``<group>_s<seed>`` (e.g. ``default_noframe_s2``); with ``copy_history`` the loss
    history next to the checkpoint is copied beside it (``<name>.csv``) when present.
    """
    import shutil
    from ..metric.checkpoint import load_checkpoint
    from .evaluate import evaluate_checkpoint
    if not RUN_RE.match(name):
        raise ValueError(f"run name {name!r} must look like <group>_s<seed>")
    t0 = time.perf_counter()
    ev = evaluate_checkpoint(checkpoint, SUITES)
    _, meta = load_checkpoint(checkpoint)
    ev["meta"] = {k: meta.get(k) for k in RUN_META_KEYS}
    ev["meta"]["diagnostics_v"] = 2
    ev["eval_wall_s"] = round(time.perf_counter() - t0, 1)
    ev["planner_version"] = planner_version()
    hist = Path(checkpoint).with_suffix(".csv")
    if hist.is_file():
        from .train import read_history
        h = read_history(hist)
        ev["meta"]["train_stats"] = {
            k: statistics.mean(row[k] for row in h) for k in ("pos_penetrating", "pos_penetrating_used")
            if h and k in h[0]}
    runs_dir.mkdir(parents=True, exist_ok=True)
    out = runs_dir / f"{name}.json"
    out.write_text(json.dumps(compact_run(ev), separators=(",", ":")))
    if hist.is_file() and copy_history:
        shutil.copyfile(hist, runs_dir / f"{name}.csv")
    return out


def cmd_results(args) -> int:
    if args.store_run:
        if not args.name:
            print("error: --store-run needs --name <group>_s<seed>", file=sys.stderr)
            return 2
        print(f"wrote {store_run(args.store_run, args.name, Path(args.runs))}")
        return 0
    cmd = "metric-planner results" + ("" if args.out == "docs/RESULTS.md" else f" --out {args.out}")
    p = run_results(Path(args.out), Path(args.runs), Path(args.figures), args.checkpoint, cmd,
                    figures=not args.no_figures)
    print(f"wrote {p}")
    return 0


def add_cli(subparsers) -> None:
    p = subparsers.add_parser("results", help="regenerate docs/RESULTS.md (+ figures) from one run")
    p.add_argument("--out", default="docs/RESULTS.md")
    p.add_argument("--runs", default="docs/results/runs", help="stored seed-run evaluations (*.json)")
    p.add_argument("--figures", default="docs/figures")
    p.add_argument("--checkpoint", default=None, help="model to report (default: the shipped weights)")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--store-run", default=None, metavar="CKPT",
                   help="instead: evaluate one seed-run checkpoint on every suite into RUNS/<name>.json")
    p.add_argument("--name", default=None, help="run name for --store-run, <group>_s<seed>")
    p.set_defaults(func=cmd_results)
