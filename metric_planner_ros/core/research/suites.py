"""Evaluation scene suites: the paper's scenes, stress tests, random, corridor and validation sets.

Scenes are plain dicts in the YAML scene form (``name, bounds, start, goal, obstacles``), which
``Scene.from_dict`` accepts.  File-backed suites live in ``config/scenes/`` at the repository
root (installed to ``share/metric_planner_ros/config/scenes``):

* ``train.yaml``      the training scene (a single scene file);
* ``paper.yaml``      the paper's 12 zero-shot scenes (Table "Per-scene breakdown");
* ``stress.yaml``     the 8 compositional stress tests (dense 4-6 obstacles, overlapping pairs);
* ``random.yaml``     the 100 random scenes, a frozen copy of :func:`random_suite` ``(100, 0)``;
* ``validation.yaml`` model-selection scenes, a frozen copy of :func:`validation_suite`.

``random`` and ``corridor`` are generated in code; ``random.yaml`` and ``validation.yaml`` are
regenerated with ``python -m metric_planner_ros.core.research.suites --write-random --write-validation``.

Random suite choices (the paper gives only "1-6 obstacles with random positions in
[-0.8, 0.8]^2"): radius 0.3 for every disc (the radius of every other scene in the paper),
start (-1, -1), goal (1, 1), bounds [-1.5, 1.5]^2; a sampled disc that would cover the start or
the goal (centre distance <= radius + ``TERMINAL_MARGIN``) is resampled.  Centres are rounded to
4 decimals so that the YAML copy is exact.  With these parameters every scene is feasible
(discs never reach the bounds and the ray from start/goal away from the square is free).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import yaml

from ..world.scene import dump_yaml

__all__ = [
    "SCENE_KEYS", "DEFAULT_BOUNDS", "DEFAULT_START", "DEFAULT_GOAL", "NAMED_SUITES",
    "random_suite", "corridor_suite", "validation_suite", "load_named_suite", "load_suite_file",
    "scenes_dir", "write_suite", "make_scene", "main",
]

SCENE_KEYS = ("name", "bounds", "start", "goal", "obstacles")
DEFAULT_BOUNDS = [-1.5, 1.5, -1.5, 1.5]
DEFAULT_START = [-1.0, -1.0]
DEFAULT_GOAL = [1.0, 1.0]
RADIUS = 0.3
TERMINAL_MARGIN = 0.0          # extra clearance kept between start/goal and a sampled disc rim
CORRIDOR_GAPS = (0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)

RANDOM_SEED = 0
VALIDATION_SEED = 20240613     # deliberately unrelated to the random-suite seed
VALIDATION_COUNT = 18          # random scenes; plus VALIDATION_CORRIDOR_GAPS corridors
VALIDATION_CORRIDOR_GAPS = (0.15, 0.25)   # not among CORRIDOR_GAPS
VALIDATION_RADIUS = (0.2, 0.35)
VALIDATION_OBSTACLES = (1, 5)

GENERALIZATION_SUITES = ("anywhere", "rooms", "clicks", "gaps", "traps")   # research.generalization
NAMED_SUITES = ("paper", "stress", "random", "corridor", "validation", "train", *GENERALIZATION_SUITES,
                *(f"{s}_val" for s in GENERALIZATION_SUITES), "generalization", "generalization_val")
_FILES = {"paper": "paper.yaml", "stress": "stress.yaml", "validation": "validation.yaml",
          "train": "train.yaml", "random": "random.yaml",
          **{s: f"{s}_test.yaml" for s in GENERALIZATION_SUITES},
          **{f"{s}_val": f"{s}_val.yaml" for s in GENERALIZATION_SUITES}}
PACKAGE = "metric_planner_ros"

VALIDATION_COMMAND = "python -m metric_planner_ros.core.research.suites --write-validation"
RANDOM_COMMAND = "python -m metric_planner_ros.core.research.suites --write-random"


# ---------------------------------------------------------------------------- scene dicts
def make_scene(name: str, obstacles: Iterable[Sequence[float]] = (), start=DEFAULT_START,
               goal=DEFAULT_GOAL, bounds=DEFAULT_BOUNDS) -> dict:
    """A scene dict in the YAML form with plain Python floats."""
    return {
        "name": str(name),
        "bounds": [float(v) for v in bounds],
        "start": [float(v) for v in start],
        "goal": [float(v) for v in goal],
        "obstacles": [[float(v) for v in row] for row in obstacles],
    }


def _covers(x: float, y: float, r: float, p: Sequence[float], margin: float) -> bool:
    return math.hypot(x - p[0], y - p[1]) <= r + margin


def _sample_scene(rng: np.random.Generator, name: str, n_range: tuple[int, int],
                  radius: float | tuple[float, float], centre_range=(-0.8, 0.8)) -> dict:
    k = int(rng.integers(n_range[0], n_range[1] + 1))
    obstacles = []
    while len(obstacles) < k:
        x, y = (round(float(v), 4) for v in rng.uniform(centre_range[0], centre_range[1], 2))
        if isinstance(radius, tuple):
            r = round(float(rng.uniform(radius[0], radius[1])), 3)
        else:
            r = float(radius)
        if _covers(x, y, r, DEFAULT_START, TERMINAL_MARGIN) or _covers(x, y, r, DEFAULT_GOAL, TERMINAL_MARGIN):
            continue  # resample this obstacle
        obstacles.append([x, y, r])
    return make_scene(name, obstacles)


def _feasible(scene: dict) -> bool:
    from ..world.exact import shortest_path
    return math.isfinite(shortest_path(scene["start"], scene["goal"], scene["obstacles"], scene["bounds"])[0])


def random_suite(n: int = 100, seed: int = RANDOM_SEED) -> list[dict]:
    """n random scenes ``random_000...``: 1-6 discs of radius 0.3, centres uniform in [-0.8, 0.8]^2.

    Deterministic for a seed.  A scene that had no collision-free path would be redrawn (cannot
    happen with these parameters, see the module docstring; kept as a guard).
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        while True:
            scene = _sample_scene(rng, f"random_{i:03d}", (1, 6), RADIUS)
            if _feasible(scene):
                break
        out.append(scene)
    return out


