"""Generalization scene suites: goals anywhere, maps of any size and origin, many discs, gaps, traps.

Every older suite starts at (-1, -1) and ends at (1, 1) on the 3 x 3 m map; these suites do not.
Each generator returns scene dicts in the YAML form (``suites.make_scene``) and has a TEST seed
(reported results) and a different VALIDATION seed (model selection only), same distribution.

* ``anywhere`` 3 x 3 map [-1.5, 1.5]^2, 0-8 discs (r ~ U[0.1, 0.4], centres ~ U(map)), start and
  goal uniform in the free map, at least 0.5 apart.  Test 200, validation 60.
* ``rooms``    sides ~ U[5, 25] m independently, xmin, ymin ~ U[-50, 50], 10-50 discs
  (r ~ U[0.1, 0.8], centres ~ U(map), overlaps allowed), start and goal uniform in the free map at
  least a third of the map diagonal apart.  Test 100, validation 30.
* ``clicks``   start (-1, -1), goals on the 7 x 7 lattice ``linspace(-1.3, 1.3, 7)^2`` of the 3 x 3
  map, on the empty map and on the training scene; goals inside or within 0.05 of a disc, or within
  0.3 of the start, skipped.  Not random: the SAME scenes serve as validation and test.
* ``gaps``     a row of 2 or 3 discs (r ~ U[0.06, 0.15] x min side, each x U[0.8, 1.2]) with equal
  rim-to-rim gaps, log-uniform in [0.01, 0.6]; the straight start-goal segment crosses the row
  through the first gap (half the scenes: lateral offset ~ U[-0.9, 0.9] x gap / 2) or beside it,
  clipping a rim (offset gap / 2 + U[0, 0.5] x r); random orientation and position; sides ~ U[3, 10] m, xmin, ymin ~ U[-10, 10].  Name ``gaps_<i>_g<gap>``
  with the realised gap.  Test 60, validation 20.
* ``traps``    a C (discs on a circular arc of 200-290 degrees) or U (base and two arms) of 5-12
  overlapping discs; the goal or the start (name hint) sits inside the cup, the other terminal
  behind its back wall, so the straight segment runs into the wall (depth > 2 % of a radius);
  random orientation, position, scale; maps as for ``gaps``.  Name ``traps_<i>_<C|U><n>_<goal|start>in``.
  Test 40, validation 15.

Common rules: coordinates rounded to 4 decimals and radii to 3 (so the YAML copy is exact);
start and goal keep ``terminal_clearance(bounds)`` (0.05 on maps up to 3 m, scaled by
``max side / 3`` above) from every disc rim and from the bounds; every scene is feasible (the
exact shortest path, ``world.exact.shortest_path``, is finite); a draw that breaks a rule is
redrawn whole (so the distributions above are conditioned on feasibility).  Scene ``i`` of a
split is drawn from its own stream ``numpy.random.default_rng([seed, i])``: a shorter suite is a
prefix of a longer one and any scene can be regenerated alone.

Files: ``config/scenes/<suite>_test.yaml`` and ``<suite>_val.yaml``, written by
``python -m metric_planner_ros.core.research.generalization --write``.
"""
from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..world.exact import shortest_path
from .evaluate import DEEP_CROSSING, straight_depth
from .suites import make_scene, write_suite

__all__ = ["SUITES", "SPLITS", "COUNTS", "SEEDS", "CLEARANCE", "DEEP", "COMMAND", "terminal_clearance",
           "terminal_ok", "feasible", "anywhere_suite", "rooms_suite", "clicks_suite", "gaps_suite",
           "traps_suite", "generate", "file_name", "header", "write_all"]

SUITES = ("anywhere", "rooms", "clicks", "gaps", "traps")
SPLITS = ("test", "val")
COUNTS = {"anywhere": {"test": 200, "val": 60}, "rooms": {"test": 100, "val": 30},
          "gaps": {"test": 60, "val": 20}, "traps": {"test": 40, "val": 15}}
SEEDS = {"anywhere": {"test": 710_001, "val": 720_001}, "rooms": {"test": 710_002, "val": 720_002},
         "gaps": {"test": 710_004, "val": 720_004}, "traps": {"test": 710_005, "val": 720_005}}
