"""The ``is_path_valid`` front end (nav2_msgs/srv/IsPathValid, as Nav2's planner_server has it): is a path still free?

It owns the service (a relative name, created at configure) and its callback group. A request is answered from
the current committed world (``session.committed()``: one consistent value, read without the session lock, so an
answer never waits for a plan in progress), each pose checked alone by path_validity.py (outside the world, a
blocked or unknown cell, within ``robot_radius`` of a blocked cell or a disc, a costmap cell at 99 or 100).
``is_valid`` is false with ``invalid_pose_indices`` (every invalid pose, in order) when any pose is invalid, and
false with no indices when the path cannot be checked: an empty path, the node not active, or the path's frame
(``header.frame_id``; empty means ``global_frame``) not transformable into ``global_frame`` with the session's tf
(the reason is logged).
"""
from __future__ import annotations

import numpy as np
from nav2_msgs.srv import IsPathValid
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from metric_planner_ros.core.world.transforms import compose_points
from metric_planner_ros.ros import nav2_conversions as nc
from metric_planner_ros.ros.interfaces import SERVICE_QOS
from metric_planner_ros.ros.path_validity import PathValidity
from metric_planner_ros.ros.robot_pose import TransformError
from metric_planner_ros.ros.safety import never_raises

MAX_LOGGED = 5          # invalid poses named in the log line


def _not_valid(self, request, response, reason: str):
    """The answer of a request that could not be checked (safety.never_raises): not valid."""
    response.is_valid = False
    return response


class IsPathValidService:
    """The is_path_valid service."""

    def __init__(self, ctx, session):
        self._ctx, self._session = ctx, session
        self._group = MutuallyExclusiveCallbackGroup()
        self._check = PathValidity()

    def create(self) -> None:
        """Configure: the service."""
        self._ctx.own(self._ctx.node.create_service(IsPathValid, 'is_path_valid', self.on_request,
                                                    qos_profile=SERVICE_QOS, callback_group=self._group))

    @never_raises(fallback=_not_valid)
    def on_request(self, request: IsPathValid.Request, response: IsPathValid.Response) -> IsPathValid.Response:
        response.is_valid = False
        session, log = self._session, self._ctx.logger
        world = session.committed()
        if not session.active or world is None:
            log.warning(f'is_path_valid refused: INACTIVE (the node is {self._ctx.lifecycle_state})')
            return response
        frame, points = nc.path_points(request.path)
        if not len(points):
            log.warning('is_path_valid: an empty path is not valid')
            return response
        cfg = world.cfg                    # the world's; tf's tolerance is the live one (a change commits nothing)
        if frame and frame != cfg['global_frame']:
            try:
                points = self._to_global(points, frame, {**cfg, 'transform_tolerance':
                                                         session.config['transform_tolerance']})
            except TransformError as e:
                log.warning(f"is_path_valid: the path's frame {frame!r} cannot be transformed into "
                            f"{cfg['global_frame']!r}: {e}; not valid")
                return response
        invalid = self._check.invalid(points, cfg, world.discs, world.map)
        response.invalid_pose_indices = [int(i) for i, _ in invalid]
        response.is_valid = not invalid
        if invalid:
            named = '; '.join(f'[{i}] {why}' for i, why in invalid[:MAX_LOGGED])
            more = f' (and {len(invalid) - MAX_LOGGED} more)' if len(invalid) > MAX_LOGGED else ''
            log.info(f'is_path_valid: {len(invalid)} of {len(points)} poses invalid on scene revision '
                     f'{world.revision}: {named}{more}')
        return response

    def _to_global(self, points: np.ndarray, frame: str, cfg: dict) -> np.ndarray:
        """The path's points in global_frame: the pose of ``frame`` in it (tf's latest, within transform_tolerance)
        applied to each; TransformError when the frames are not connected."""
        origin, yaw = self._session.tf.to_global(cfg['global_frame'], frame, np.zeros(2), 0.0,
                                                 self._ctx.now_ns() * 1e-9, cfg['transform_tolerance'])
        return compose_points((float(origin[0]), float(origin[1]), yaw), points)
