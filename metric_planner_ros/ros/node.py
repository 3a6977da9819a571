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
"""
from __future__ import annotations

import functools
import math
import os
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.core import MetricPlanner, Scene, default_scene, load_scene
from metric_planner_ros.ros import conversions as conv

NODE_NAME = 'metric_planner'
PACKAGE = 'metric_planner_ros'
PLANNER_OPTIONS = ('grid_size', 'neighbourhood', 'guard', 'robot_radius', 'refine')
FIELD_PARAMS = ('bounds', 'grid_size', 'field_stride', 'checkpoint', 'global_frame')

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


@dataclass
class _Rejected:
    """A failed plan for input the node refused before it reached the planner.

    Duck-types the fields of the core's PlanResult that the node reports.
    """

    reason: str
    message: str
    success: bool = False
    collision_free: bool = False
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cost: float = math.inf
    cost_grid: float = math.inf
    length: float = 0.0
    clearance: float = math.nan
    timings: dict = field(default_factory=lambda: {'total': 0.0})
    start: np.ndarray | None = None
    goal: np.ndarray | None = None


def _descriptor(description: str, type_: int, *, fp_range=None, int_range=None,
                constraints: str = '') -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, type=type_, additional_constraints=constraints)
    if fp_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=fp_range[0], to_value=fp_range[1], step=0.0)]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=int_range[2])]
    return d


# name -> (default, descriptor)
PARAMETERS = {
    'global_frame': ('map', _descriptor(
        'Frame of every input and output; messages in another frame are rejected (no tf).',
        ParameterType.PARAMETER_STRING, constraints='non-empty frame id')),
    'bounds': ([-1.5, 1.5, -1.5, 1.5], _descriptor(
        'Map rectangle [xmin, xmax, ymin, ymax] in metres.', ParameterType.PARAMETER_DOUBLE_ARRAY,
        constraints='4 finite numbers, xmin < xmax, ymin < ymax')),
    'grid_size': (101, _descriptor(
        'Lattice nodes per side of the planning graph.', ParameterType.PARAMETER_INTEGER,
        int_range=(11, 401, 1))),
    'neighbourhood': (16, _descriptor(
        'Graph connectivity: 8 or 16 neighbours.', ParameterType.PARAMETER_INTEGER,
        int_range=(8, 16, 8))),
    'refine': (True, _descriptor(
        'Refine the lattice geodesic continuously.', ParameterType.PARAMETER_BOOL)),
    'guard': (True, _descriptor(
        "The core's geometric guard: never return a path that touches an obstacle.",
        ParameterType.PARAMETER_BOOL)),
    'robot_radius': (0.0, _descriptor(
        'Discs are inflated by this radius (m) for planning and checking.',
        ParameterType.PARAMETER_DOUBLE, fp_range=(0.0, 5.0))),
    'checkpoint': ('', _descriptor(
        'Model checkpoint file; empty = the weights shipped with the package.',
        ParameterType.PARAMETER_STRING)),
    'field_stride': (5, _descriptor(
        'Publish one metric_field ellipse every field_stride lattice nodes.',
        ParameterType.PARAMETER_INTEGER, int_range=(1, 100, 1))),
    'default_scene': ('', _descriptor(
        "Scene YAML loaded at start-up (and when set); empty = the paper's training scene.",
        ParameterType.PARAMETER_STRING)),
}


def _never_raises(method):
    """Callbacks log unexpected exceptions instead of propagating them into the executor."""
    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except Exception as e:  # noqa: BLE001 - the node must keep serving
            self.get_logger().error(f'{method.__name__}: unexpected {type(e).__name__}: {e}')
            for a in args:
                if isinstance(a, GetPlan.Response):
                    return a
            return None
    return wrapper


class ConfigError(ValueError):
    """A parameter value the node cannot use."""


def resolve_data_path(path: str) -> Path:
    """Resolve a file parameter: absolute, relative to the cwd, or to the package's share dir."""
    p = Path(os.path.expanduser(path))
    if p.is_absolute() or p.exists():
        return p
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # noqa: BLE001 - not installed in an ament prefix
        pass
    candidates.append(Path(__file__).resolve().parents[2])   # source tree
    for base in candidates:
        for c in (base / p, base / 'config' / p):
            if c.exists():
                return c
    return p