CLEARANCE = 0.05          # terminal clearance from rims and bounds on a map up to 3 m (scaled above)
DEEP = DEEP_CROSSING      # straight_depth above this (0.02): the straight segment crosses a disc deeply
MAP3 = [-1.5, 1.5, -1.5, 1.5]
TRAIN_DISCS = [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]
CLICK_START = [-1.0, -1.0]
CLICK_LATTICE = np.linspace(-1.3, 1.3, 7)
COMMAND = "python -m metric_planner_ros.core.research.suites --write-generalization"
MAX_DRAWS = 10_000        # redraws per scene before giving up (never reached with these parameters)


# ---------------------------------------------------------------------------- rules
def _r4(v) -> float:
    return round(float(v), 4)


def _r3(v) -> float:
    return round(float(v), 3)


def terminal_clearance(bounds: Sequence[float]) -> float:
    """Clearance start/goal keep from every rim and from the bounds: 0.05, times max side / 3 above 3 m."""
    side = max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    return CLEARANCE * max(1.0, side / 3.0)


def terminal_ok(p: Sequence[float], discs: Sequence[Sequence[float]], bounds: Sequence[float],
                clearance: float | None = None) -> bool:
    """p inside bounds with the margin and at least ``clearance`` from every disc rim."""
    c = terminal_clearance(bounds) if clearance is None else clearance
    if not (bounds[0] + c <= p[0] <= bounds[1] - c and bounds[2] + c <= p[1] <= bounds[3] - c):
        return False
    return all(math.hypot(p[0] - x, p[1] - y) - r >= c for x, y, r in discs)


_EXACT: dict[tuple, float] = {}


def feasible(scene: dict) -> bool:
    """The exact shortest start-goal path is finite (memoised: generation repeats the same checks)."""
    key = (tuple(scene["start"]), tuple(scene["goal"]), tuple(map(tuple, scene["obstacles"])), tuple(scene["bounds"]))
    if key not in _EXACT:
        _EXACT[key] = shortest_path(scene["start"], scene["goal"], scene["obstacles"], scene["bounds"])[0]
    return math.isfinite(_EXACT[key])


def _valid(scene: dict) -> bool:
    b, d = scene["bounds"], scene["obstacles"]
    return terminal_ok(scene["start"], d, b) and terminal_ok(scene["goal"], d, b) and feasible(scene)


def _free_point(rng, discs, bounds, tries: int = 200):
    c = terminal_clearance(bounds)
    for _ in range(tries):
        p = [_r4(rng.uniform(bounds[0] + c, bounds[1] - c)), _r4(rng.uniform(bounds[2] + c, bounds[3] - c))]
        if terminal_ok(p, discs, bounds, c):
            return p
    return None


def _terminals(rng, discs, bounds, min_sep: float):
    s = _free_point(rng, discs, bounds)
    for _ in range(50 if s is not None else 0):
        g = _free_point(rng, discs, bounds)
        if g is None:
            return None
        if math.dist(s, g) >= min_sep:
            return s, g
    return None


def _suite(draw: Callable, name: str, count: int, seed: int) -> list[dict]:
    """Scene i from ``default_rng([seed, i])``: ``draw(rng)`` -> (scene dict, hint) or None, redrawn until valid."""
    out = []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        for _ in range(MAX_DRAWS):
            got = draw(rng)
            if got is not None and _valid(got[0]):
                break
        else:
            raise RuntimeError(f"{name}_{i:03d}: no valid scene in {MAX_DRAWS} draws")
        scene, hint = got
        scene["name"] = f"{name}_{i:03d}" + (f"_{hint}" if hint else "")
        out.append(scene)
    return out


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _random_map(rng, side: tuple[float, float], origin: tuple[float, float]) -> list[float]:
    w, h = (_r4(v) for v in rng.uniform(side[0], side[1], 2))
    x0, y0 = (_r4(v) for v in rng.uniform(origin[0], origin[1], 2))
    return [x0, _r4(x0 + w), y0, _r4(y0 + h)]


# ---------------------------------------------------------------------------- anywhere, rooms
def _uniform_discs(rng, bounds, n: int, r_range) -> list[list[float]]:
    xy = rng.uniform([bounds[0], bounds[2]], [bounds[1], bounds[3]], (n, 2))
    r = rng.uniform(r_range[0], r_range[1], n)
    return [[_r4(x), _r4(y), _r3(rr)] for (x, y), rr in zip(xy, r)]


def _draw_anywhere(rng):
    discs = _uniform_discs(rng, MAP3, int(rng.integers(0, 9)), (0.1, 0.4))
    t = _terminals(rng, discs, MAP3, 0.5)
    return None if t is None else (make_scene("", discs, t[0], t[1], MAP3), "")


