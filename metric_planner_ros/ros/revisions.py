"""Scene revisions: every committed change of the node's state gets a number, and the last ones are kept."""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

REVISION_HISTORY = 4096            # scene revisions kept for at() (tests, post-mortems)


@dataclass(frozen=True)
class SceneRecord:
    """What one scene revision was: the discs (N, 3) and the map and planner settings it was planned with."""

    revision: int
    source: str
    discs: np.ndarray
    start: tuple
    goal: tuple
    bounds: tuple
    robot_radius: float
    guard: bool
    global_frame: str


class RevisionLog:
    """The current revision number and a bounded history of SceneRecords."""

    def __init__(self, keep: int = REVISION_HISTORY):
        self.current = 0
        self._keep = keep
        self._history: OrderedDict[int, SceneRecord] = OrderedDict()

    def commit(self, source: str, discs: np.ndarray, start, goal, cfg: dict) -> int:
        """Record a new revision of the state; returns its number."""
        self.current += 1
        self._history[self.current] = SceneRecord(
            self.current, source, discs, tuple(float(v) for v in start), tuple(float(v) for v in goal),
            tuple(cfg['bounds']), float(cfg['robot_radius']), bool(cfg['guard']), cfg['global_frame'])
        while len(self._history) > self._keep:
            self._history.popitem(last=False)
        return self.current

    def at(self, revision: int) -> SceneRecord | None:
        return self._history.get(int(revision))
