"""Limits on the work one input can cause, and the plan-time estimate that enforces ``max_planning_time``.

Input over a limit is refused with the reason ``LIMIT_EXCEEDED`` before any work starts and
changes nothing (docs/RELIABILITY.md).
"""
from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

LIMIT_EXCEEDED = 'LIMIT_EXCEEDED'
# A MarkerArray may carry at most this many markers per allowed obstacle (plus one, for a
# leading DELETEALL): the work of reading a message is bounded before it is looked at.
MARKERS_PER_OBSTACLE = 4
# ... and it is refused on its serialized size, before rclpy deserialises it (the obstacles
# subscription is raw), above MARKER_ARRAY_OVERHEAD + MARKER_BYTES x that many markers.
# Why MARKER_BYTES = 1 KiB is safe: a Marker's fixed fields serialize (CDR) to 221 bytes with empty
# strings and sequences, and a disc marker as metric_planner_scene sends it (frame 'map', ns
# 'scene') to 232 bytes. So a message within the marker-count limit is refused by its size only if
# its markers average more than ~800 bytes of names, text, points, colours or mesh data each, which
# no disc needs; and a message of more markers than the count limit that passes the size check is
# still refused by the count, after a deserialisation bounded by the size (1 MiB at max_obstacles 256).
MARKER_BYTES = 1024
MARKER_ARRAY_OVERHEAD = 8          # CDR encapsulation header + the sequence length
# A map (nav_msgs/OccupancyGrid) is refused unread above MAP_MESSAGE_OVERHEAD + max_map_cells bytes
# serialized: one byte per cell, and the header and MapMetaData serialize to 104 bytes with a frame
# of up to 3 characters, so 1 KiB leaves room for frame ids of ~900 characters.
MAP_MESSAGE_OVERHEAD = 1024


def marker_array_limits(max_obstacles: int) -> tuple[int, int]:
    """(most markers, most serialized bytes) of an obstacles MarkerArray the node reads."""
    markers = MARKERS_PER_OBSTACLE * int(max_obstacles) + 1
    return markers, MARKER_ARRAY_OVERHEAD + MARKER_BYTES * markers


def map_message_limit(max_map_cells: int) -> int:
    """Most serialized bytes of a ``map`` OccupancyGrid the node reads."""
    return MAP_MESSAGE_OVERHEAD + int(max_map_cells)


class PlanTimeModel:
    """Online estimate of a plan's wall time, used to refuse work over ``max_planning_time``.

    t = field_rate * grid_size^2 * (N+1)          network on the lattice (cold scene/goal only)
      + graph_rate * (graph_size^2 * neighbourhood + 8000 N)   edge costs + guard + search (cold)
      + refine_rate * (N+10)                      refinement + verification (every plan)
      + base
    (N = obstacle count). The priors are upper bounds measured on a 2-core machine under load;
    every plan's stage timings update the rates (exponential average), so the estimate follows
    the machine the node runs on. Stage times of a cached scene are its cold times, so every
    plan is a valid sample.
    """

    PRIORS = {'field': 0.8e-6, 'graph': 0.06e-6, 'refine': 2.5e-3}
    BASE = 0.005
    ALPHA = 0.25

    def __init__(self):
        self.rates = dict(self.PRIORS)
        self.samples = 0

    @staticmethod
    def units(grid_size: int, graph_size: int, neighbourhood: int, n_obstacles: int) -> dict:
        return {'field': float(grid_size) ** 2 * (n_obstacles + 1),
                'graph': float(graph_size) ** 2 * neighbourhood + 8000.0 * n_obstacles,
                'refine': float(n_obstacles + 10)}

    def estimate(self, grid_size, graph_size, neighbourhood, n_obstacles, refine=True, warm=False,
                 field_markers=0) -> float:
        """Seconds for one plan (plus computing ``field_markers`` metric_field samples)."""
        u = self.units(grid_size, graph_size, neighbourhood, n_obstacles)
        t = self.BASE + (self.rates['refine'] * u['refine'] if refine else 0.0)
        if not warm:
            t += self.rates['field'] * u['field'] + self.rates['graph'] * u['graph']
        if field_markers:
            t += self.rates['field'] * field_markers * (n_obstacles + 1) + 40e-6 * field_markers
        return t

    def observe(self, timings: dict, grid_size, graph_size, neighbourhood, n_obstacles) -> None:
        """Update the rates from a plan's per-stage timings (milliseconds)."""
        if not timings or 'field' not in timings:
            return
        u = self.units(grid_size, graph_size, neighbourhood, n_obstacles)
        samples = {'field': timings.get('field', 0.0),
                   'graph': timings.get('graph', 0.0) + timings.get('search', 0.0),
                   'refine': timings.get('refine', 0.0) + timings.get('verify', 0.0)}
        for k, ms in samples.items():
            if not (math.isfinite(ms) and ms >= 0 and u[k] > 0):
                continue
            rate = min(max(ms * 1e-3 / u[k], self.PRIORS[k] / 50.0), self.PRIORS[k] * 50.0)
            self.rates[k] += self.ALPHA * (rate - self.rates[k])
        self.samples += 1