def _corridor_scene(name: str, gap: float, radius: float = RADIUS) -> dict:
    # centres on the anti-diagonal through the midpoint of start and goal, symmetric about the
    # start-goal line, each at distance radius + gap/2 from it: rim-to-rim gap = gap exactly.
    s, g = np.asarray(DEFAULT_START), np.asarray(DEFAULT_GOAL)
    mid = 0.5 * (s + g)
    u = (g - s) / np.linalg.norm(g - s)
    nrm = np.array([-u[1], u[0]])
    off = radius + 0.5 * gap
    c1, c2 = mid + off * nrm, mid - off * nrm
    return make_scene(name, [[c1[0], c1[1], radius], [c2[0], c2[1], radius]])


def corridor_suite(gaps: Sequence[float] = CORRIDOR_GAPS) -> list[dict]:
    """Two r=0.3 discs straddling the start-goal line with rim-to-rim gap ``gap``: ``corridor_<gap>``."""
    return [_corridor_scene(f"corridor_{gap:g}", float(gap)) for gap in gaps]


def validation_suite() -> list[dict]:
    """Model-selection scenes (never used for reporting): 18 random + 2 corridor scenes.

    A different seed and a slightly different distribution from :func:`random_suite`: 1-5 discs
    with radius uniform in [0.2, 0.35], centres uniform in [-0.8, 0.8]^2; corridors with gaps
    0.15 and 0.25 (not in the corridor suite).
    """
    rng = np.random.default_rng(VALIDATION_SEED)
    out = []
    for i in range(VALIDATION_COUNT):
        while True:
            scene = _sample_scene(rng, f"val_{i:03d}", VALIDATION_OBSTACLES, VALIDATION_RADIUS)
            if _feasible(scene):
                break
        out.append(scene)
    out += [_corridor_scene(f"val_corridor_{gap:g}", gap) for gap in VALIDATION_CORRIDOR_GAPS]
    return out


# ---------------------------------------------------------------------------- files
def scenes_dir() -> Path:
    """The scene-suite directory: ``<repo>/config/scenes`` or the installed share directory."""
    candidates = [Path(__file__).resolve().parents[3] / "config" / "scenes"]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / "config" / "scenes")
    except Exception:  # ament not installed, or package not found: fall through
        pass
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError("scene directory not found; looked in: " + ", ".join(str(c) for c in candidates))


def _check_keys(d, where: str) -> dict:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: a scene must be a mapping, got {type(d).__name__}")
    missing = [k for k in SCENE_KEYS if k not in d]
    unknown = [k for k in d if k not in SCENE_KEYS]
    if missing or unknown:
        raise ValueError(f"{where}: missing keys {missing}, unknown keys {unknown}")
    out = make_scene(d["name"], d["obstacles"] or [], d["start"], d["goal"], d["bounds"])
    return out


def load_suite_file(path: str | Path) -> list[dict]:
    """Scene dicts from a suite file (``scenes: [...]``) or a single-scene file."""
    path = Path(path)
    data = yaml.safe_load(path.read_text())
    if isinstance(data, dict) and "scenes" in data:
        items = data["scenes"]
        if not isinstance(items, list):
            raise ValueError(f"{path}: 'scenes' must be a list")
        return [_check_keys(d, f"{path} scenes[{i}]") for i, d in enumerate(items)]
    return [_check_keys(data, str(path))]


