"""Scene revisions: every committed change of the node's state gets a number, and the last ones are kept."""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

REVISION_HISTORY = 4096            # scene revisions kept for at() (tests, post-mortems)


@dataclass(frozen=True)
class SceneRecord:
    """What one scene revision was: the discs (N, 3) and the map and planner settings it was planned with.

    ``bounds`` are the map's (the OccupancyMap's when there is one); ``map`` summarises that map as
    (width, height, resolution, origin x, origin y, allow_unknown), None without one (the cells are not
    kept: a history of 4096 large maps would not fit in memory)."""

    revision: int
    source: str
    discs: np.ndarray
    start: tuple
    goal: tuple
    bounds: tuple
    robot_radius: float
    guard: bool
    global_frame: str
    map: tuple | None = None


class RevisionLog:
    """The current revision number and a bounded history of SceneRecords."""

    def __init__(self, keep: int = REVISION_HISTORY):
        self.current = 0
        self._keep = keep
        self._history: OrderedDict[int, SceneRecord] = OrderedDict()

    def commit(self, source: str, discs: np.ndarray, start, goal, cfg: dict, occupancy=None) -> int:
        """Record a new revision of the state (on ``occupancy``, an OccupancyMap, if given); returns its number."""
        self.current += 1
        m = occupancy
        summary = None if m is None else (m.width, m.height, m.resolution, *m.origin[:2], bool(cfg['allow_unknown']))
        self._history[self.current] = SceneRecord(
            self.current, source, discs, tuple(float(v) for v in start), tuple(float(v) for v in goal),
            tuple(cfg['bounds']) if m is None else tuple(m.bounds), float(cfg['robot_radius']), bool(cfg['guard']),
            cfg['global_frame'], summary)
        while len(self._history) > self._keep:
            self._history.popitem(last=False)
        return self.current

    def at(self, revision: int) -> SceneRecord | None:
        return self._history.get(int(revision))
