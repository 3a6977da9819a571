"""The Nav2 actions' and IsPathValid's messages as plain values, and the plain values of their answers.

Pure functions (no node, no executor), unit-tested on their own:

- a goal of ``ComputePathToPose`` or ``ComputePathThroughPoses`` as a ``GoalIn``: its goals, its start, its
  planner_id and use_start, each pose a ``PoseIn`` (frame, (x, y), yaw, and what is wrong with it: a NaN or
  infinite position or orientation, a zero quaternion). Frames are not judged here: the front end transforms;
- the answer's path as nav_msgs/Path (``path_msg``): every pose in the path's header (frame, stamp), each facing
  the next waypoint as Nav2's planners orient their paths (conversions.path_to_msg), the last one with the goal's
  orientation; ``planning_time`` as builtin_interfaces/Duration (``duration_msg``);
- the legs of ComputePathThroughPoses joined into one path (``join_legs``: each joint point once) and their
  results into one core PlanResult (``join_results``);
- an IsPathValid request's poses (``path_points``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Duration

from metric_planner_ros.core.plan.result import PlanResult
from metric_planner_ros.ros import conversions as conv

__all__ = ['PoseIn', 'GoalIn', 'read_pose', 'read_to_pose_goal', 'read_through_poses_goal', 'path_msg',
           'duration_msg', 'join_legs', 'join_results', 'path_points']


@dataclass(frozen=True)
class PoseIn:
    """A PoseStamped as plain values: ``frame`` (header.frame_id, '' meaning the global frame), ``xy``, ``yaw``;
    ``problem`` says why it is no pose ('' when it is one)."""

    frame: str
    xy: np.ndarray
    yaw: float
    problem: str = ''


@dataclass(frozen=True)
class GoalIn:
    """A goal of either action: ``goals`` (one for ComputePathToPose), ``start``, ``planner_id``, ``use_start``."""

    goals: tuple
    start: PoseIn
    planner_id: str
    use_start: bool


def read_pose(msg, what: str = 'pose') -> PoseIn:
    """A geometry_msgs/PoseStamped as a PoseIn (``what`` names it in the problem)."""
    p, q = msg.pose.position, msg.pose.orientation
    xy = np.array([float(p.x), float(p.y)])
    problem = ''
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
        problem = f'{what} has a non-finite position ({p.x}, {p.y}, {p.z})'
    elif not all(math.isfinite(v) for v in (q.x, q.y, q.z, q.w)):
        problem = f'{what} has a non-finite orientation ({q.x}, {q.y}, {q.z}, {q.w})'
    elif q.x == q.y == q.z == q.w == 0.0:
        problem = f'{what} has a zero quaternion (no orientation)'
    yaw = conv.quaternion_to_yaw(q) if not problem else 0.0
    return PoseIn(str(msg.header.frame_id), xy, float(yaw), problem)


def read_to_pose_goal(goal) -> GoalIn:
    """A ComputePathToPose.Goal."""
    return GoalIn((read_pose(goal.goal, 'goal'),), read_pose(goal.start, 'start'), str(goal.planner_id),
                  bool(goal.use_start))


def read_through_poses_goal(goal) -> GoalIn:
    """A ComputePathThroughPoses.Goal (its goals in order)."""
    return GoalIn(tuple(read_pose(g, f'goals[{i}]') for i, g in enumerate(goal.goals)), read_pose(goal.start, 'start'),
                  str(goal.planner_id), bool(goal.use_start))


def path_msg(path, frame: str, stamp, end_yaw: float | None = None):
    """A path (N, 2) as nav_msgs/Path in ``frame`` stamped ``stamp``; each pose faces the next waypoint, the last
    has ``end_yaw`` (the goal's orientation) when given."""
    msg = conv.path_to_msg(path, frame, stamp)
    if msg.poses and end_yaw is not None and math.isfinite(end_yaw):
        msg.poses[-1].pose.orientation = conv.yaw_to_quaternion(end_yaw)
    return msg


def duration_msg(seconds: float) -> Duration:
    """Seconds (>= 0) as builtin_interfaces/Duration."""
    ns = max(0, int(round(float(seconds) * 1e9)))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def join_legs(paths) -> np.ndarray:
    """The legs' paths (each (N_i, 2), leg i starting where leg i-1 ends) as one path: a leg's first point is
    dropped when it equals the previous leg's last, so each joint point appears once."""
    out = []
    for p in paths:
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        if out and len(p) and len(out[-1]) and np.array_equal(p[0], out[-1][-1]):
            p = p[1:]
        if len(p):
            out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 2))


def join_results(results) -> PlanResult:
    """The results of a path's successful legs (in order) as one core PlanResult: the path joined
    (``join_legs``), cost and length summed, clearance the least, timings summed per stage; its
    ``extra_diagnostics`` say how many legs."""
    results = list(results)
    timings: dict = {}
    for r in results:
        for k, v in (getattr(r, 'timings', None) or {}).items():
            timings[k] = timings.get(k, 0.0) + float(v)
    joined = PlanResult(True, all(bool(r.collision_free) for r in results), '', 'ok',
                        join_legs([r.path for r in results]), np.asarray(results[0].start, float),
                        np.asarray(results[-1].goal, float), cost=float(sum(r.cost for r in results)),
                        cost_grid=float(sum(r.cost_grid for r in results)),
                        length=float(sum(r.length for r in results)),
                        clearance=float(min(r.clearance for r in results)), timings=timings)
    joined.extra_diagnostics = {'legs': len(results)}
    return joined


def path_points(path) -> tuple[str, np.ndarray]:
    """A nav_msgs/Path's (header.frame_id, its poses' (x, y) (N, 2)); NaN stays NaN (the check judges it)."""
    pts = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses], dtype=float).reshape(-1, 2)
    return str(path.header.frame_id), pts
