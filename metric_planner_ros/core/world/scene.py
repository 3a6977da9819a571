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
import numbers
import reprlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

__all__ = ["DEFAULT_BOUNDS", "SCENE_KEYS", "MAX_FILE_BYTES", "MAX_LISTED_PROBLEMS", "Problem", "SceneError",
           "inside_bounds", "occupied_by", "Scene", "dump_yaml", "load_scene", "save_scene", "load_suite",
           "scenes_from_dicts", "save_suite", "default_scene"]

DEFAULT_BOUNDS = (-1.5, 1.5, -1.5, 1.5)
SCENE_KEYS = ("name", "bounds", "start", "goal", "obstacles")
MAX_FILE_BYTES = 16 << 20      # scene / suite files larger than this are refused unread
MAX_LISTED_PROBLEMS = 20       # str(SceneError) lists at most this many problems (all are in .problems)


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 6, 6, 60, 60


def _brief(value: Any, limit: int = 80) -> str:
    """A bounded repr (depth, items and length): messages stay one short line whatever the input,
    and building them never walks a huge (e.g. YAML-alias-expanded) structure."""
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001 - e.g. an int over Python's 4300-digit str limit
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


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
        lines = "\n".join(f"  - {p}" for p in self.problems[:MAX_LISTED_PROBLEMS])
        if len(self.problems) > MAX_LISTED_PROBLEMS:
            lines += f"\n  - ... and {len(self.problems) - MAX_LISTED_PROBLEMS} more"
        super().__init__(f"invalid {context} ({len(self.problems)} problem(s)):\n{lines}")

    @property
    def codes(self) -> list[str]:
        return [p.code for p in self.problems]


def _as_point(value: Any, fld: str, problems: list[Problem]) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:
        problems.append(Problem(fld, "NON_FINITE", f"number too large for a float in {_brief(value)}"))
        return None
    except (TypeError, ValueError):
        problems.append(Problem(fld, "BAD_TYPE", f"expected [x, y] numbers, got {_brief(value)}"))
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
            problems.append(Problem("name", "BAD_TYPE", f"name must be a non-empty string, got {_brief(self.name)}"))
        bounds = None
        try:
            b = np.asarray(self.bounds, dtype=float)
            if b.shape != (4,):
                problems.append(Problem("bounds", "BAD_TYPE", f"expected [xmin, xmax, ymin, ymax], got shape {b.shape}"))
            elif not np.all(np.isfinite(b)):
                problems.append(Problem("bounds", "NON_FINITE", f"non-finite bounds {b.tolist()}"))
            elif not (b[0] < b[1] and b[2] < b[3]):
                problems.append(Problem("bounds", "BAD_BOUNDS", f"bounds inverted or empty: need xmin < xmax and ymin < ymax, got {b.tolist()}"))
            elif not (math.isfinite(b[1] - b[0]) and math.isfinite(b[3] - b[2])):
                problems.append(Problem("bounds", "BAD_BOUNDS", f"bounds span overflows a float: {b.tolist()}"))
            else:
                bounds = tuple(float(v) for v in b)
        except OverflowError:
            problems.append(Problem("bounds", "NON_FINITE", f"number too large for a float in {_brief(self.bounds)}"))
        except (TypeError, ValueError):
            problems.append(Problem("bounds", "BAD_TYPE", f"expected 4 numbers, got {_brief(self.bounds)}"))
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
        except OverflowError:
            problems.append(Problem("obstacles", "NON_FINITE", f"number too large for a float in {_brief(self.obstacles)}"))
        except (TypeError, ValueError):
            problems.append(Problem("obstacles", "BAD_TYPE", f"expected a list of [x, y, radius], got {_brief(self.obstacles)}"))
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
        """Build from the YAML mapping; unknown or missing keys are reported by name.

        The YAML form is strict: bounds, start and goal are lists of 4 / 2 / 2 plain numbers and
        obstacles a list (or null) of [x, y, radius] lists; booleans, strings and nested lists are
        BAD_TYPE (never coerced), and the structure is checked before any array is built, so a
        YAML alias "bomb" cannot expand into a huge array.
        """
        if not isinstance(d, dict):
            raise SceneError([Problem("scene", "BAD_TYPE", f"expected a mapping, got {type(d).__name__}")])
        problems = [Problem(k[:60] if isinstance(k, str) else _brief(k, 60), "UNKNOWN_KEY",
                            f"unknown key {_brief(k, 60)} (allowed: {', '.join(SCENE_KEYS)})")
                    for k in d if k not in SCENE_KEYS]
        problems += [Problem(k, "MISSING_KEY", f"missing key {k!r}") for k in ("start", "goal") if k not in d]
        skip = {q.field for q in problems if q.code == "MISSING_KEY"}
        values = {"name": d.get("name", "scene"), "bounds": d.get("bounds", DEFAULT_BOUNDS),
                  "start": d.get("start", [0.0, 0.0]), "goal": d.get("goal", [0.0, 0.0]),
                  "obstacles": d.get("obstacles")}
        placeholders = {"bounds": DEFAULT_BOUNDS, "start": [0.0, 0.0], "goal": [0.0, 0.0]}
        for fld, n in (("bounds", 4), ("start", 2), ("goal", 2)):
            if fld not in skip:
                bad = _number_list_problem(values[fld], fld, n)
                if bad is not None:
                    problems.append(bad)
                    skip.add(fld)
                    values[fld] = placeholders[fld]
        obstacles = values["obstacles"]
        if obstacles is None:
            values["obstacles"] = []
        elif not isinstance(obstacles, (list, tuple)):
            problems.append(Problem("obstacles", "BAD_TYPE",
                                    f"expected a list of [x, y, radius], got {_brief(obstacles)}"))
            skip.add("obstacles")
            values["obstacles"] = []
        else:
            rows = list(obstacles)
            for i, row in enumerate(rows):
                bad = _number_list_problem(row, f"obstacles[{i}]", 3)
                if bad is not None:
                    problems.append(bad)
                    skip.add(bad.field)
                    rows[i] = [0.0, 0.0, 1.0]     # placeholder: the other rows are still validated
            values["obstacles"] = rows
        try:
            scene = cls(name=values["name"], bounds=values["bounds"], start=values["start"], goal=values["goal"],
                        obstacles=np.asarray(values["obstacles"], dtype=float).reshape(-1, 3))
        except SceneError as e:
            placeholder_map = "bounds" in skip      # outside-map checks against a placeholder map mean nothing
            problems += [p for p in e.problems if p.field not in skip
                         and not (placeholder_map and p.code in ("START_OUTSIDE_MAP", "GOAL_OUTSIDE_MAP"))]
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