def _draw_rooms(rng):
    bounds = _random_map(rng, (5.0, 25.0), (-50.0, 50.0))
    discs = _uniform_discs(rng, bounds, int(rng.integers(10, 51)), (0.1, 0.8))
    diag = math.hypot(bounds[1] - bounds[0], bounds[3] - bounds[2])
    t = _terminals(rng, discs, bounds, diag / 3.0)
    return None if t is None else (make_scene("", discs, t[0], t[1], bounds), "")


def anywhere_suite(count: int = 200, seed: int = SEEDS["anywhere"]["test"]) -> list[dict]:
    """``anywhere_<i>``: 3 x 3 map, 0-8 discs r ~ U[0.1, 0.4], start and goal anywhere >= 0.5 apart."""
    return _suite(_draw_anywhere, "anywhere", count, seed)


def rooms_suite(count: int = 100, seed: int = SEEDS["rooms"]["test"]) -> list[dict]:
    """``rooms_<i>``: 5-25 m sides, origin in [-50, 50]^2, 10-50 discs r ~ U[0.1, 0.8], start-goal >= diag / 3."""
    return _suite(_draw_rooms, "rooms", count, seed)


# ---------------------------------------------------------------------------- clicks
def clicks_suite() -> list[dict]:
    """``clicks_<i>``: start (-1, -1), lattice goals on the empty map, then on the training scene."""
    out = []
    for discs in ([], TRAIN_DISCS):
        for gy in CLICK_LATTICE:
            for gx in CLICK_LATTICE:
                g = [_r4(gx), _r4(gy)]
                if math.dist(g, CLICK_START) < 0.3 or any(math.hypot(g[0] - x, g[1] - y) - r < CLEARANCE
                                                          for x, y, r in discs):
                    continue
                scene = make_scene(f"clicks_{len(out):03d}", discs, CLICK_START, g, MAP3)
                if not _valid(scene):
                    raise RuntimeError(f"clicks goal {g} is not a valid scene")
                out.append(scene)
    return out


# ---------------------------------------------------------------------------- gaps
def _draw_gaps(rng):
    bounds = _random_map(rng, (3.0, 10.0), (-10.0, 10.0))
    w, h = bounds[1] - bounds[0], bounds[3] - bounds[2]
    m, clr = min(w, h), terminal_clearance(bounds)
    k = int(rng.integers(2, 4))
    gap = math.exp(rng.uniform(math.log(0.01), math.log(0.6)))
    r0 = rng.uniform(0.06, 0.15) * m
    radii = [_r3(r0 * f) for f in rng.uniform(0.8, 1.2, k)]
    theta = rng.uniform(0.0, 2.0 * math.pi)
    u = np.array([math.cos(theta), math.sin(theta)])    # direction of travel
    n = np.array([-u[1], u[0]])                         # along the row of discs
    side = 1.0 if rng.uniform() < 0.5 else -1.0         # side of the third disc
    offsets = [-(radii[0] + gap / 2), radii[1] + gap / 2]
    if k == 3:
        offsets.append(offsets[1] + radii[1] + gap + radii[2] if side > 0 else offsets[0] - radii[0] - gap - radii[2])
    a = min(max(radii) + clr, 0.45 * m)
    c = rng.uniform([bounds[0] + a, bounds[2] + a], [bounds[1] - a, bounds[3] - a])
    if rng.uniform() < 0.5:                             # through the gap, clear of both rims
        delta = rng.uniform(-0.9, 0.9) * gap / 2
    else:                                               # near it: clips a rim, up to r0 / 2 deep
        delta = (1.0 if rng.uniform() < 0.5 else -1.0) * (gap / 2 + rng.uniform(0.0, 0.5) * r0)
    p0 = c + delta * n
    # extent of the line p0 + t u inside the bounds with the terminal margin
    lo, hi = -math.inf, math.inf
    for ax, (bmin, bmax) in enumerate(((bounds[0] + clr, bounds[1] - clr), (bounds[2] + clr, bounds[3] - clr))):
        if abs(u[ax]) < 1e-12:
            continue
        t1, t2 = sorted(((bmin - p0[ax]) / u[ax], (bmax - p0[ax]) / u[ax]))
        lo, hi = max(lo, t1), min(hi, t2)
    near = max(radii) + 2 * clr
    if not (lo < -near and hi > near):
        return None
    ts, tg = -rng.uniform(near, -lo), rng.uniform(near, hi)
    start, goal = p0 + ts * u, p0 + tg * u
    discs = [[_r4(x), _r4(y), r] for (x, y), r in zip((c + o * n for o in offsets), radii)]
    (x1, y1, r1), (x2, y2, r2) = discs[:2]
    real = math.hypot(x2 - x1, y2 - y1) - r1 - r2
    scene = make_scene("", discs, [_r4(v) for v in start], [_r4(v) for v in goal], bounds)
    return scene, f"g{real:.4f}"


