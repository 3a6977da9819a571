"""Scene model: discs, start, goal and world bounds, with YAML I/O and validation.

The YAML form is fixed (other tools depend on it)::

    name: train
    bounds: [-1.5, 1.5, -1.5, 1.5]   # xmin, xmax, ymin, ymax
    start: [-1.0, -1.0]
    goal: [1.0, 1.0]
    obstacles:                        # x, y, radius; may be empty
      - [0.0, 0.0, 0.3]

A suite file is ``scenes: [<scene>, ...]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

DEFAULT_BOUNDS = (-1.5, 1.5, -1.5, 1.5)
SCENE_KEYS = ("name", "bounds", "start", "goal", "obstacles")


@dataclass(frozen=True)
class Problem:
    """One validation problem: the field it concerns, a stable code and a message."""

    field: str
    code: str
    message: str

    def __str__(self) -> str:
        return f"{self.field}: {self.message} [{self.code}]"


class SceneError(ValueError):
    """A scene failed validation; ``problems`` lists every problem found."""

    def __init__(self, problems: list[Problem], context: str = "scene"):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid {context} ({len(self.problems)} problem(s)):\n{lines}")

    @property
    def codes(self) -> list[str]:
        return [p.code for p in self.problems]


def _as_point(value: Any, fld: str, problems: list[Problem]) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        problems.append(Problem(fld, "BAD_TYPE", f"expected [x, y] numbers, got {value!r}"))
        return None
    if arr.shape != (2,):
        problems.append(Problem(fld, "BAD_TYPE", f"expected [x, y], got shape {arr.shape}"))
        return None
    if not np.all(np.isfinite(arr)):
        problems.append(Problem(fld, "NON_FINITE", f"non-finite coordinate {arr.tolist()}"))
        return None
    return arr


def inside_bounds(p: np.ndarray, bounds: tuple[float, float, float, float]) -> bool:
    """True when point p lies in the closed rectangle ``bounds``."""
    xmin, xmax, ymin, ymax = bounds
    return bool(xmin <= p[0] <= xmax and ymin <= p[1] <= ymax)


def occupied_by(p: np.ndarray, discs: np.ndarray, robot_radius: float = 0.0) -> np.ndarray:
    """Indices of discs (inflated by robot_radius) whose closed interior contains p."""
    if len(discs) == 0:
        return np.zeros(0, dtype=int)
    d = np.hypot(discs[:, 0] - p[0], discs[:, 1] - p[1])
    return np.flatnonzero(d <= discs[:, 2] + robot_radius)


@dataclass(frozen=True, eq=False)
class Scene:
    """Discs (x, y, r), a start, one goal and world bounds; validated on construction.

    Start or goal inside an obstacle is *not* a construction error (a planner reports it as
    START_OCCUPIED / GOAL_OCCUPIED, and a goal tolerance may relax it); see
    :meth:`occupancy_problems`.
    """

    name: str = "scene"
    bounds: tuple[float, float, float, float] = DEFAULT_BOUNDS
    start: np.ndarray = field(default_factory=lambda: np.array([-1.0, -1.0]))
    goal: np.ndarray = field(default_factory=lambda: np.array([1.0, 1.0]))
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self):
        problems: list[Problem] = []
        if not isinstance(self.name, str) or not self.name:
            problems.append(Problem("name", "BAD_TYPE", f"name must be a non-empty string, got {self.name!r}"))
        bounds = None
        try:
            b = np.asarray(self.bounds, dtype=float)
            if b.shape != (4,):
                problems.append(Problem("bounds", "BAD_TYPE", f"expected [xmin, xmax, ymin, ymax], got shape {b.shape}"))
            elif not np.all(np.isfinite(b)):
                problems.append(Problem("bounds", "NON_FINITE", f"non-finite bounds {b.tolist()}"))
            elif not (b[0] < b[1] and b[2] < b[3]):
                problems.append(Problem("bounds", "BAD_BOUNDS", f"bounds inverted or empty: need xmin < xmax and ymin < ymax, got {b.tolist()}"))
            else:
                bounds = tuple(float(v) for v in b)
        except (TypeError, ValueError):
            problems.append(Problem("bounds", "BAD_TYPE", f"expected 4 numbers, got {self.bounds!r}"))
        start = _as_point(self.start, "start", problems)
        goal = _as_point(self.goal, "goal", problems)
        obstacles = np.zeros((0, 3))
        try:
            raw = np.asarray(self.obstacles if self.obstacles is not None else [], dtype=float)
            if raw.size == 0:
                raw = raw.reshape(0, 3)
            if raw.ndim != 2 or raw.shape[1] != 3:
                problems.append(Problem("obstacles", "BAD_TYPE", f"expected a list of [x, y, radius], got shape {raw.shape}"))
            else:
                for i, (x, y, r) in enumerate(raw):
                    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(r)):
                        problems.append(Problem(f"obstacles[{i}]", "NON_FINITE", f"non-finite value in {[x, y, r]}"))
                    elif r <= 0:
                        problems.append(Problem(f"obstacles[{i}]", "BAD_RADIUS", f"radius must be > 0, got {r}"))
                obstacles = raw
        except (TypeError, ValueError):
            problems.append(Problem("obstacles", "BAD_TYPE", f"expected a list of [x, y, radius], got {self.obstacles!r}"))
        if bounds is not None:
            if start is not None and not inside_bounds(start, bounds):
                problems.append(Problem("start", "START_OUTSIDE_MAP", f"start {start.tolist()} outside bounds {list(bounds)}"))
            if goal is not None and not inside_bounds(goal, bounds):
                problems.append(Problem("goal", "GOAL_OUTSIDE_MAP", f"goal {goal.tolist()} outside bounds {list(bounds)}"))
        if problems:
            raise SceneError(problems)
        obstacles = np.array(obstacles, dtype=float).reshape(-1, 3)
        for name, val in (("bounds", bounds), ("start", start.copy()), ("goal", goal.copy()), ("obstacles", obstacles)):
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, name, val)

    # ------------------------------------------------------------------ queries
    def occupancy_problems(self, robot_radius: float = 0.0) -> list[Problem]:
        """START_OCCUPIED / GOAL_OCCUPIED problems for discs inflated by robot_radius."""
        out = []
        for fld, code, p in (("start", "START_OCCUPIED", self.start), ("goal", "GOAL_OCCUPIED", self.goal)):
            idx = occupied_by(p, self.obstacles, robot_radius)
            if len(idx):
                out.append(Problem(fld, code, f"{fld} {p.tolist()} lies inside obstacle(s) {idx.tolist()}"))
        return out

    def with_(self, **changes) -> "Scene":
        """A validated copy with some fields replaced."""
        d = {k: getattr(self, k) for k in SCENE_KEYS}
        d.update(changes)
        return Scene(**d)

    def key(self) -> bytes:
        """Bytes identifying what the metric field depends on (obstacles, goal, bounds)."""
        return np.concatenate([np.asarray(self.bounds), self.goal, self.obstacles.ravel()]).tobytes()

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, d: Any) -> "Scene":
        """Build from the YAML mapping; unknown or missing keys are reported by name."""
        if not isinstance(d, dict):
            raise SceneError([Problem("scene", "BAD_TYPE", f"expected a mapping, got {type(d).__name__}")])
        problems = [Problem(str(k), "UNKNOWN_KEY", f"unknown key {k!r} (allowed: {', '.join(SCENE_KEYS)})")
                    for k in d if k not in SCENE_KEYS]
        problems += [Problem(k, "MISSING_KEY", f"missing key {k!r}") for k in ("start", "goal") if k not in d]
        try:
            scene = cls(name=d.get("name", "scene"), bounds=d.get("bounds", DEFAULT_BOUNDS),
                        start=d.get("start", [0.0, 0.0]), goal=d.get("goal", [0.0, 0.0]),
                        obstacles=d.get("obstacles") or [])
        except SceneError as e:
            problems += [p for p in e.problems if p.field not in {q.field for q in problems if q.code == "MISSING_KEY"}]
            raise SceneError(problems) from None
        if problems:
            raise SceneError(problems)
        return scene

    def to_dict(self) -> dict:
        """The YAML mapping (plain Python floats)."""
        return {
            "name": self.name,
            "bounds": [float(v) for v in self.bounds],
            "start": [float(v) for v in self.start],
            "goal": [float(v) for v in self.goal],
            "obstacles": [[float(v) for v in row] for row in self.obstacles],
        }

    def __repr__(self) -> str:
        return (f"Scene(name={self.name!r}, bounds={list(self.bounds)}, start={self.start.tolist()}, "
                f"goal={self.goal.tolist()}, obstacles={self.obstacles.tolist()})")


def _dump(data: Any) -> str:
    class _Flow(yaml.SafeDumper):
        pass

    def _list(dumper, seq):
        flow = all(isinstance(v, (int, float)) for v in seq)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", seq, flow_style=flow)

    _Flow.add_representer(list, _list)
    return yaml.dump(data, Dumper=_Flow, sort_keys=False)


def load_scene(path: str | Path) -> Scene:
    """Load one scene YAML file (errors name the file)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise SceneError([Problem(str(path), "BAD_FILE", str(e))], context=f"scene file {path}") from None
    try:
        return Scene.from_dict(data)
    except SceneError as e:
        raise SceneError(e.problems, context=f"scene file {path}") from None


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write one scene in the YAML form."""
    Path(path).write_text(_dump(scene.to_dict()))


def load_suite(path: str | Path) -> list[Scene]:
    """Load a suite file (``scenes: [...]``); problems are prefixed with the scene index."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise SceneError([Problem(str(path), "BAD_FILE", str(e))], context=f"suite file {path}") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenes"), list):
        raise SceneError([Problem("scenes", "BAD_TYPE", "a suite file is a mapping with a list under 'scenes'")],
                         context=f"suite file {path}")
    return scenes_from_dicts(data["scenes"], context=f"suite file {path}")


def scenes_from_dicts(items: Iterable[Any], context: str = "suite") -> list[Scene]:
    """Validate a list of scene mappings, collecting the problems of all of them."""
    scenes, problems = [], []
    for i, item in enumerate(items):
        try:
            scenes.append(Scene.from_dict(item))
        except SceneError as e:
            problems += [Problem(f"scenes[{i}].{p.field}", p.code, p.message) for p in e.problems]
    if problems:
        raise SceneError(problems, context=context)
    return scenes


def save_suite(scenes: Iterable[Scene], path: str | Path, header: str = "") -> None:
    """Write a suite file, with an optional comment header."""
    text = _dump({"scenes": [s.to_dict() for s in scenes]})
    if header:
        text = "".join(f"# {line}\n" for line in header.splitlines()) + text
    Path(path).write_text(text)


def default_scene() -> Scene:
    """The paper's training scene: discs r=0.3 at (0,0) and (0.5,0.5), start (-1,-1), goal (1,1)."""
    return Scene(name="train", bounds=DEFAULT_BOUNDS, start=np.array([-1.0, -1.0]), goal=np.array([1.0, 1.0]),
                 obstacles=np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]))
