"""The training campaign behind docs/RESULTS.md and docs/TRAINING.md: every seed run and ablation, trained and
evaluated by one command.

    python -m metric_planner_ros.core.research.campaign --out /tmp/campaign [--jobs 2] [--only default paper]

Each run is ``metric-planner train`` (one torch thread) followed by ``metric-planner results --store-run``,
which evaluates the checkpoint on every suite in both modes into ``docs/results/runs/<run>.json`` (and copies
its loss history beside it). Checkpoints stay in ``--out``; a run whose stored evaluation already names the
current planner version is skipped, so the command can be resumed (``--train-only`` trains the missing
checkpoints and evaluates nothing; a later run without it evaluates them). ``--jobs`` runs that many at a time.

Runs (``RUNS``): the ``default`` recipe (issue 10) and the literal ``paper`` recipe, seeds 0-4 each; and one
leave-one-out ablation per lever of issue 10, seeds 1 and 2: the paper's absolute features, one training
scene, no near-identity supervision, the paper's unbounded goal term, the paper's softplus amplitude with
h_max = 20.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from .results import REPO, planner_version

SEEDS = (0, 1, 2, 3, 4)
ABLATION_SEEDS = (1, 2)
ABLATIONS = {   # lever of issue 10 -> TrainConfig overrides of the default recipe that remove it
    "abl_absfeat": {"model": {"features": "absolute"}},
    "abl_onescene": {"pool": 0, "scenes_per_step": 1},
    "abl_nofree": {"free_weight": 0.0},
    "abl_goalabs": {"model": {"goal": "absolute"}},
    "abl_softplus": {"model": {"amplitude": "softplus", "h_max": 20.0}},
}


def runs() -> dict[str, tuple[str, dict, int]]:
    """run name -> (recipe, overrides, seed)."""
    out = {f"{recipe}_s{seed}": (recipe, {}, seed) for recipe in ("default", "paper") for seed in SEEDS}
    for group, overrides in ABLATIONS.items():
        for seed in ABLATION_SEEDS:
            out[f"{group}_s{seed}"] = ("default", overrides, seed)
    return out


def _merged(recipe: str, overrides: dict) -> dict:
    """Overrides with ``model`` merged onto the recipe's own model overrides (a YAML for --config)."""
    from .train_config import recipe_config
    base = recipe_config(recipe)
    out = {k: v for k, v in overrides.items() if k != "model"}
    out["model"] = {**base.model, **overrides.get("model", {})}
    out["threads"] = 1
    return out


def run_one(name: str, recipe: str, overrides: dict, seed: int, out_dir: Path, runs_dir: Path, log,
            evaluate: bool = True) -> str:
    stored = runs_dir / f"{name}.json"
    if evaluate and stored.is_file() and json.loads(stored.read_text()).get("planner_version") == planner_version():
        return f"{name}: up to date"
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    ckpt = out_dir / f"{name}.pt"
    cfg = out_dir / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(_merged(recipe, overrides)))
    t0 = time.perf_counter()
    if not ckpt.is_file():
        subprocess.run([sys.executable, "-m", "metric_planner_ros.core.cli", "train", "--recipe", recipe, "--config",
                        str(cfg), "--seed", str(seed), "--out", str(ckpt), "--no-progress"], check=True, env=env,
                       cwd=REPO, stdout=subprocess.DEVNULL)
    t1 = time.perf_counter()
    if not evaluate:
        log(f"{name}: trained in {t1 - t0:.0f} s")
        return name
    subprocess.run([sys.executable, "-m", "metric_planner_ros.core.cli", "results", "--store-run", str(ckpt),
                    "--name", name, "--runs", str(runs_dir)], check=True, env=env, cwd=REPO, stdout=subprocess.DEVNULL)
    msg = f"{name}: trained in {t1 - t0:.0f} s, evaluated in {time.perf_counter() - t1:.0f} s"
    log(msg)
    return msg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m metric_planner_ros.core.research.campaign", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="directory for the checkpoints")
    ap.add_argument("--runs", type=Path, default=REPO / "docs" / "results" / "runs", help="stored evaluations")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", default=None, help="run-name prefixes to run (default: all)")
    ap.add_argument("--train-only", action="store_true", help="train the missing checkpoints, evaluate nothing")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    todo = {k: v for k, v in runs().items() if not args.only or any(k.startswith(p) for p in args.only)}
    log = lambda m: print(m, file=sys.stderr, flush=True)
    log(f"campaign: {len(todo)} runs, {args.jobs} at a time, planner version {planner_version()}")
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_one, name, *spec, args.out, args.runs, log, not args.train_only)
                   for name, spec in todo.items()]
        for f in futures:
            f.result()
    return 0


if __name__ == "__main__":
    sys.exit(main())