def validate_config(cfg: dict) -> None:
    """Checks that descriptors cannot express; raises ConfigError with a reason."""
    frame = cfg['global_frame']
    if not frame or frame.strip() != frame or frame.startswith('/'):
        raise ConfigError(f"global_frame must be a non-empty frame id without spaces or a leading '/', got {frame!r}")
    b = list(cfg['bounds'])
    if len(b) != 4 or not all(math.isfinite(v) for v in b):
        raise ConfigError(f'bounds must be 4 finite numbers [xmin, xmax, ymin, ymax], got {b}')
    if not (b[0] < b[1] and b[2] < b[3]):
        raise ConfigError(f'bounds must satisfy xmin < xmax and ymin < ymax, got {b}')
    if cfg['neighbourhood'] not in (8, 16):
        raise ConfigError(f"neighbourhood must be 8 or 16, got {cfg['neighbourhood']}")
    if not math.isfinite(cfg['robot_radius']) or cfg['robot_radius'] < 0:
        raise ConfigError(f"robot_radius must be finite and >= 0, got {cfg['robot_radius']}")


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
        self._planner = self._load_planner(self._cfg)
        scene = self._load_scene(self._cfg['default_scene'])
        self._discs, self._start, self._goal = self._state_from_scene(scene)
        self._field_key = None
        self._field_msg = None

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
            f"planning from {self._start.tolist()} to {self._goal.tolist()}")
        with self._lock:
            self._replan_and_publish('start-up')

    # ------------------------------------------------------------------ set-up helpers
    def _load_planner(self, cfg: dict):
        options = {k: cfg[k] for k in PLANNER_OPTIONS}
        if cfg['checkpoint']:
            path = resolve_data_path(cfg['checkpoint'])
            if not path.is_file():
                raise ConfigError(f"checkpoint '{cfg['checkpoint']}' not found")
            return MetricPlanner.load(str(path), **options)
        return MetricPlanner.load(None, **options)

    def _load_scene(self, path: str) -> Scene:
        if not path:
            return default_scene()
        resolved = resolve_data_path(path)
        scene = load_scene(resolved)   # SceneError (a ValueError) names the file and problems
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

    # ------------------------------------------------------------------ planning
    def _base_scene(self, discs) -> Scene:
        """The map and obstacles; start and goal are passed to the planner as overrides."""
        b = self._cfg['bounds']
        centre = [(b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0]
        return Scene(name='ros', bounds=tuple(b), start=np.array(centre), goal=np.array(centre),
                     obstacles=conv.discs_array(discs))

    def _plan(self, discs, start, goal, tolerance: float = 0.0):
        try:
            return self._planner.plan(self._base_scene(discs), start=np.asarray(start, dtype=float),
                                      goal=np.asarray(goal, dtype=float), goal_tolerance=float(tolerance))
        except ValueError as e:   # includes SceneError
            return _Rejected('INVALID_INPUT', str(e).replace('\n', ' '), start=start, goal=goal)
        except Exception as e:  # noqa: BLE001 - the node keeps serving whatever the planner does
            self.get_logger().error(f'planner failed: {type(e).__name__}: {e}')
            return _Rejected('INVALID_INPUT', f'planner error: {type(e).__name__}: {e}', start=start, goal=goal)

    def _report(self, result, source: str) -> None:
        line = conv.plan_summary(result, source)
        if result.success:
            self.get_logger().info(line)
            if not result.collision_free:
                self.get_logger().warning(f'plan[{source}] is NOT collision-free (guard disabled?)')
        else:
            self.get_logger().warning(line)
        self._diag_pub.publish(conv.plan_result_to_diagnostics(
            result, self.get_clock().now().to_msg(), source=source))

    def _publish_plan(self, result) -> None:
        path = result.path if result.success else np.zeros((0, 2))
        self._plan_pub.publish(conv.path_to_msg(path, self._cfg['global_frame'],
                                                self.get_clock().now().to_msg()))

    def _publish_field(self) -> None:
        """Publish the metric field for the current obstacles and goal (cached per change)."""
        cfg = self._cfg
        key = (conv.discs_array(self._discs).tobytes(), self._goal.tobytes(), tuple(cfg['bounds']),
               cfg['grid_size'], cfg['field_stride'], cfg['global_frame'], id(self._planner))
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
        result = self._plan(self._discs, self._start, self._goal)
        self._report(result, source)
        self._publish_plan(result)
        self._publish_field()

    def _reject(self, source: str, reason: str, message: str, start=None, goal=None) -> None:
        """Refuse an input: warn, publish a failed plan, keep the state."""
        self.get_logger().warning(f'{source}: {message}; state unchanged')
        result = _Rejected(reason, message, start=start, goal=goal)
        self._report(result, source)
        self._publish_plan(result)

    def _update(self, source: str, discs=None, start=None, goal=None) -> None:
        """Plan on a candidate state; commit it unless the new start/goal is off the map."""
        new_discs = self._discs if discs is None else discs
        new_start = self._start if start is None else start
        new_goal = self._goal if goal is None else goal
        result = self._plan(new_discs, new_start, new_goal)
        off_map = ((start is not None and result.reason == 'START_OUTSIDE_MAP')
                   or (goal is not None and result.reason == 'GOAL_OUTSIDE_MAP'))
        if off_map or result.reason == 'INVALID_INPUT':
            self._reject(source, result.reason, result.message, new_start, new_goal)
            return
        self._discs, self._start, self._goal = new_discs, new_start, new_goal
        self._report(result, source)
        self._publish_plan(result)
        self._publish_field()

    # ------------------------------------------------------------------ callbacks
    @_never_raises
    def _on_obstacles(self, msg: MarkerArray) -> None:
        with self._lock:
            try:
                discs, warnings = conv.apply_marker_array(self._discs, msg, self._cfg['global_frame'])
            except conv.InputError as e:
                self._reject('obstacles', 'INVALID_INPUT', f'MarkerArray rejected: {e}')
                return
            for w in warnings:
                self.get_logger().warning(f'obstacles: {w}')
            self.get_logger().info(f'obstacles: {len(discs)} disc(s) after {len(msg.markers)} marker(s)')
            self._update('obstacles', discs=discs)

    @_never_raises
    def _on_goal(self, msg: PoseStamped) -> None:
        with self._lock:
            try:
                goal = conv.pose_to_xy(msg, self._cfg['global_frame'], 'goal_pose')
            except conv.InputError as e:
                self._reject('goal_pose', 'INVALID_INPUT', str(e))
                return
            self._update('goal_pose', goal=goal)

    @_never_raises
    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        with self._lock:
            try:
                start = conv.pose_to_xy(msg, self._cfg['global_frame'], 'initialpose')
            except conv.InputError as e:
                self._reject('initialpose', 'INVALID_INPUT', str(e))
                return
            self._update('initialpose', start=start)

    @_never_raises
    def _on_make_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        frame = self._cfg['global_frame']
        try:
            start = conv.pose_to_xy(request.start, frame, 'make_plan start')
            goal = conv.pose_to_xy(request.goal, frame, 'make_plan goal')
            tolerance = float(request.tolerance)
            if not math.isfinite(tolerance) or tolerance < 0.0:
                raise conv.InputError(f'make_plan tolerance must be finite and >= 0, got {tolerance}')
        except conv.InputError as e:
            with self._lock:
                self.get_logger().warning(f'make_plan: {e}')
                raw = request.start.pose.position
                self._report(_Rejected('INVALID_INPUT', str(e), start=np.array([raw.x, raw.y])), 'make_plan')
            response.plan = conv.path_to_msg(np.zeros((0, 2)), frame, self.get_clock().now().to_msg())
            return response
        with self._lock:
            result = self._plan(self._discs, start, goal, tolerance)
            self._report(result, 'make_plan')
        path = result.path if result.success else np.zeros((0, 2))
        response.plan = conv.path_to_msg(path, frame, self.get_clock().now().to_msg())
        return response

    def _on_set_parameters(self, params) -> SetParametersResult:
        with self._lock:
            new = dict(self._cfg)
            for p in params:
                if p.name not in PARAMETERS:
                    continue
                value = p.value
                if p.name == 'bounds':
                    value = [float(v) for v in value]
                new[p.name] = value
            changed = {k for k in PARAMETERS if new[k] != self._cfg[k]}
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
                elif changed & set(PLANNER_OPTIONS):
                    try:
                        planner.configure(**{k: new[k] for k in PLANNER_OPTIONS})
                    except Exception:
                        planner.configure(**{k: self._cfg[k] for k in PLANNER_OPTIONS})
                        raise
            except Exception as e:  # noqa: BLE001 - any failure rejects the change with its reason
                reason = f'rejected {", ".join(sorted(changed))}: {e}'.replace('\n', ' ')
                self.get_logger().warning(reason)
                return SetParametersResult(successful=False, reason=reason)
            self._cfg, self._planner = new, planner
            if state is not None:
                self._discs, self._start, self._goal = state
            self.get_logger().info('parameters changed: ' + ', '.join(f'{k}={new[k]!r}' for k in sorted(changed)))
            self._replan_and_publish('parameters')
            return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ introspection (tests)
    @property
    def planner(self):
        return self._planner

    def state(self):
        """(discs (N, 3), start, goal) copies."""
        with self._lock:
            return conv.discs_array(self._discs), self._start.copy(), self._goal.copy()


def main(args=None) -> int:
    """Entry point of ``metric_planner_node``: spin until Ctrl-C or shutdown."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = MetricPlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ValueError, OSError, ParameterException) as e:
        print(f'metric_planner: cannot start: {e}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
