"""The robot's pose from tf, ROS-free: the session's transform buffer and the lookups the Nav2 front ends make.

The session owns one ``RobotPose``. The tf front end sets the links it receives on ``/tf`` and ``/tf_static``
(``apply``, from a subscription thread); the action front end asks for the robot's pose in ``global_frame``
(``pose``: the chain ``global_frame`` → … → ``robot_base_frame`` within ``transform_tolerance``, Nav2's
``getRobotPose``) and for a pose given in another frame (``to_global``). Both hold this object's lock, as
core/world/transforms.py asks of a threaded user. Failures are ``TransformError`` (its ``kind`` and a message that
names the missing or stale link); the front end answers them with TF_ERROR.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from metric_planner_ros.core.world.transforms import TransformBuffer, TransformError, compose
from metric_planner_ros.ros.tf_conversions import set_links

__all__ = ['RobotPose', 'TransformError']


class RobotPose:
    """The latest tf links (one buffer, one lock) and the robot's pose composed from them."""

    def __init__(self):
        self._lock = threading.Lock()
        self._buffer = TransformBuffer()

    def apply(self, links) -> list[str]:
        """Store links (``Transform2D``); one problem line per link refused or ignored (tf_conversions.set_links)."""
        return self.run(lambda buffer: set_links(buffer, links))

    def run(self, step):
        """``step(buffer)`` holding the lock (the tf front end sets a message's links with it)."""
        with self._lock:
            return step(self._buffer)

    def clear(self) -> None:
        with self._lock:
            self._buffer.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._buffer)

    def pose(self, global_frame: str, base_frame: str, now_s: float, tolerance: float) -> tuple[np.ndarray, float]:
        """The robot's (x, y) and yaw in ``global_frame``; TransformError when the chain is missing or stale."""
        with self._lock:
            p = self._buffer.lookup(global_frame, base_frame, now_s, tolerance)
        return np.array([p.x, p.y]), p.yaw

    def robot(self, cfg: dict, now_ns: int) -> tuple[np.ndarray, float]:
        """The robot's pose with the configuration's frames and tolerance (``global_frame``, ``robot_base_frame``,
        ``transform_tolerance``) at the clock time ``now_ns``."""
        return self.pose(cfg['global_frame'], cfg['robot_base_frame'], now_ns * 1e-9, cfg['transform_tolerance'])

    def to_global(self, global_frame: str, frame: str, xy, yaw: float, now_s: float,
                  tolerance: float) -> tuple[np.ndarray, float]:
        """A pose given in ``frame`` as a pose in ``global_frame`` (the frames' latest transform, within
        ``tolerance``; an empty ``frame`` is ``global_frame``, as in Nav2); TransformError when they are not
        connected."""
        if not frame or frame == global_frame:
            return np.asarray(xy, dtype=float), float(yaw)
        with self._lock:
            p = self._buffer.lookup(global_frame, frame, now_s, tolerance)
        x, y, a = compose((p.x, p.y, p.yaw), (float(xy[0]), float(xy[1]), float(yaw)))
        if not all(math.isfinite(v) for v in (x, y, a)):
            raise TransformError('NON_FINITE', f'the pose in {frame!r} is not finite in {global_frame!r}')
        return np.array([x, y]), a