def gaps_suite(count: int = 60, seed: int = SEEDS["gaps"]["test"]) -> list[dict]:
    """``gaps_<i>_g<gap>``: 2-3 discs with rim-to-rim gaps 0.01-0.6 across the straight start-goal segment."""
    return _suite(_draw_gaps, "gaps", count, seed)


# ---------------------------------------------------------------------------- traps
def _cup(rng, shape: str, n: int):
    """Unit-size cup opening towards +x: (centres (n, 2), disc radius, inside point, back-wall x) or None."""
    k = rng.uniform(1.15, 1.45)                     # disc radius / half the centre spacing: > 1 overlaps
    if shape == "C":
        span = math.radians(rng.uniform(200.0, 290.0))
        step = span / (n - 1)
        rd = k * math.sin(step / 2)                  # arc radius 1: centre spacing 2 sin(step / 2)
        ang = math.pi - span / 2 + step * np.arange(n)
        centres = np.stack([np.cos(ang), np.sin(ang)], 1)
        opening = 2 * math.sin((2 * math.pi - span) / 2) - 2 * rd
        inner = 1.0 - rd
        inside = rng.uniform(-0.3, 0.3, 2) * inner
        back = -1.0
    else:
        depth = rng.uniform(0.6, 1.2)                # arm length / width
        spacing = 2.0 / (n - 1)                      # polyline length 2 (width w, arms depth * w)
        w = 2.0 / (1 + 2 * depth)
        rd = k * spacing / 2
        s = np.linspace(0.0, 2.0, n)
        L = depth * w
        pts = []
        for t in s:                                  # (L, w/2) -> (0, w/2) -> (0, -w/2) -> (L, -w/2)
            if t <= L:
                pts.append((L - t, w / 2))
            elif t <= L + w:
                pts.append((0.0, w / 2 - (t - L)))
            else:
                pts.append((t - L - w, -w / 2))
        centres = np.array(pts) - [L / 2, 0.0]
        opening = inner = w - 2 * rd
        inside = np.array([-L / 2 + rd + rng.uniform(0.3, 0.7) * max(L - rd, 0.0), rng.uniform(-0.2, 0.2) * inner])
        back = -L / 2
    if inner < 0.3 * rd or opening < 0.3 * rd:
        return None
    return centres, rd, inside, back


def _draw_traps(rng):
    bounds = _random_map(rng, (3.0, 10.0), (-10.0, 10.0))
    w, h = bounds[1] - bounds[0], bounds[3] - bounds[2]
    m, clr = min(w, h), terminal_clearance(bounds)
    shape = "C" if rng.uniform() < 0.5 else "U"
    n = int(rng.integers(5, 13))
    cup = _cup(rng, shape, n)
    if cup is None:
        return None
    centres, rd, inside, back = cup
    extent = float(np.max(np.hypot(*centres.T))) + rd          # bounding radius about the local origin
    scale = rng.uniform(0.15, 0.3) * m / extent
    out_d = back * scale - rd * scale - clr - rng.uniform(0.05, 0.3) * m   # behind the back wall (local x < 0)
    outside = np.array([out_d, rng.uniform(-0.3, 0.3) * extent * scale])
    R = _rot(rng.uniform(0.0, 2.0 * math.pi))
    a = extent * scale + clr
    if 2 * a >= m:
        return None
    c = rng.uniform([bounds[0] + a, bounds[2] + a], [bounds[1] - a, bounds[3] - a])
    discs = [[_r4(x), _r4(y), _r3(rd * scale)] for x, y in (c + centres * scale @ R.T)]
    p_in = [_r4(v) for v in c + R @ (inside * scale)]
    p_out = [_r4(v) for v in c + R @ outside]
    goal_in = rng.uniform() < 0.5
    start, goal = (p_out, p_in) if goal_in else (p_in, p_out)
    scene = make_scene("", discs, start, goal, bounds)
    if straight_depth(scene) <= DEEP:
        return None
    return scene, f"{shape}{n}_{'goal' if goal_in else 'start'}in"


