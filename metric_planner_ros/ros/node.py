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

import functools
import math
import os
import sys
import threading
import time
from collections import OrderedDict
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
# Limits: changing one of these neither replans nor changes the scene revision.
LIMIT_PARAMS = ('max_obstacles', 'max_grid_cells', 'max_field_markers', 'max_planning_time')
LIMIT_EXCEEDED = 'LIMIT_EXCEEDED'
# A MarkerArray may carry at most this many markers per allowed obstacle (plus one, for a
# leading DELETEALL): the work of reading a message is bounded before it is looked at.
MARKERS_PER_OBSTACLE = 4
MAX_SCENE_FILE_BYTES = 1 << 20     # default_scene files larger than 1 MiB are refused
MAX_COORDINATE = conv.MAX_COORDINATE   # bounds and scene discs beyond +-1000 km are refused
MIN_MAP_SPAN = 1e-3                # a map narrower than 1 mm is refused
REVISION_HISTORY = 4096            # scene revisions kept for scene_at() (tests, post-mortems)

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
        constraints='4 finite numbers within +-1e6, xmin < xmax, ymin < ymax, each span >= 1e-3')),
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
    'max_obstacles': (256, _descriptor(
        'Most obstacle discs the node holds; a MarkerArray that would exceed it (or that carries more '
        'than 4 markers per allowed obstacle) is refused.', ParameterType.PARAMETER_INTEGER,
        int_range=(0, 100000, 1))),
    'max_grid_cells': (401 * 401, _descriptor(
        'Most lattice cells grid_size^2 of the planning graph.', ParameterType.PARAMETER_INTEGER,
        int_range=(121, 1001 * 1001, 1))),
    'max_field_markers': (101 * 101, _descriptor(
        'Most metric_field ellipses ceil(grid_size / field_stride)^2 per published field.',
        ParameterType.PARAMETER_INTEGER, int_range=(1, 1000000, 1))),
    'max_planning_time': (2.0, _descriptor(
        'Seconds: an input or request whose estimated planning time exceeds this is refused '
        '(LIMIT_EXCEEDED); the measured time of every plan is in diagnostics.',
        ParameterType.PARAMETER_DOUBLE, fp_range=(0.001, 600.0))),
}


def _never_raises(method):
    """Callbacks log unexpected exceptions instead of propagating them into the executor.

    A failed ``~/make_plan`` still answers (an empty plan in the global frame); a failed parameter
    callback refuses the change with the exception as its reason.
    """
    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except Exception as e:  # noqa: BLE001 - the node must keep serving
            text = f'{method.__name__}: unexpected {type(e).__name__}: {e}'.replace('\n', ' ')
            try:
                self.get_logger().error(text)
            except Exception:  # noqa: BLE001 - logging itself failed (shutdown); stay silent
                pass
            for a in args:
                if isinstance(a, GetPlan.Response):
                    try:
                        a.plan = PathMsg()
                        a.plan.header.frame_id = self._cfg['global_frame']
                    except Exception:  # noqa: BLE001
                        pass
                    return a
            if method.__name__ == '_on_set_parameters':
                return SetParametersResult(successful=False, reason=text)
            return None
    return wrapper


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
    if max(abs(v) for v in b) > MAX_COORDINATE or min(b[1] - b[0], b[3] - b[2]) < MIN_MAP_SPAN:
        raise ConfigError(f'bounds must lie within +-{MAX_COORDINATE:g} m and span at least {MIN_MAP_SPAN:g} m '
                          f'per axis, got {b}')
    if cfg['neighbourhood'] not in (8, 16):
        raise ConfigError(f"neighbourhood must be 8 or 16, got {cfg['neighbourhood']}")
    if not math.isfinite(cfg['robot_radius']) or cfg['robot_radius'] < 0:
        raise ConfigError(f"robot_radius must be finite and >= 0, got {cfg['robot_radius']}")
    cells = cfg['grid_size'] ** 2
    if cells > cfg['max_grid_cells']:
        raise ConfigError(f"grid_size {cfg['grid_size']} gives {cells} lattice cells, over max_grid_cells "
                          f"{cfg['max_grid_cells']}")
    markers = field_marker_count(cfg)
    if markers > cfg['max_field_markers']:
        raise ConfigError(f"grid_size {cfg['grid_size']} with field_stride {cfg['field_stride']} gives {markers} "
                          f"metric_field markers, over max_field_markers {cfg['max_field_markers']} "
                          f"(raise field_stride)")
    t = cfg['max_planning_time']
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f'max_planning_time must be a finite number of seconds > 0, got {t}')


