"""The Nav2 planner server's actions: ``compute_path_to_pose`` and ``compute_path_through_poses`` (nav2_msgs).

Nav2's bt_navigator asks a planner server for paths through these two actions (relative names: under the node's
namespace, as Nav2's planner_server has them). This front end owns their action servers (created at configure,
destroyed at cleanup), one callback group each, a goal slot per action and the one plan runner both share
(goal_slot.py):

- a goal is accepted at once (never waiting for the session or a plan; the node inactive or the request bad, it
  is accepted all the same and answered with an error code, as Nav2's planner_server does, so the navigator
  gets a code); a new goal preempts the action's running one, which ends ABORTED at once (error_msg
  ``PREEMPTED: ...``) while the new one waits for the plan in progress, if any (one plan at a time); a cancel
  ends the goal CANCELED at once (``CANCELED: ...``);
- a goal's job, on the plan runner, holding the session (``session.request()``: every leg on one scene
  revision): the node not active -> INACTIVE; ``planner_id`` not empty and not one of ``planner_ids`` ->
  INVALID_PLANNER; a non-finite goal -> INVALID_GOAL (start: INVALID_START); a pose whose frame is neither empty
  nor ``global_frame`` is transformed with the session's tf (robot_pose.py), TF_ERROR naming the link when it
  cannot be; ``use_start`` false: the start is the robot's pose from tf (``global_frame`` -> ...
  ``robot_base_frame`` within ``transform_tolerance``), TF_ERROR with tf's message when missing or stale; then
  ``session.plan_query`` per leg (start -> goals[0] -> goals[1] ...; an empty ``goals`` is NO_VIAPOINTS_GIVEN);
  a failed leg fails the whole with its reason, the message naming the leg;
- the result: ``path`` (nav_msgs/Path in ``global_frame``, stamped now, each pose facing the next, the last with
  the goal's orientation; the legs joined with each joint point once), ``planning_time`` (from the goal's start
  to its answer), ``error_code`` and ``error_msg`` (nav2_codes.py: to_pose_code / through_poses_code,
  error_msg). Success: SUCCEEDED; failure: ABORTED, as planner_server. A path found is also published on
  ``plan`` (session.report with on_plan: ``session.query``'s answers do not go there) with its diagnostics
  (``source`` compute_path_to_pose / compute_path_through_poses); a failure is in ``diagnostics`` only.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from nav2_msgs.action import ComputePathThroughPoses, ComputePathToPose
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from metric_planner_ros.ros import nav2_codes
from metric_planner_ros.ros import nav2_conversions as nc
from metric_planner_ros.ros.answer import Refusal
from metric_planner_ros.ros.goal_slot import CANCELED, CLOSED, DONE, PREEMPTED, GoalSlot, PlanRunner
from metric_planner_ros.ros.robot_pose import TransformError
from metric_planner_ros.ros.safety import never_raises
from metric_planner_ros.ros.shutdown import DRAIN_TIMEOUT

TO_POSE, THROUGH_POSES = 'compute_path_to_pose', 'compute_path_through_poses'
RESULT_TIMEOUT = 10          # s a goal's result is kept for its client (Nav2's action_server_result_timeout)
CANCEL_SETTLE = 1.0          # s to wait for rclpy to mark a cancelled goal CANCELING before ending it
RESULT_GRACE = 0.2           # s a server outlives its last goal's end (rclpy sends the result after the callback)


@dataclass
class Outcome:
    """What a goal's job found: success, or a reason (nav2_codes' table) and message; the path and the yaw of its
    last pose."""

    success: bool
    reason: str = ''
    message: str = ''
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    end_yaw: float | None = None


def _aborted(self, goal_handle, reason: str):
    """The answer of an execute callback that could not run (safety.never_raises): the goal aborted."""
    try:
        goal_handle.abort()
    except Exception:  # noqa: BLE001 - already ended, or its handle destroyed
        pass
    result = self.action.Result()
    result.error_code = self.code('UNKNOWN')
    result.error_msg = nav2_codes.error_msg('UNKNOWN', reason)
    return result


class Nav2ActionServer(ActionServer):
    """rclpy's ActionServer, safe to destroy while an executor thread builds its wait set.

    rclpy's executor takes the node's waitables, enters each one's handle and then adds every one of them to the wait
    set, also one whose handle it could not enter because it was destroyed meanwhile (rclpy 7.1): that raises
    RCLError "action server pointer is invalid" out of ``spin`` (seen at a lifecycle cleanup in the node). Once
    ``destroy`` has begun, this server adds nothing to a wait set and is never ready."""

    _ending = False

    def add_to_wait_set(self, wait_set):
        if not self._ending:
            super().add_to_wait_set(wait_set)

    def is_ready(self, wait_set):
        return False if self._ending else super().is_ready(wait_set)

    def destroy(self):
        self._ending = True
        super().destroy()


class _Action:
    """One of the two actions: its server, its goal slot, its callbacks and counts."""

    def __init__(self, ctx, session, runner: PlanRunner, action, name: str):
        self._ctx, self._session = ctx, session
        self.action, self.name, self.through = action, name, name == THROUGH_POSES
        self.slot = GoalSlot(runner)
        self._group = MutuallyExclusiveCallbackGroup()
        self.counts = {'accepted': 0, 'succeeded': 0, 'aborted': 0, 'canceled': 0, 'preempted': 0}
        self._busy = threading.Condition()
        self._executing, self.last_end = 0, -math.inf     # execute callbacks running; when the last one returned

    def code(self, reason: str | None, success: bool = False) -> int:
        return (nav2_codes.through_poses_code if self.through else nav2_codes.to_pose_code)(reason, success)

    def create(self) -> ActionServer:
        return Nav2ActionServer(self._ctx.node, self.action, self.name, self.execute, callback_group=self._group,
                            goal_callback=self.on_goal, handle_accepted_callback=self.on_accepted,
                            cancel_callback=self.on_cancel, result_timeout=RESULT_TIMEOUT)

    # ------------------------------------------------------------------ the server's callbacks (never waiting)
    def on_goal(self, goal) -> GoalResponse:
        """Every goal is accepted (a bad one is answered with its code); none once the node is ending."""
        return GoalResponse.REJECT if self._ctx.closed else GoalResponse.ACCEPT

    def on_accepted(self, goal_handle) -> None:
        """Admit the goal (preempting the running one) and execute it."""
        self.counts['accepted'] += 1
        self.slot.admit(bytes(goal_handle.goal_id.uuid))
        goal_handle.execute()

    def on_cancel(self, goal_handle) -> CancelResponse:
        """Accepted while the goal has not ended (it ends CANCELED at once); else rejected (its result is going out)."""
        if self.slot.cancel(bytes(goal_handle.goal_id.uuid)):
            return CancelResponse.ACCEPT
        return CancelResponse.REJECT

    @never_raises(fallback=_aborted)
    def execute(self, goal_handle):
        """Wait for the goal's job (or its preemption, cancel, the node's end) and answer it."""
        t0, received = time.monotonic(), self._ctx.now_ns()
        with self._busy:
            self._executing += 1
        try:
            key = bytes(goal_handle.goal_id.uuid)
            ticket = self.slot.ticket(key) or self.slot.admit(key)
            read = nc.read_through_poses_goal if self.through else nc.read_to_pose_goal
            goal = read(goal_handle.request)
            self.slot.run(ticket, lambda t: self._job(goal, received, t), closed=lambda: self._ctx.closed)
            return self._answer(goal_handle, ticket, time.monotonic() - t0)
        finally:
            with self._busy:
                self._executing -= 1
                self.last_end = time.monotonic()
                self._busy.notify_all()

    def wait_idle(self, timeout: float) -> bool:
        """Wait until no execute callback runs (their goals were ended); False if one still does after ``timeout``."""
        with self._busy:
            return self._busy.wait_for(lambda: self._executing == 0, timeout)

    # ------------------------------------------------------------------ the job (the plan runner's thread)
    def _job(self, goal: nc.GoalIn, received: int, ticket) -> Outcome | None:
        session, source = self._session, self.name
        with session.request():
            if ticket.ended:
                return None
            cfg = session.config
            if cfg is None or not session.active:
                message = (f'the node is {self._ctx.lifecycle_state}; activate it through ~/change_state')
                self._ctx.logger.warning(f'{source} refused: INACTIVE ({message})')
                return Outcome(False, 'INACTIVE', message)
            points = self._points(goal, cfg)
            if isinstance(points, Outcome):
                self._ctx.logger.warning(f'{source}: {points.reason}: {points.message}')
                session.report_refusal(source, Refusal(points.reason, points.message), received)
                return points
            return self._plan(*points, ticket, received)

    def _points(self, goal: nc.GoalIn, cfg: dict):
        """([start, goal, ...] in global_frame (each (x, y)), the last goal's yaw in global_frame), or the Outcome
        of a request that cannot be planned."""
        ids = list(cfg['planner_ids'])
        if goal.planner_id and goal.planner_id not in ids:
            return Outcome(False, 'INVALID_PLANNER', f'planner_id {goal.planner_id!r} is not one of planner_ids {ids}')
        if not goal.goals:
            return Outcome(False, 'NO_VIAPOINTS_GIVEN', 'no goals given (goals is empty)')
        points = []
        for i, pose in enumerate(goal.goals):
            if pose.problem:
                return Outcome(False, 'INVALID_GOAL', pose.problem)
            pose_in_global = self._to_global(pose, cfg, f'goals[{i}]' if self.through else 'goal')
            if isinstance(pose_in_global, Outcome):
                return pose_in_global
            xy, end_yaw = pose_in_global
            points.append(xy)
        if goal.use_start:
            if goal.start.problem:
                return Outcome(False, 'INVALID_START', goal.start.problem)
            start = self._to_global(goal.start, cfg, 'start')
            if isinstance(start, Outcome):
                return start
            start = start[0]
        else:
            try:
                start, _yaw = self._session.tf.robot(cfg, self._ctx.now_ns())
            except TransformError as e:
                return Outcome(False, 'TF_ERROR', f"no robot pose ({cfg['global_frame']!r} -> "
                                                  f"{cfg['robot_base_frame']!r}): {e}")
        return [np.asarray(start, float)] + points, end_yaw

    def _to_global(self, pose: nc.PoseIn, cfg: dict, what: str):
        """A pose's ((x, y), yaw) in global_frame (transformed with tf when in another frame), or a TF_ERROR
        Outcome."""
        frame, global_frame = pose.frame, cfg['global_frame']
        try:
            return self._session.tf.to_global(global_frame, frame, pose.xy, pose.yaw, self._ctx.now_ns() * 1e-9,
                                              cfg['transform_tolerance'])
        except TransformError as e:
            return Outcome(False, 'TF_ERROR', f'{what} in frame {frame!r} cannot be transformed into '
                                              f'{global_frame!r}: {e}')

    def _plan(self, points: list, end_yaw: float, ticket, received: int) -> Outcome | None:
        """Plan the legs points[0] -> points[1] -> ... on the committed state (the session held)."""
        session, source = self._session, self.name
        legs, results, estimate = len(points) - 1, [], 0.0
        for k in range(legs):
            if ticket.ended:                            # preempted or cancelled between two legs
                return None
            result, est = session.plan_query(points[k], points[k + 1], 0.0, source)
            estimate = None if est is None or estimate is None else estimate + est
            if not result.success:
                session.report(result, source, received, est)
                message = result.message
                if self.through:
                    message = (f"leg {k + 1} of {legs} ({'start' if k == 0 else f'goals[{k - 1}]'} -> goals[{k}]): "
                               f'{message}')
                return Outcome(False, result.reason, message)
            results.append(result)
        joined = results[0] if legs == 1 else nc.join_results(results)
        session.report(joined, source, received, estimate, on_plan=not ticket.ended)
        return Outcome(True, path=np.asarray(joined.path, float), end_yaw=end_yaw)

    # ------------------------------------------------------------------ the answer (the execute callback's thread)
    def _answer(self, goal_handle, ticket, seconds: float):
        """The goal's result and its terminal status, from how its ticket ended."""
        result = self.action.Result()
        result.planning_time = nc.duration_msg(seconds)
        cfg = self._session.config
        frame = cfg['global_frame'] if cfg else ''
        stamp = self._ctx.node.get_clock().now().to_msg()
        outcome = ticket.value if ticket.end == DONE else None
        if outcome is not None and outcome.success:
            result.path = nc.path_msg(outcome.path, frame, stamp, outcome.end_yaw)
            result.error_code = self.code(None, success=True)
            goal_handle.succeed()
            self.counts['succeeded'] += 1
            return result
        if outcome is not None:
            reason, message = outcome.reason, outcome.message
        elif ticket.end == PREEMPTED:
            reason, message = 'PREEMPTED', 'a newer goal on this action replaced this one'
        elif ticket.end == CANCELED:
            reason, message = 'CANCELED', 'cancelled by the client'
        elif ticket.end == CLOSED:
            reason, message = 'INACTIVE', str(ticket.value or 'the node is shutting down')
        else:
            reason, message = 'UNKNOWN', f'the plan failed: {ticket.value}'
        result.path.header.frame_id = frame
        result.path.header.stamp = stamp
        result.error_code = self.code(reason)
        result.error_msg = nav2_codes.error_msg(reason, message)
        if ticket.end == CANCELED:
            self._canceled(goal_handle)
        else:
            goal_handle.abort()
            self.counts['preempted' if ticket.end == PREEMPTED else 'aborted'] += 1
        return result

    def _canceled(self, goal_handle) -> None:
        """End a cancelled goal CANCELED once rclpy has marked it CANCELING (its cancel callback returned just now;
        rclpy updates the state after it), else (it never did) ABORTED."""
        deadline = time.monotonic() + CANCEL_SETTLE
        while not goal_handle.is_cancel_requested and time.monotonic() < deadline:
            time.sleep(0.001)
        try:
            goal_handle.canceled()
            self.counts['canceled'] += 1
        except Exception:  # noqa: BLE001 - not CANCELING after all: end it aborted
            goal_handle.abort()
            self.counts['aborted'] += 1


class _Ending:
    """Registered with the context after the servers, so destroyed before them (context.destroy_entities): ends
    every open goal and stops the plan runner."""

    def __init__(self, actions: 'Nav2Actions'):
        self._actions = actions

    def destroy(self) -> None:
        self._actions.end()


class Nav2Actions:
    """The two action servers, their goal slots and the plan runner they share (see the module)."""

    def __init__(self, ctx, session):
        self._ctx = ctx
        self._runner = PlanRunner('nav2_planner')
        self.to_pose = _Action(ctx, session, self._runner, ComputePathToPose, TO_POSE)
        self.through_poses = _Action(ctx, session, self._runner, ComputePathThroughPoses, THROUGH_POSES)

    def create(self) -> None:
        """Configure: the servers (relative names, as Nav2's planner_server)."""
        self._runner.start()
        for action in (self.to_pose, self.through_poses):
            self._ctx.own(action.create())
        self._ctx.own(_Ending(self))

    def end(self) -> None:
        """Cleanup, shutdown: every open goal ends (aborted), the plan in progress is waited for, and the execute
        callbacks; the servers (destroyed next) outlive the last goal's end by RESULT_GRACE, so its result goes out."""
        actions = (self.to_pose, self.through_poses)
        for action in actions:
            action.slot.close('the node was cleaned up or is shutting down')
        if not self._runner.stop(DRAIN_TIMEOUT):
            self._ctx.logger.warning(f'nav2 plan runner still running after {DRAIN_TIMEOUT:g} s')
        for action in actions:
            action.slot.close('the node was cleaned up or is shutting down')    # a goal admitted meanwhile
            if not action.wait_idle(DRAIN_TIMEOUT):
                self._ctx.logger.warning(f'{action.name}: a goal still running after {DRAIN_TIMEOUT:g} s')
        since = time.monotonic() - max(a.last_end for a in actions)
        if since < RESULT_GRACE:
            time.sleep(RESULT_GRACE - since)

    def counts(self) -> dict:
        """Goals per action so far: accepted, succeeded, aborted, canceled, preempted (tests, tools)."""
        return {a.name: dict(a.counts) for a in (self.to_pose, self.through_poses)}
