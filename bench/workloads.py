"""The scenes the bench runs: the paper's 12, the 100 random ones, and the two scaling series."""
from __future__ import annotations

import math

import numpy as np

from metric_planner_ros.core import Scene
from metric_planner_ros.core.world.exact import shortest_path
from metric_planner_ros.core.research.suites import load_named_suite

GRID_SCENE = "3obs_spread"          # the paper scene used for the grid-size series
OBSTACLE_RADIUS = 0.1
OBSTACLE_BOUNDS = (-1.5, 1.5, -1.5, 1.5)


def paper(n: int | None = None) -> list[Scene]:
    scenes = [Scene.from_dict(d) for d in load_named_suite("paper")]
    return scenes[:n] if n else scenes


def random(n: int | None = None) -> list[Scene]:
    scenes = [Scene.from_dict(d) for d in load_named_suite("random")]
    return scenes[:n] if n else scenes


def grid_scene() -> Scene:
    return next(s for s in paper() if s.name == GRID_SCENE)


def obstacle_scene(k: int, seed: int = 0) -> Scene:
    """k discs of radius 0.1 in the 3 x 3 world, start (-1.2, -1.2), goal (1.2, 1.2).

    Centres uniform in [-1.3, 1.3]^2, at least 0.05 apart rim to rim, at least 0.1 from start and
    goal; deterministic for (k, seed); redrawn until the exact planner finds a path.
    """
    rng = np.random.default_rng(1000 + 7919 * k + seed)
    start, goal = np.array([-1.2, -1.2]), np.array([1.2, 1.2])
    r = OBSTACLE_RADIUS
    while True:
        discs = []
        tries = 0
        while len(discs) < k and tries < 100000:
            tries += 1
            c = rng.uniform(-1.3, 1.3, 2)
            if min(np.hypot(*(c - start)), np.hypot(*(c - goal))) < r + 0.1:
                continue
            if any(math.hypot(c[0] - x, c[1] - y) < 2 * r + 0.05 for x, y, _ in discs):
                continue
            discs.append((round(float(c[0]), 4), round(float(c[1]), 4), r))
        if k == 1:   # a single disc is put where it matters: on the start-goal line
            discs = [(0.05, -0.03, r)]
        scene = Scene(name=f"discs_{k}", bounds=OBSTACLE_BOUNDS, start=start, goal=goal,
                      obstacles=np.array(discs, float).reshape(-1, 3))
        if math.isfinite(shortest_path(start, goal, scene.obstacles, scene.bounds)[0]):
            return scene