def field_marker_count(cfg: dict) -> int:
    """Ellipses in one metric_field message (without its DELETEALL)."""
    per_side = -(-int(cfg['grid_size']) // max(1, int(cfg['field_stride'])))
    return per_side * per_side


class PlanTimeModel:
    """Online estimate of a plan's wall time, used to refuse work over ``max_planning_time``.

    t = field_rate * grid_size^2 * (N+1)          network on the lattice (cold scene/goal only)
      + graph_rate * (graph_size^2 * neighbourhood + 8000 N)   edge costs + guard + search (cold)
      + refine_rate * (N+10)                      refinement + verification (every plan)
      + base
    (N = obstacle count). The priors are upper bounds measured on a 2-core machine under load;
    every plan's stage timings update the rates (exponential average), so the estimate follows
    the machine the node runs on. Stage times of a cached scene are its cold times, so every
    plan is a valid sample.
    """

    PRIORS = {'field': 0.8e-6, 'graph': 0.06e-6, 'refine': 2.5e-3}
    BASE = 0.005
    ALPHA = 0.25

    def __init__(self):
        self.rates = dict(self.PRIORS)
        self.samples = 0

    @staticmethod
    def units(grid_size: int, graph_size: int, neighbourhood: int, n_obstacles: int) -> dict:
        return {'field': float(grid_size) ** 2 * (n_obstacles + 1),
                'graph': float(graph_size) ** 2 * neighbourhood + 8000.0 * n_obstacles,
                'refine': float(n_obstacles + 10)}

    def estimate(self, grid_size, graph_size, neighbourhood, n_obstacles, refine=True, warm=False,
                 field_markers=0) -> float:
        """Seconds for one plan (plus computing ``field_markers`` metric_field samples)."""
        u = self.units(grid_size, graph_size, neighbourhood, n_obstacles)
        t = self.BASE + (self.rates['refine'] * u['refine'] if refine else 0.0)
        if not warm:
            t += self.rates['field'] * u['field'] + self.rates['graph'] * u['graph']
        if field_markers:
            t += self.rates['field'] * field_markers * (n_obstacles + 1) + 40e-6 * field_markers
        return t

    def observe(self, timings: dict, grid_size, graph_size, neighbourhood, n_obstacles) -> None:
        """Update the rates from a plan's per-stage timings (milliseconds)."""
        if not timings or 'field' not in timings:
            return
        u = self.units(grid_size, graph_size, neighbourhood, n_obstacles)
        samples = {'field': timings.get('field', 0.0),
                   'graph': timings.get('graph', 0.0) + timings.get('search', 0.0),
                   'refine': timings.get('refine', 0.0) + timings.get('verify', 0.0)}
        for k, ms in samples.items():
            if not (math.isfinite(ms) and ms >= 0 and u[k] > 0):
                continue
            rate = min(max(ms * 1e-3 / u[k], self.PRIORS[k] / 50.0), self.PRIORS[k] * 50.0)
            self.rates[k] += self.ALPHA * (rate - self.rates[k])
        self.samples += 1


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
        self._time_model = PlanTimeModel()
        self._warm: OrderedDict = OrderedDict()   # mirror of the planner's per-(scene, goal) cache keys
        self._planner_gen = 0                      # bumped whenever the planner object or its options change
        self._planner = self._load_planner(self._cfg)
        scene = self._load_scene(self._cfg['default_scene'])
        self._discs, self._start, self._goal = self._state_from_scene(scene)
        problem = self._limit_problem(self._discs, self._cfg, goal=self._goal, field=True)
        if problem:
            raise ConfigError(f"scene '{scene.name}': {problem}")
        self._field_key = None
        self._field_msg = None
        self._revision = 0
        self._history: OrderedDict[int, SceneRecord] = OrderedDict()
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

    def _warm_key(self, discs, goal, cfg) -> tuple:
        return (conv.discs_array(discs).tobytes(), np.asarray(goal, dtype=float).tobytes(), tuple(cfg['bounds']),
                cfg['grid_size'], cfg['neighbourhood'], cfg['guard'], cfg['robot_radius'], self._planner_gen)

    def _estimate(self, discs, cfg, goal=None, field=False) -> float:
        """Estimated seconds to plan on ``discs`` (warm when the planner holds this scene and goal)."""
        warm = goal is not None and self._warm_key(discs, goal, cfg) in self._warm
        return self._time_model.estimate(cfg['grid_size'], self._graph_size(cfg['grid_size']), cfg['neighbourhood'],
                                         len(discs), refine=cfg['refine'], warm=warm,
                                         field_markers=field_marker_count(cfg) if field else 0)

    def _limit_problem(self, discs, cfg=None, goal=None, field=False) -> str | None:
        """Why planning on ``discs`` with ``cfg`` would go over a limit, or None."""
        cfg = self._cfg if cfg is None else cfg
        n = len(discs)
        if n > cfg['max_obstacles']:
            return f"{n} obstacles, over max_obstacles {cfg['max_obstacles']}"
        est = self._estimate(discs, cfg, goal=goal, field=field)
        if est > cfg['max_planning_time']:
            return (f"estimated planning time {est:.3g} s ({n} obstacles, grid {cfg['grid_size']}, "
                    f"neighbourhood {cfg['neighbourhood']}) is over max_planning_time {cfg['max_planning_time']:g} s")
        return None

    def _commit_revision(self, source: str) -> None:
        """The state changed: a new scene revision (kept in a bounded history)."""
        cfg = self._cfg
        self._revision += 1
        self._history[self._revision] = SceneRecord(
            self._revision, source, conv.discs_array(self._discs), tuple(float(v) for v in self._start),
            tuple(float(v) for v in self._goal), tuple(cfg['bounds']), float(cfg['robot_radius']),
            bool(cfg['guard']), cfg['global_frame'])
        while len(self._history) > REVISION_HISTORY:
            self._history.popitem(last=False)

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
            return _Rejected('INVALID_INPUT', str(e).replace('\n', ' '), start=start, goal=goal)
        except Exception as e:  # noqa: BLE001 - the node keeps serving whatever the planner does
            self.get_logger().error(f'planner failed: {type(e).__name__}: {e}')
            return _Rejected('INVALID_INPUT', f'planner error: {type(e).__name__}: {e}', start=start, goal=goal)
        timings = getattr(result, 'timings', None)
        if isinstance(timings, dict):
            timings['wall'] = (time.perf_counter() - t0) * 1e3     # as the node saw it (diagnostics: time_wall_ms)
        else:
            timings = {}
        if 'field' in timings:      # the plan reached the planner's per-scene cache
            cfg = self._cfg
            self._time_model.observe(timings, cfg['grid_size'], self._graph_size(cfg['grid_size']),
                                     cfg['neighbourhood'], len(discs))
            key = self._warm_key(discs, result.goal, cfg)
            self._warm[key] = True
            self._warm.move_to_end(key)
            while len(self._warm) > max(1, int(getattr(self._planner, 'cache_size', 1))):
                self._warm.popitem(last=False)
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
        result = _Rejected(reason, message, start=start, goal=goal)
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
    @_never_raises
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
                self._report(_Rejected('INVALID_INPUT', str(e), start=np.array([raw.x, raw.y])), 'make_plan')
                path = np.zeros((0, 2))
            else:
                problem = self._limit_problem(self._discs, goal=goal)
                if problem:
                    self.get_logger().warning(f'make_plan refused: {problem}')
                    self._report(_Rejected(LIMIT_EXCEEDED, f'make_plan refused: {problem}', start=start, goal=goal),
                                 'make_plan')
                    path = np.zeros((0, 2))
                else:
                    estimate = self._estimate(self._discs, self._cfg, goal=goal)
                    result = self._plan(self._discs, start, goal, tolerance)
                    self._report(result, 'make_plan', estimate)
                    path = result.path if result.success else np.zeros((0, 2))
        response.plan = conv.path_to_msg(path, frame, self.get_clock().now().to_msg())
        return response

    @_never_raises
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
                self._planner_gen += 1
                self._warm.clear()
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
            return self._history.get(int(revision))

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


def spin_resilient(executor, node) -> None:
    """Spin until shutdown; an exception that escapes the executor is logged and spinning goes on.

    The node's callbacks catch their own errors; this is the second line (e.g. rclpy failing to
    send a response to a client that vanished).
    """
    while rclpy.ok():
        try:
            executor.spin()
            return
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as e:  # noqa: BLE001 - keep serving
            node.get_logger().error(f'executor: {type(e).__name__}: {e}; still spinning')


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