class PlanBudget:
    """The node's limits: ``max_obstacles`` and ``max_planning_time`` against the time estimate.

    The estimate is warm (field and graph skipped) when the planner already holds the scene and
    goal: the budget mirrors the planner's per-(scene, goal) cache keys, which ``observe`` records
    after every plan that reached the planner. ``generation`` names the planner object and options
    the keys belong to (the node bumps it when either changes).
    """

    def __init__(self):
        self.model = PlanTimeModel()
        self._warm: OrderedDict = OrderedDict()
        self.generation = 0

    def new_planner(self) -> None:
        """A new planner object or new options: nothing is warm any more."""
        self.generation += 1
        self._warm.clear()

    def _key(self, discs: np.ndarray, goal, cfg: dict) -> tuple:
        return (discs.tobytes(), np.asarray(goal, dtype=float).tobytes(), tuple(cfg['bounds']), cfg['grid_size'],
                cfg['neighbourhood'], cfg['guard'], cfg['robot_radius'], self.generation)

    def estimate(self, discs: np.ndarray, cfg: dict, graph_size: int, goal=None, field_markers: int = 0) -> float:
        """Estimated seconds to plan on ``discs`` with ``cfg`` (plus computing ``field_markers`` samples)."""
        warm = goal is not None and self._key(discs, goal, cfg) in self._warm
        return self.model.estimate(cfg['grid_size'], graph_size, cfg['neighbourhood'], len(discs),
                                   refine=cfg['refine'], warm=warm, field_markers=field_markers)

    def problem(self, discs: np.ndarray, cfg: dict, graph_size: int, goal=None, field_markers: int = 0,
                timed: bool = True) -> str | None:
        """Why planning on ``discs`` with ``cfg`` would go over a limit, or None (``timed``: the time estimate too;
        on a map there is none: the map's size is bounded by max_map_cells instead)."""
        n = len(discs)
        if n > cfg['max_obstacles']:
            return f"{n} obstacles, over max_obstacles {cfg['max_obstacles']}"
        if not timed:
            return None
        est = self.estimate(discs, cfg, graph_size, goal, field_markers)
        if est > cfg['max_planning_time']:
            return (f"estimated planning time {est:.3g} s ({n} obstacles, grid {cfg['grid_size']}, "
                    f"neighbourhood {cfg['neighbourhood']}) is over max_planning_time {cfg['max_planning_time']:g} s")
        return None

    def observe(self, timings: dict, discs: np.ndarray, goal, cfg: dict, graph_size: int, cache_size: int) -> None:
        """Learn from a plan that reached the planner (its stage timings) and mark its scene and goal warm."""
        if 'field' not in timings:
            return
        self.model.observe(timings, cfg['grid_size'], graph_size, cfg['neighbourhood'], len(discs))
        key = self._key(discs, goal, cfg)
        self._warm[key] = True
        self._warm.move_to_end(key)
        while len(self._warm) > max(1, int(cache_size)):
            self._warm.popitem(last=False)