def traps_suite(count: int = 40, seed: int = SEEDS["traps"]["test"]) -> list[dict]:
    """``traps_<i>_<C|U><n>_<goal|start>in``: 5-12 overlapping discs in a cup around one terminal."""
    return _suite(_draw_traps, "traps", count, seed)


# ---------------------------------------------------------------------------- splits and files
_GENERATORS = {"anywhere": anywhere_suite, "rooms": rooms_suite, "gaps": gaps_suite, "traps": traps_suite}

DISTRIBUTIONS = {
    "anywhere": "3 x 3 map [-1.5, 1.5]^2; 0-8 discs, r ~ U[0.1, 0.4], centres ~ U(map); start and goal\n"
                " uniform in the free map, >= 0.5 apart.",
    "rooms": "sides ~ U[5, 25] m independently, xmin, ymin ~ U[-50, 50]; 10-50 discs, r ~ U[0.1, 0.8],\n"
             " centres ~ U(map), overlaps allowed; start and goal uniform in the free map, >= diagonal / 3 apart.",
    "clicks": "start (-1, -1); goals on the lattice linspace(-1.3, 1.3, 7)^2 of the 3 x 3 map, on the empty map\n"
              " then on the training scene (discs (0, 0, 0.3), (0.5, 0.5, 0.3)); goals inside or within 0.05\n"
              " of a disc, or within 0.3 of the start, skipped.",
    "gaps": "sides ~ U[3, 10] m, xmin, ymin ~ U[-10, 10]; a row of 2-3 discs (r ~ U[0.06, 0.15] x min side,\n"
            " x U[0.8, 1.2] each) with rim-to-rim gaps log-uniform in [0.01, 0.6]; the straight start-goal\n"
            " segment crosses the row through the first gap (half the scenes) or beside it, clipping a rim\n"
            " up to r / 2 deep (name: realised gap); random orientation and position.",
    "traps": "sides ~ U[3, 10] m, xmin, ymin ~ U[-10, 10]; a C (arc of 200-290 deg) or U of 5-12 overlapping\n"
             " discs, one terminal inside the cup, the other behind its back wall (straight segment into the\n"
             " wall); random orientation, position and scale (cup 0.15-0.3 x min side).",
}
RULES = ("start/goal keep 0.05 x max(1, max side / 3) from every rim and the bounds; every scene feasible\n"
         " (exact shortest path finite), otherwise redrawn; scene i from numpy default_rng([seed, i]).")
CLICK_RULES = "start/goal keep 0.05 from every rim and the bounds; every scene checked feasible (exact path)."


@functools.lru_cache(maxsize=None)
def _generate_cached(suite: str, split: str, count: int | None) -> tuple:
    if suite == "clicks":
        return tuple(clicks_suite())
    return tuple(_GENERATORS[suite](COUNTS[suite][split] if count is None else count, SEEDS[suite][split]))


def generate(suite: str, split: str = "test", count: int | None = None) -> list[dict]:
    """Scenes of one split (``test`` or ``val``); ``count`` defaults to the suite size (ignored for clicks)."""
    if suite not in SUITES or split not in SPLITS:
        raise ValueError(f"unknown suite/split {suite!r}/{split!r}; suites {SUITES}, splits {SPLITS}")
    return copy.deepcopy(list(_generate_cached(suite, split, count)))


def file_name(suite: str, split: str) -> str:
    return f"{suite}_{split}.yaml"


def header(suite: str, split: str) -> str:
    role = ("TEST split: for reported results." if split == "test" else
            "VALIDATION split: ONLY for model selection, never for reported results.")
    if suite == "clicks":
        gen = "metric_planner_ros.core.research.generalization.clicks_suite() (not random, no seed)"
        role += "\nclicks is not random: the validation and test files hold the same scenes."
    else:
        gen = (f"metric_planner_ros.core.research.generalization.{suite}_suite(count={COUNTS[suite][split]}, "
               f"seed={SEEDS[suite][split]})")
    return (f"Generalization suite '{suite}', {role}\nGenerator: {gen}\nDistribution: {DISTRIBUTIONS[suite]}\n"
            f"Rules: {CLICK_RULES if suite == 'clicks' else RULES}\nGenerated by: {COMMAND}. Do not edit by hand.")


def write_all(out_dir: str | Path, suites: Sequence[str] = SUITES) -> list[Path]:
    """Write ``<suite>_test.yaml`` and ``<suite>_val.yaml`` for each suite into out_dir."""
    return [write_suite(Path(out_dir) / file_name(s, sp), generate(s, sp), header(s, sp))
            for s in suites for sp in SPLITS]
