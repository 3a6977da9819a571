"""A 2-D transform tree (tf in the plane): the robot's pose as the chain ``global_frame`` → … → ``robot_base_frame``.

Nav2's planner takes its start from tf: the transform from ``global_frame`` (``map``) to ``robot_base_frame``
(``base_link``), usually through ``odom`` and ``base_footprint``, and refuses a pose older than
``transform_tolerance``. A planner in the plane needs no tf2 library for that: this module keeps the links as
plain values and composes them.

* ``Transform2D(parent, child, stamp, x, y, yaw, static)`` is one link, as tf has it: the pose of the ``child``
  frame in the ``parent`` frame (a point p given in ``child`` is ``R(yaw) p + (x, y)`` in ``parent``). ``stamp``
  is in seconds.
* ``TransformBuffer`` keeps the latest link per child frame: a dynamic link is replaced by one with a stamp at
  least as new (an older one arriving late is ignored, as tf2's "latest" lookup would ignore it), a static link
  by any later one, and a static link is kept forever. Each frame has at most one parent, as in tf.
* ``lookup(target, source, now, tolerance)`` walks from both frames up to their common ancestor, through any
  number of links, up and down the tree (map→odom→base_footprint→base_link, or between two branches), and
  returns the pose of ``source`` in ``target`` (``ChainPose``). Errors are ``TransformError`` with a ``kind`` and
  a message that names the frame or link at fault:

  - ``UNKNOWN_FRAME``: no link names the frame;
  - ``NOT_CONNECTED``: the two frames are in different trees; the message names where each chain ends (the
    frame whose parent is missing);
  - ``STALE``: a dynamic link on the chain is older than ``now - tolerance`` (Nav2's ``transform_tolerance``;
    tf2's latest common time of the chain is its oldest link's stamp, and Nav2 refuses that pose when it is
    older than the tolerance); static links never go stale; stamps ahead of ``now`` are accepted, as Nav2 does;
  - ``LOOP``: the parents of a frame lead back to it (a tf loop); the walk is bounded by the number of links, so a
    loop is an error, never a hang;
  - ``NON_FINITE`` / ``INVALID``: a link with a NaN or infinite value, an empty frame name, a frame that is its own
    parent, or a bad ``now``/``tolerance``; a bad link is refused by ``set`` and the buffer is unchanged.

3-D transforms (``tf2_msgs/TFMessage``) become 2-D ones with ``from_3d``: the translation's x and y (z is
dropped) and the yaw of the quaternion, ``atan2(2(wz + xy), 1 - 2(y² + z²))`` (tf2's ``getYaw``: the heading of
the rotated x axis projected onto the plane). Roll and pitch are dropped. That is exact for the frames of a
ground robot, which are level (rotations about z only); for a tilted link, composing the projected links differs
from projecting the composed 3-D transform by about the lever arm times the tilt angle (second order in the tilt
for the heading), so a chain with a tilted frame in the middle of it (say a tilted sensor mount) should not be
used for the robot's pose. The quaternion need not be unit length (it is normalised); a zero one is ``INVALID``.

Pure Python (``math`` only), no ROS: ``metric_planner_ros/ros/tf_conversions.py`` turns messages into these values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Transform2D", "ChainPose", "TransformError", "TransformBuffer", "from_3d", "compose", "compose_points",
           "invert", "yaw_from_quaternion", "MAX_FRAMES"]

MAX_FRAMES = 10_000        # a buffer holds links for at most this many child frames (a flood of names is refused)
KINDS = ("UNKNOWN_FRAME", "NOT_CONNECTED", "STALE", "LOOP", "NON_FINITE", "INVALID")


class TransformError(ValueError):
    """A lookup or a link that cannot be used. ``kind`` is one of ``KINDS``; ``link`` is the (parent, child) at
    fault when there is one; the message names the frames."""

    def __init__(self, kind: str, message: str, link: tuple[str, str] | None = None):
        assert kind in KINDS, kind
        super().__init__(message)
        self.kind = kind
        self.link = link


@dataclass(frozen=True)
class Transform2D:
    """One tf link in the plane: the pose (x, y, yaw) of frame ``child`` in frame ``parent`` at ``stamp`` (s)."""

    parent: str
    child: str
    stamp: float
    x: float
    y: float
    yaw: float
    static: bool = False


@dataclass(frozen=True)
class ChainPose:
    """The pose of frame ``source`` in frame ``target``: (x, y, yaw), yaw in (-pi, pi].

    ``stamp`` is the oldest stamp of the dynamic links of the chain (tf2's latest common time), or None when
    every link is static (or source == target); ``frames`` is the chain walked, from ``target`` to ``source``."""

    target: str
    source: str
    x: float
    y: float
    yaw: float
    stamp: float | None
    frames: tuple[str, ...]


def wrap(a: float) -> float:
    """The angle a in (-pi, pi]."""
    a = math.remainder(a, math.tau)
    return math.pi if a == -math.pi else a


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose a ∘ b: b given in the frame whose pose is a (both (x, y, yaw))."""
    ax, ay, ath = a
    bx, by, bth = b
    c, s = math.cos(ath), math.sin(ath)
    return ax + c * bx - s * by, ay + s * bx + c * by, wrap(ath + bth)


def compose_points(a: tuple[float, float, float], points) -> np.ndarray:
    """Points (N, 2) given in the frame whose pose is a, in a's parent frame: ``compose`` for many positions."""
    ax, ay, ath = a
    c, s = math.cos(ath), math.sin(ath)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return p @ np.array([[c, s], [-s, c]]) + np.array([ax, ay])


def invert(a: tuple[float, float, float]) -> tuple[float, float, float]:
    """The inverse pose: a ∘ invert(a) is the identity."""
    x, y, th = a
    c, s = math.cos(th), math.sin(th)
    return -(c * x + s * y), s * x - c * y, wrap(-th)


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw (rotation about z, ZYX convention) of a quaternion, normalised first; INVALID if it is zero."""
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not math.isfinite(n):
        raise TransformError("NON_FINITE", f"quaternion ({qx}, {qy}, {qz}, {qw}) is not finite")
    if n < 1e-12:
        raise TransformError("INVALID", "quaternion (0, 0, 0, 0) has no rotation")
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def from_3d(parent: str, child: str, stamp: float, tx: float, ty: float, tz: float,
            qx: float, qy: float, qz: float, qw: float, static: bool = False) -> Transform2D:
    """A 3-D link (translation, quaternion) projected onto the plane: (tx, ty) and the yaw; tz, roll and pitch are
    dropped (see the module's docstring). Raises TransformError (NON_FINITE, INVALID) for a bad rotation; the
    link itself is checked by ``TransformBuffer.set``."""
    del tz
    try:
        yaw = yaw_from_quaternion(qx, qy, qz, qw)
    except TransformError as e:
        raise TransformError(e.kind, f"link {parent!r} -> {child!r}: {e}", (parent, child)) from None
    return Transform2D(parent, child, stamp, tx, ty, yaw, static)


def _frame(name) -> str:
    """A frame name as tf2 uses it: a string with no leading '/'."""
    if not isinstance(name, str):
        raise TransformError("INVALID", f"frame name {name!r} is not a string")
    return name.lstrip("/")


def _check(t: Transform2D) -> Transform2D:
    """``t`` with normalised frame names, or TransformError (INVALID, NON_FINITE) naming the link."""
    parent, child = _frame(t.parent), _frame(t.child)
    link = (parent, child)
    if not parent or not child:
        raise TransformError("INVALID", f"link {t.parent!r} -> {t.child!r}: a frame name is empty", link)
    if parent == child:
        raise TransformError("INVALID", f"link {parent!r} -> {child!r}: a frame cannot be its own parent", link)
    try:
        values = [float(v) for v in (t.stamp, t.x, t.y, t.yaw)]
    except (TypeError, ValueError):
        raise TransformError("INVALID", f"link {parent!r} -> {child!r}: stamp, x, y and yaw must be numbers",
                             link) from None
    bad = [n for n, v in zip(("stamp", "x", "y", "yaw"), values) if not math.isfinite(v)]
    if bad:
        raise TransformError("NON_FINITE", f"link {parent!r} -> {child!r}: {', '.join(bad)} not finite "
                             f"(stamp={t.stamp}, x={t.x}, y={t.y}, yaw={t.yaw})", link)
    stamp, x, y, yaw = values
    return Transform2D(parent, child, stamp, x, y, wrap(yaw), bool(t.static))


class TransformBuffer:
    """The latest 2-D link per child frame, static ones kept forever; ``lookup`` composes chains of them.

    Not thread-safe: a ROS front end that sets links from a subscription thread and looks up from another
    holds its own lock around both."""

    def __init__(self, max_frames: int = MAX_FRAMES):
        self._links: dict[str, Transform2D] = {}      # child frame -> its link to its parent
        self.max_frames = int(max_frames)

    def __len__(self) -> int:
        return len(self._links)

    def clear(self) -> None:
        """Forget every link (static ones too)."""
        self._links.clear()

    def links(self) -> list[Transform2D]:
        """Every stored link (a copy)."""
        return list(self._links.values())

    def set(self, t: Transform2D) -> bool:
        """Store a link; False if it was ignored (a dynamic link older than the stored dynamic one for its child).

        Raises TransformError (INVALID, NON_FINITE) for a bad link, or INVALID when it would add a child frame
        beyond ``max_frames``; the buffer is then unchanged."""
        t = _check(t)
        old = self._links.get(t.child)
        if old is None and len(self._links) >= self.max_frames:
            raise TransformError("INVALID", f"link {t.parent!r} -> {t.child!r}: the buffer already holds "
                                 f"{self.max_frames} frames", (t.parent, t.child))
        if old is not None and not old.static and not t.static and t.stamp < old.stamp:
            return False
        self._links[t.child] = t
        return True

    def _ancestors(self, frame: str) -> list[str]:
        """``frame`` and its parents up to its root, in order; TransformError LOOP if they lead back."""
        chain, seen = [frame], {frame}
        while frame in self._links:
            parent = self._links[frame].parent
            if parent in seen:
                loop = chain[chain.index(parent):] + [parent]
                raise TransformError("LOOP", "tf loop: " + " -> ".join(reversed(loop)) +
                                     " (each frame's parent leads back to it)", (parent, frame))
            chain.append(parent)
            seen.add(parent)
            frame = parent
        return chain

    def _known(self, frame: str) -> bool:
        return frame in self._links or any(t.parent == frame for t in self._links.values())

    def lookup(self, target: str, source: str, now: float, tolerance: float) -> ChainPose:
        """The pose of frame ``source`` in frame ``target`` (for the robot: target = global_frame, source =
        robot_base_frame), composed through their common ancestor; every dynamic link on the chain must be
        no older than ``now - tolerance`` (seconds). Raises TransformError (see the module's docstring)."""
        target, source = _frame(target), _frame(source)
        try:
            now, tolerance = float(now), float(tolerance)
        except (TypeError, ValueError):
            raise TransformError("INVALID", f"now ({now!r}) and tolerance ({tolerance!r}) must be numbers") from None
        if not math.isfinite(now) or not math.isfinite(tolerance) or tolerance < 0:
            raise TransformError("INVALID", f"now ({now}) must be finite and tolerance ({tolerance}) finite and >= 0")
        for frame in (target, source):
            if not frame:
                raise TransformError("INVALID", "a frame name is empty")
        if target == source:
            return ChainPose(target, source, 0.0, 0.0, 0.0, None, (target,))
        for frame in (target, source):
            if not self._known(frame):
                raise TransformError("UNKNOWN_FRAME", f"frame {frame!r} is unknown: no transform names it "
                                     f"(looking up {target!r} -> {source!r})")
        up_source, up_target = self._ancestors(source), self._ancestors(target)
        common = next((f for f in up_source if f in set(up_target)), None)
        if common is None:
            raise TransformError("NOT_CONNECTED", f"no transform from {target!r} to {source!r}: the chain "
                                 f"{' -> '.join(reversed(up_source))} ends at {up_source[-1]!r} and the chain "
                                 f"{' -> '.join(reversed(up_target))} ends at {up_target[-1]!r} (no transform gives "
                                 f"a parent to either end)")
        down = up_source[:up_source.index(common)]          # source, ..., the child of common (walked from common)
        up = up_target[:up_target.index(common)]            # target, ..., the child of common
        links = [self._links[f] for f in up + down]
        stamp = None
        for t in links:
            if t.static:
                continue
            if t.stamp < now - tolerance:
                raise TransformError("STALE", f"transform {t.parent!r} -> {t.child!r} is stale: stamp {t.stamp:.3f} s "
                                     f"is {now - t.stamp:.3f} s old, more than the transform_tolerance "
                                     f"{tolerance:.3f} s", (t.parent, t.child))
            stamp = t.stamp if stamp is None else min(stamp, t.stamp)
        pose_common_source = (0.0, 0.0, 0.0)                # source in common: common -> ... -> source
        for f in reversed(down):
            t = self._links[f]
            pose_common_source = compose(pose_common_source, (t.x, t.y, t.yaw))
        pose_common_target = (0.0, 0.0, 0.0)
        for f in reversed(up):
            t = self._links[f]
            pose_common_target = compose(pose_common_target, (t.x, t.y, t.yaw))
        x, y, yaw = compose(invert(pose_common_target), pose_common_source)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise TransformError("NON_FINITE", f"the transform from {target!r} to {source!r} overflows "
                                 f"(x={x}, y={y}, yaw={yaw})")
        frames = tuple(up_target[:up_target.index(common) + 1]) + tuple(reversed(down))
        return ChainPose(target, source, x, y, yaw, stamp, frames)