def dump_yaml(data: Any) -> str:
    """YAML text in the scene-file style: lists of numbers on one line, keys in order."""
    class _Flow(yaml.SafeDumper):
        pass

    def _list(dumper, seq):
        flow = all(isinstance(v, (int, float)) for v in seq)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", seq, flow_style=flow)

    _Flow.add_representer(list, _list)
    return yaml.dump(data, Dumper=_Flow, sort_keys=False)


def _number_list_problem(value: Any, fld: str, n: int) -> Problem | None:
    """None if ``value`` is a list of ``n`` plain finite-able numbers (the YAML form), else the problem."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        what = f"{len(value)} items" if isinstance(value, (list, tuple)) else type(value).__name__
        return Problem(fld, "BAD_TYPE", f"expected a list of {n} numbers, got {what}: {_brief(value)}")
    for v in value:
        if not isinstance(v, numbers.Real) or isinstance(v, (bool, np.bool_)):
            return Problem(fld, "BAD_TYPE", f"expected {n} numbers, got {type(v).__name__} {_brief(v, 40)}")
        try:
            float(v)
        except OverflowError:
            return Problem(fld, "NON_FINITE", f"number too large for a float: {_brief(v, 40)}")
    return None


class _StrictLoader(yaml.SafeLoader):
    """safe_load that refuses a mapping with a repeated key (plain safe_load keeps the last one silently)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:       # unhashable key: the base class reports it
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping", node.start_mark,
                        f"found duplicate key {_brief(key, 40)}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _read_yaml(path: Path, max_bytes: int, what: str) -> Any:
    """safe_load of a regular file of at most ``max_bytes``; every failure is a BAD_FILE SceneError."""
    def bad(message: str) -> SceneError:
        return SceneError([Problem(str(path), "BAD_FILE", message)], context=f"{what} file {path}")
    try:
        if not path.is_file():      # FIFOs, devices (/dev/zero), directories: never opened
            raise bad("not found" if not path.exists() else "not a regular file")
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise bad(f"larger than {max_bytes} bytes; refused unread")
        return yaml.load(raw.decode("utf-8"), Loader=_StrictLoader)   # noqa: S506 - a SafeLoader
    except SceneError:
        raise
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise bad(" ".join(str(e).split())[:300]) from None
    except ValueError as e:     # e.g. a YAML integer over Python's 4300-digit limit
        raise bad(f"cannot be parsed ({' '.join(str(e).split())[:200]})") from None
    except (RecursionError, MemoryError) as e:   # absurdly nested YAML
        raise bad(f"cannot be parsed ({type(e).__name__}: nested too deeply)") from None


def load_scene(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> Scene:
    """Load one scene YAML file (errors name the file); files over ``max_bytes`` are refused."""
    path = Path(path)
    data = _read_yaml(path, max_bytes, "scene")
    try:
        return Scene.from_dict(data)
    except SceneError as e:
        raise SceneError(e.problems, context=f"scene file {path}") from None


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write one scene in the YAML form."""
    Path(path).write_text(dump_yaml(scene.to_dict()))


def load_suite(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> list[Scene]:
    """Load a suite file (``scenes: [...]``); problems are prefixed with the scene index."""
    path = Path(path)
    data = _read_yaml(path, max_bytes, "suite")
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
    text = dump_yaml({"scenes": [s.to_dict() for s in scenes]})
    if header:
        text = "".join(f"# {line}\n" for line in header.splitlines()) + text
    Path(path).write_text(text)


def default_scene() -> Scene:
    """The paper's training scene: discs r=0.3 at (0,0) and (0.5,0.5), start (-1,-1), goal (1,1)."""
    return Scene(name="train", bounds=DEFAULT_BOUNDS, start=np.array([-1.0, -1.0]), goal=np.array([1.0, 1.0]),
                 obstacles=np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]))
