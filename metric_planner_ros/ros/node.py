"""The ``metric_planner`` ROS 2 node.

It only wires topics, the ``~/make_plan`` service and parameters to the core
(:class:`metric_planner_ros.core.MetricPlanner`); message handling lives in
:mod:`metric_planner_ros.ros.conversions`.

State: the obstacle discs (keyed by marker (ns, id)), the start and the goal. Every accepted
change replans and republishes ``plan``, ``metric_field`` (both latched) and ``diagnostics``.
A message that cannot be used (wrong frame, non-finite numbers, radius <= 0, an empty
MarkerArray, a start or goal outside the map) is rejected: a warning, a failed (empty) plan,
and the state stays as it was. A start or goal inside an obstacle is a valid state of the world
and is kept; its plan fails with START_OCCUPIED / GOAL_OCCUPIED until something changes.

Limits (docs/RELIABILITY.md): ``max_obstacles``, ``max_grid_cells``, ``max_field_markers`` and
``max_planning_time`` bound the work one input can cause; input over a limit is refused with the
reason LIMIT_EXCEEDED and changes nothing. Every committed change of the state (obstacles, start,
goal, parameters) increments the *scene revision*; every answer names, in its log line and
``diagnostics`` (``scene_revision``), the revision it was planned on.
"""
from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.core import MetricPlanner, Scene, default_scene, load_scene
from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.limits import LIMIT_EXCEEDED, MARKERS_PER_OBSTACLE, PlanBudget
from metric_planner_ros.ros.params import (LIMIT_PARAMS, MAX_COORDINATE, MAX_SCENE_FILE_BYTES, PARAMETERS,
                                           PLANNER_OPTIONS, ConfigError, field_marker_count, resolve_data_path,
                                           validate_config)
from metric_planner_ros.ros.revisions import RevisionLog, SceneRecord
from metric_planner_ros.ros.safety import Rejected, never_raises, spin_resilient

NODE_NAME = 'metric_planner'

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