def load_named_suite(name: str) -> list[dict]:
    """Scene dicts for a named suite: paper, stress, random, corridor, validation, train, or a
    generalization suite (anywhere, rooms, clicks, gaps, traps: the test files; ``<suite>_val``:
    the validation files; ``generalization`` / ``generalization_val``: all five).

    ``random`` and ``corridor`` are generated (``random_suite()``, ``corridor_suite()``); the others
    are read from the scene directory.  A path to an existing YAML file is also accepted.
    """
    if name == "corridor":
        return corridor_suite()
    if name == "random":
        return random_suite()
    if name in ("generalization", "generalization_val"):   # the union of the five generalization suites
        suffix = name[len("generalization"):]
        return [d for s in GENERALIZATION_SUITES for d in load_named_suite(s + suffix)]
    if name in _FILES:
        return load_suite_file(scenes_dir() / _FILES[name])
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return load_suite_file(p)
    raise ValueError(f"unknown suite {name!r}; known suites: {', '.join(NAMED_SUITES)} (or a path to a .yaml file)")


def write_suite(path: str | Path, scenes: Iterable[dict], header: str = "") -> Path:
    """Write ``scenes: [...]`` to path, each header line as a ``#`` comment on top."""
    path = Path(path)
    scenes = [_check_keys(s, f"scene {i}") for i, s in enumerate(scenes)]
    text = dump_yaml({"scenes": scenes})
    if header:
        text = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) + text
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _validation_header() -> str:
    return (f"Validation scenes: used ONLY for model selection, never for reported results.\n"
            f"Generated by: {VALIDATION_COMMAND}\n"
            f"(metric_planner_ros.core.research.suites.validation_suite: seed {VALIDATION_SEED}, "
            f"{VALIDATION_COUNT} random scenes with {VALIDATION_OBSTACLES[0]}-{VALIDATION_OBSTACLES[1]} discs,\n"
            f" radius uniform in [{VALIDATION_RADIUS[0]}, {VALIDATION_RADIUS[1]}], centres uniform in [-0.8, 0.8]^2,\n"
            f" plus corridor scenes with gaps {', '.join(f'{g:g}' for g in VALIDATION_CORRIDOR_GAPS)}.)\n"
            f"Do not edit by hand.")


def _random_header() -> str:
    return (f"Random evaluation suite (paper: 100 scenes, 1-6 obstacles, positions in [-0.8, 0.8]^2).\n"
            f"Generated by: {RANDOM_COMMAND}\n"
            f"(metric_planner_ros.core.research.suites.random_suite(n=100, seed={RANDOM_SEED}): radius {RADIUS} "
            f"for every disc, a disc covering start or goal is resampled.)\n"
            f"Do not edit by hand.")


def main(argv: Sequence[str] | None = None) -> int:
    from . import generalization
    ap = argparse.ArgumentParser(prog="python -m metric_planner_ros.core.research.suites",
                                 description="Regenerate the generated scene-suite files.")
    ap.add_argument("--write-validation", action="store_true", help="rewrite config/scenes/validation.yaml")
    ap.add_argument("--write-random", action="store_true", help="rewrite config/scenes/random.yaml")
    ap.add_argument("--write-generalization", action="store_true",
                    help="rewrite config/scenes/<suite>_{test,val}.yaml of the generalization suites")
    ap.add_argument("--suite", action="append", choices=generalization.SUITES,
                    help="with --write-generalization: only this suite (repeatable)")
    ap.add_argument("--dir", type=Path, default=None, help="output directory (default: the scene directory)")
    ap.add_argument("--list", action="store_true", help="print the scene counts of every named suite (scene dir)")
    args = ap.parse_args(argv)
    if not (args.write_validation or args.write_random or args.write_generalization or args.list):
        ap.print_help()
        return 2
    out_dir = args.dir if args.dir is not None else Path(__file__).resolve().parents[3] / "config" / "scenes"
    if args.write_validation:
        print(write_suite(out_dir / "validation.yaml", validation_suite(), _validation_header()))
    if args.write_random:
        print(write_suite(out_dir / "random.yaml", random_suite(), _random_header()))
    if args.write_generalization:
        for p in generalization.write_all(out_dir, tuple(args.suite) if args.suite else generalization.SUITES):
            print(p)
    if args.list:
        for name in NAMED_SUITES:
            scenes = load_named_suite(name)
            nd = [len(s["obstacles"]) for s in scenes]
            print(f"{name}: {len(scenes)} scenes, {min(nd)}-{max(nd)} discs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