class MetricPlannerNode(Node):
    """ROS 2 front end of the learned-metric planner."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.RLock()
        for name, (default, desc) in PARAMETERS.items():
            self.declare_parameter(name, default, desc)
        self._cfg = {name: self.get_parameter(name).value for name in PARAMETERS}
        self._cfg['bounds'] = [float(v) for v in self._cfg['bounds']]
        validate_config(self._cfg)
        self._budget = PlanBudget()                # limits, plan-time estimate, mirror of the planner's cache
        self._planner = self._load_planner(self._cfg)
        scene = self._load_scene(self._cfg['default_scene'])
        self._discs, self._start, self._goal = self._state_from_scene(scene)
        problem = self._limit_problem(self._discs, self._cfg, goal=self._goal, field=True)
        if problem:
            raise ConfigError(f"scene '{scene.name}': {problem}")
        self._field_key = None
        self._field_msg = None
        self._revisions = RevisionLog()
        self._commit_revision('start-up')

        self._input_group = MutuallyExclusiveCallbackGroup()
        self._service_group = MutuallyExclusiveCallbackGroup()
        self._plan_pub = self.create_publisher(PathMsg, 'plan', LATCHED_QOS)
        self._field_pub = self.create_publisher(MarkerArray, 'metric_field', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(MarkerArray, 'obstacles', self._on_obstacles, INPUT_QOS,
                                 callback_group=self._input_group)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, INPUT_QOS,
                                 callback_group=self._input_group)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose,
                                 INPUT_QOS, callback_group=self._input_group)
        self.create_service(GetPlan, '~/make_plan', self._on_make_plan,
                            callback_group=self._service_group)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.get_logger().info(
            f"metric_planner ready: frame '{self._cfg['global_frame']}', bounds {self._cfg['bounds']}, "
            f"grid {self._cfg['grid_size']}, scene '{scene.name}' with {len(self._discs)} obstacle(s); "
            f"planning from {self._start.tolist()} to {self._goal.tolist()}; limits: "
            f"{self._cfg['max_obstacles']} obstacles, {self._cfg['max_grid_cells']} grid cells, "
            f"{self._cfg['max_field_markers']} field markers, {self._cfg['max_planning_time']:g} s per plan")
        with self._lock:
            self._replan_and_publish('start-up')

    # ------------------------------------------------------------------ set-up helpers
    def _load_planner(self, cfg: dict):
        options = {k: cfg[k] for k in PLANNER_OPTIONS}
        if cfg['checkpoint']:
            path = resolve_data_path(cfg['checkpoint'])
            if not path.is_file():   # directories, devices (/dev/zero) and FIFOs are never opened
                raise ConfigError(f"checkpoint '{cfg['checkpoint']}' " +
                                  ('not found' if not path.exists() else 'is not a regular file'))
            return MetricPlanner.load(str(path), **options)
        return MetricPlanner.load(None, **options)

    def _load_scene(self, path: str) -> Scene:
        if not path:
            return default_scene()
        resolved = resolve_data_path(path)
        # SceneError (a ValueError) names the file and problems; the size cap bounds the parse
        scene = load_scene(resolved, max_bytes=MAX_SCENE_FILE_BYTES)
        far = [i for i, (x, y, r) in enumerate(scene.obstacles) if max(abs(x), abs(y), r) > MAX_COORDINATE]
        if far:
            raise ConfigError(f"scene '{scene.name}' ({resolved}): obstacle(s) {far[:10]} have a position or radius "
                              f"beyond {MAX_COORDINATE:g} m")
        b = [float(v) for v in scene.bounds]
        if b != self._cfg['bounds']:
            self.get_logger().warning(
                f"scene '{scene.name}' has bounds {b} but the node's map is the 'bounds' "
                f"parameter {self._cfg['bounds']}; using the parameter")
        return scene

    @staticmethod
    def _state_from_scene(scene: Scene):
        discs = {('scene', i): tuple(float(v) for v in row) for i, row in enumerate(scene.obstacles)}
        return discs, np.array(scene.start, dtype=float), np.array(scene.goal, dtype=float)

    # ------------------------------------------------------------------ limits and revisions
    def _graph_size(self, grid_size: int) -> int:
        stride = getattr(self._planner, 'search_stride', 1)
        return int(grid_size) if stride == 1 else (int(grid_size) + 2) // 2

    def _estimate(self, discs, cfg, goal=None, field=False) -> float:
        """Estimated seconds to plan on ``discs`` (warm when the planner holds this scene and goal)."""
        return self._budget.estimate(conv.discs_array(discs), cfg, self._graph_size(cfg['grid_size']), goal,
                                     field_marker_count(cfg) if field else 0)

    def _limit_problem(self, discs, cfg=None, goal=None, field=False) -> str | None:
        """Why planning on ``discs`` with ``cfg`` would go over a limit, or None."""
        cfg = self._cfg if cfg is None else cfg
        return self._budget.problem(conv.discs_array(discs), cfg, self._graph_size(cfg['grid_size']), goal,
                                    field_marker_count(cfg) if field else 0)

    @property
    def _revision(self) -> int:
        return self._revisions.current

    @property
    def _planner_gen(self) -> int:
        return self._budget.generation

    def _commit_revision(self, source: str) -> None:
        """The state changed: a new scene revision (kept in a bounded history)."""
        self._revisions.commit(source, conv.discs_array(self._discs), self._start, self._goal, self._cfg)

    # ------------------------------------------------------------------ planning
    def _base_scene(self, discs) -> Scene:
        """The map and obstacles; start and goal are passed to the planner as overrides."""
        b = self._cfg['bounds']
        centre = [(b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0]
        return Scene(name='ros', bounds=tuple(b), start=np.array(centre), goal=np.array(centre),
                     obstacles=conv.discs_array(discs))

    def _plan(self, discs, start, goal, tolerance: float = 0.0):
        t0 = time.perf_counter()
        try:
            result = self._planner.plan(self._base_scene(discs), start=np.asarray(start, dtype=float),
                                        goal=np.asarray(goal, dtype=float), goal_tolerance=float(tolerance))
        except ValueError as e:   # includes SceneError
            return Rejected('INVALID_INPUT', str(e).replace('\n', ' '), start=start, goal=goal)
        except Exception as e:  # noqa: BLE001 - the node keeps serving whatever the planner does
            self.get_logger().error(f'planner failed: {type(e).__name__}: {e}')
            return Rejected('INVALID_INPUT', f'planner error: {type(e).__name__}: {e}', start=start, goal=goal)
        timings = getattr(result, 'timings', None)
        if isinstance(timings, dict):
            timings['wall'] = (time.perf_counter() - t0) * 1e3     # as the node saw it (diagnostics: time_wall_ms)
        else:
            timings = {}
        cfg = self._cfg
        self._budget.observe(timings, conv.discs_array(discs), result.goal, cfg, self._graph_size(cfg['grid_size']),
                             getattr(self._planner, 'cache_size', 1))
        return result

    def _report(self, result, source: str, estimate: float | None = None) -> None:
        line = conv.plan_summary(result, source, revision=self._revision)
        timings = getattr(result, 'timings', None) or {}
        total_ms = max(float(timings.get('total', 0.0)), float(timings.get('wall', 0.0)))
        limit_ms = 1e3 * self._cfg['max_planning_time']
        over = total_ms > limit_ms
        if result.success:
            self.get_logger().info(line)
            if not result.collision_free:
                self.get_logger().warning(f'plan[{source}] is NOT collision-free (guard disabled?)')
        else:
            self.get_logger().warning(line)
        if over:
            self.get_logger().warning(f'plan[{source}] took {total_ms:.0f} ms, over max_planning_time '
                                      f'{self._cfg["max_planning_time"]:g} s (the estimate learns from this)')
        extra = {'scene_revision': self._revision, 'obstacles': len(self._discs),
                 'time_limit_ms': limit_ms, 'time_limit_exceeded': over}
        if estimate is not None:
            extra['estimated_ms'] = 1e3 * estimate
        self._diag_pub.publish(conv.plan_result_to_diagnostics(
            result, self.get_clock().now().to_msg(), source=source, extra=extra))

    def _publish_plan(self, result) -> None:
        path = result.path if result.success else np.zeros((0, 2))
        self._plan_pub.publish(conv.path_to_msg(path, self._cfg['global_frame'],
                                                self.get_clock().now().to_msg()))

    def _publish_field(self) -> None:
        """Publish the metric field for the current obstacles and goal (cached per change)."""
        cfg = self._cfg
        key = (conv.discs_array(self._discs).tobytes(), self._goal.tobytes(), tuple(cfg['bounds']),
               cfg['grid_size'], cfg['field_stride'], cfg['global_frame'], self._planner_gen)
        if key != self._field_key:
            stamp = self.get_clock().now().to_msg()
            try:
                scene = self._base_scene(self._discs).with_(goal=self._goal)
                xs, ys = conv.field_lattice(cfg['bounds'], cfg['grid_size'], cfg['field_stride'])
                G = self._planner.metric_field(scene, xs, ys)
                msg = conv.metric_field_to_marker_array(xs, ys, G, cfg['global_frame'], stamp)
            except Exception as e:  # noqa: BLE001 - a bad field must not take the node down
                self.get_logger().warning(f'metric_field not available: {e}'.replace('\n', ' '))
                msg = MarkerArray(markers=[Marker(ns='metric_field', action=Marker.DELETEALL)])
                msg.markers[0].header.frame_id = cfg['global_frame']
                msg.markers[0].header.stamp = stamp
            self._field_key, self._field_msg = key, msg
        self._field_pub.publish(self._field_msg)

    def _replan_and_publish(self, source: str) -> None:
        estimate = self._estimate(self._discs, self._cfg, goal=self._goal, field=True)
        result = self._plan(self._discs, self._start, self._goal)
        self._report(result, source, estimate)
        self._publish_plan(result)
        self._publish_field()

    def _reject(self, source: str, reason: str, message: str, start=None, goal=None) -> None:
        """Refuse an input: warn, publish a failed plan, keep the state."""
        self.get_logger().warning(f'{source}: {message}; state unchanged (scene revision {self._revision})')
        result = Rejected(reason, message, start=start, goal=goal)
        self._report(result, source)
        self._publish_plan(result)

    def _update(self, source: str, discs=None, start=None, goal=None) -> None:
        """Plan on a candidate state; commit it unless it is over a limit or the new start/goal is off the map."""
        new_discs = self._discs if discs is None else discs
        new_start = self._start if start is None else start
        new_goal = self._goal if goal is None else goal
        changes_field = discs is not None or goal is not None
        problem = self._limit_problem(new_discs, goal=new_goal, field=changes_field)
        if problem:
            self._reject(source, LIMIT_EXCEEDED, f'{source} refused: {problem}', new_start, new_goal)
            return
        estimate = self._estimate(new_discs, self._cfg, goal=new_goal, field=changes_field)
        result = self._plan(new_discs, new_start, new_goal)
        off_map = ((start is not None and result.reason == 'START_OUTSIDE_MAP')
                   or (goal is not None and result.reason == 'GOAL_OUTSIDE_MAP'))
        if off_map or result.reason == 'INVALID_INPUT':
            self._reject(source, result.reason, result.message, new_start, new_goal)
            return
        self._discs, self._start, self._goal = new_discs, new_start, new_goal
        self._commit_revision(source)
        self._report(result, source, estimate)
        self._publish_plan(result)
        self._publish_field()

    # ------------------------------------------------------------------ callbacks
    @never_raises
    def _on_obstacles(self, msg: MarkerArray) -> None:
        with self._lock:
            limit = MARKERS_PER_OBSTACLE * self._cfg['max_obstacles'] + 1
            if len(msg.markers) > limit:
                self._reject('obstacles', LIMIT_EXCEEDED,
                             f'MarkerArray refused: {len(msg.markers)} markers, over {limit} '
                             f'({MARKERS_PER_OBSTACLE} x max_obstacles {self._cfg["max_obstacles"]} + 1)')
                return
            try:
                discs, warnings = conv.apply_marker_array(self._discs, msg, self._cfg['global_frame'])
            except conv.InputError as e:
                self._reject('obstacles', 'INVALID_INPUT', f'MarkerArray rejected: {e}')
                return
            for w in warnings:
                self.get_logger().warning(f'obstacles: {w}')
            self.get_logger().info(f'obstacles: {len(discs)} disc(s) after {len(msg.markers)} marker(s)')
            self._update('obstacles', discs=discs)

    @never_raises
    def _on_goal(self, msg: PoseStamped) -> None:
        self._on_pose(msg, 'goal_pose', 'goal')

    @never_raises
    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        self._on_pose(msg, 'initialpose', 'start')

    def _on_pose(self, msg, source: str, which: str) -> None:
        """A new goal (``which='goal'``) or start from RViz's tools: replan, or refuse it with a reason."""
        with self._lock:
            try:
                xy = conv.pose_to_xy(msg, self._cfg['global_frame'], source)
            except conv.InputError as e:
                self._reject(source, 'INVALID_INPUT', str(e))
                return
            self._update(source, **{which: xy})

    @never_raises
    def _on_make_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        # One consistent view: frame, obstacles and planner are read under the lock that every
        # state change takes, so an answer never mixes two scene revisions.
        with self._lock:
            frame = self._cfg['global_frame']
            try:
                start = conv.pose_to_xy(request.start, frame, 'make_plan start')
                goal = conv.pose_to_xy(request.goal, frame, 'make_plan goal')
                tolerance = float(request.tolerance)
                if not math.isfinite(tolerance) or tolerance < 0.0:
                    raise conv.InputError(f'make_plan tolerance must be finite and >= 0, got {tolerance}')
            except conv.InputError as e:
                self.get_logger().warning(f'make_plan: {e}')
                raw = request.start.pose.position
                self._report(Rejected('INVALID_INPUT', str(e), start=np.array([raw.x, raw.y])), 'make_plan')
                path = np.zeros((0, 2))
            else:
                problem = self._limit_problem(self._discs, goal=goal)
                if problem:
                    self.get_logger().warning(f'make_plan refused: {problem}')
                    self._report(Rejected(LIMIT_EXCEEDED, f'make_plan refused: {problem}', start=start, goal=goal),
                                 'make_plan')
                    path = np.zeros((0, 2))
                else:
                    estimate = self._estimate(self._discs, self._cfg, goal=goal)
                    result = self._plan(self._discs, start, goal, tolerance)
                    self._report(result, 'make_plan', estimate)
                    path = result.path if result.success else np.zeros((0, 2))
        response.plan = conv.path_to_msg(path, frame, self.get_clock().now().to_msg())
        return response

    @never_raises
    def _on_set_parameters(self, params) -> SetParametersResult:
        with self._lock:
            new = dict(self._cfg)
            names = sorted({p.name for p in params if p.name in PARAMETERS})
            try:
                for p in params:
                    if p.name in PARAMETERS:
                        new[p.name] = [float(v) for v in p.value] if p.name == 'bounds' else p.value
                changed = {k for k in PARAMETERS if new[k] != self._cfg[k]}
            except Exception as e:  # noqa: BLE001 - a value of the wrong type (rclpy's checks bypassed)
                reason = f'rejected {", ".join(names)}: {type(e).__name__}: {e}'.replace('\n', ' ')
                self.get_logger().warning(reason)
                return SetParametersResult(successful=False, reason=reason)
            if not changed:
                return SetParametersResult(successful=True)
            try:
                validate_config(new)
                state = None
                if 'default_scene' in changed:
                    old_cfg, self._cfg = self._cfg, new
                    try:
                        state = self._state_from_scene(self._load_scene(new['default_scene']))
                    finally:
                        self._cfg = old_cfg
                planner = self._planner
                if 'checkpoint' in changed:
                    planner = self._load_planner(new)
                # the limits hold for the state the node would be in (cold: the planner cache is dropped)
                discs = self._discs if state is None else state[0]
                if len(discs) > new['max_obstacles']:
                    raise ConfigError(f"the scene has {len(discs)} obstacles, over max_obstacles {new['max_obstacles']}")
                estimate = self._estimate(discs, new, field=True)
                if estimate > new['max_planning_time']:
                    raise ConfigError(f"estimated planning time {estimate:.3g} s on the scene ({len(discs)} obstacles, "
                                      f"grid {new['grid_size']}) is over max_planning_time {new['max_planning_time']:g} s")
                reconfigure = planner is self._planner and bool(changed & set(PLANNER_OPTIONS))
                if reconfigure:
                    try:
                        planner.configure(**{k: new[k] for k in PLANNER_OPTIONS})
                    except Exception:
                        planner.configure(**{k: self._cfg[k] for k in PLANNER_OPTIONS})
                        raise
            except Exception as e:  # noqa: BLE001 - any failure rejects the change with its reason
                reason = f'rejected {", ".join(sorted(changed))}: {e}'.replace('\n', ' ')
                if 'checkpoint' in changed:
                    source = getattr(self._planner, 'meta', {}).get('source', 'the shipped weights')
                    reason += f'; keeping the current model ({source})'
                self.get_logger().warning(reason)
                return SetParametersResult(successful=False, reason=reason)
            if planner is not self._planner or reconfigure:
                self._budget.new_planner()
            self._cfg, self._planner = new, planner
            if state is not None:
                self._discs, self._start, self._goal = state
            self.get_logger().info('parameters changed: ' + ', '.join(f'{k}={new[k]!r}' for k in sorted(changed)))
            if changed - set(LIMIT_PARAMS):
                self._commit_revision('parameters')
                self._replan_and_publish('parameters')
            return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ introspection (tests)
    @property
    def planner(self):
        return self._planner

    @property
    def revision(self) -> int:
        """The current scene revision (1 at start-up; +1 per committed change)."""
        with self._lock:
            return self._revision

    def scene_at(self, revision: int) -> SceneRecord | None:
        """The record of a scene revision (the last REVISION_HISTORY are kept), else None."""
        with self._lock:
            return self._revisions.at(revision)

    def state(self):
        """(discs (N, 3), start, goal) copies."""
        with self._lock:
            return conv.discs_array(self._discs), self._start.copy(), self._goal.copy()

    def snapshot(self) -> dict:
        """Everything a rejected input must leave unchanged, as plain comparable values."""
        with self._lock:
            return {
                'discs': dict(self._discs), 'start': tuple(self._start.tolist()), 'goal': tuple(self._goal.tolist()),
                'revision': self._revision, 'cfg': {k: (tuple(v) if isinstance(v, list) else v)
                                                    for k, v in self._cfg.items()},
                'parameters': {k: (tuple(v) if isinstance(v, (list, tuple)) else v)
                               for k, v in ((n, self.get_parameter(n).value) for n in PARAMETERS)},
                'planner': (id(self._planner), self._planner_gen,
                            tuple(getattr(self._planner, k) for k in PLANNER_OPTIONS)),
                'field_key': self._field_key,
            }


def main(args=None) -> int:
    """Entry point of ``metric_planner_node``: spin until Ctrl-C or shutdown.

    Exits 1 with ``metric_planner: cannot start: <reason>`` when the configuration, the scene or
    the checkpoint cannot be used (the node never starts on a model it could not verify).
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = MetricPlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        spin_resilient(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as e:  # noqa: BLE001 - ConfigError, SceneError, CheckpointError, ParameterException, OSError...
        text = str(e).replace('\n', ' ')
        print(f'metric_planner: cannot start: {type(e).__name__}: {text}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
