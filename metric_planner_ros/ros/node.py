"""The ``metric_planner`` ROS 2 node: a managed (lifecycle) node.

It only wires topics, the ``~/make_plan`` service and parameters to the core
(:class:`metric_planner_ros.core.MetricPlanner`); message handling lives in
:mod:`metric_planner_ros.ros.conversions`, the lifecycle frame in :mod:`.lifecycle`, the input
stream in :mod:`.stream`, planning and publishing an answer in :mod:`.answers`, the map in :mod:`.map_planning`.

State: the obstacle discs (keyed by marker (ns, id)), the start, the goal and the map (a
nav_msgs/OccupancyGrid from ``map``; without one the ``bounds`` parameter is the map). Inputs are a stream,
latest wins: an input callback validates its message and stores the resulting state as the one
pending state; the planning worker (a thread of its own, worker.py, woken by that callback) commits the
newest pending state as a scene revision, plans it and publishes ``plan``, ``metric_field`` (both
latched) and ``diagnostics``. A message that cannot be used (wrong frame, non-finite numbers,
radius <= 0, an empty MarkerArray, a start or goal outside the map, over a limit, a MarkerArray or
map whose serialized size is over the limit: refused unread, a map with bad cells, resolution or
origin) is refused at once: a warning, a failed (empty) plan, and the state stays as it was. A start
or goal inside an obstacle (or a blocked or unknown map cell) is a valid state of the world and is
kept; its plan fails with START_OCCUPIED / GOAL_OCCUPIED (START_IN_UNKNOWN, ...) until something changes.

Limits (docs/RELIABILITY.md): ``max_obstacles``, ``max_grid_cells``, ``max_field_markers`` and
``max_planning_time`` bound the work one input can cause (LIMIT_EXCEEDED). Every committed change
of the state (obstacles, start, goal, parameters) increments the *scene revision*; every answer
names, in its log line and ``diagnostics`` (``scene_revision``), the revision it was planned on.
"""
from __future__ import annotations

import math
import sys
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import MarkerArray

from metric_planner_ros.core.plan.lattice import graph_side
from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.answers import AnswersMixin
from metric_planner_ros.ros.interfaces import (INPUT_QOS, LATCHED_QOS, drop_event_handlers,
                                               no_publisher_events, no_subscription_events)
from metric_planner_ros.ros.lifecycle import ManagedNode
from metric_planner_ros.ros.map_planning import MapMixin
from metric_planner_ros.ros.limits import (LIMIT_EXCEEDED, MARKER_ARRAY_OVERHEAD, MARKER_BYTES, MARKERS_PER_OBSTACLE,
                                           PlanBudget, marker_array_limits)
from metric_planner_ros.ros.params import (PARAMETERS, PLANNER_OPTIONS, ConfigError, declare_all, field_marker_count,
                                           validate_config)
from metric_planner_ros.ros.reconfigure import ReconfigureMixin
from metric_planner_ros.ros.replanning import ReplanningMixin
from metric_planner_ros.ros.revisions import RevisionLog, SceneRecord
from metric_planner_ros.ros.safety import Rejected, never_raises
from metric_planner_ros.ros.shutdown import DRAIN_TIMEOUT, run_node
from metric_planner_ros.ros.stream import Inbox, InputState, input_stamp_ns, inside_map, map_identity
from metric_planner_ros.ros.turns import Turns
from metric_planner_ros.ros.worker import PlanningWorker

NODE_NAME = 'metric_planner'


def graph_size(planner, grid_size: int) -> int:
    """Nodes per side of the planner's search graph for ``grid_size`` (the time estimate's unit)."""
    return graph_side(int(grid_size), getattr(planner, 'search_stride', 1))


class MetricPlannerNode(MapMixin, ReplanningMixin, AnswersMixin, ReconfigureMixin, ManagedNode):
    """ROS 2 front end of the learned-metric planner (lifecycle: see metric_planner_ros.ros.lifecycle)."""

    NODE_NAME = NODE_NAME

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.RLock()             # the planner and the committed state: every plan holds it
        self._turns = Turns(self._lock)            # a waiting ~/make_plan goes before the worker's next plan
        self._param_problems = declare_all(self)   # overrides the descriptors refused: configure fails on them
        self._cfg = self._planner = None
        self._budget = PlanBudget()                # limits, plan-time estimate, mirror of the planner's cache
        self._discs, self._start, self._goal = {}, np.zeros(0), np.zeros(0)
        self._field_key = self._field_msg = None
        self._field_due = False                    # a plan's metric_field waits until no input is pending
        self._field_due_key = None                 # ... the key it will have
        self._field_sent, self._field_timer = -1e9, None    # when the last field went out; its one-shot timer
        self._init_maps()
        self._init_replanning()                    # the homotopy class of the node's own plans
        self._revisions = RevisionLog()            # kept across cleanup: a revision number is never reused
        self._inbox = Inbox()                      # the newest accepted input state (latest wins)
        self._active = False
        self._fresh = False                        # the start-up revision is not planned yet
        self._plan_pub = self._field_pub = self._diag_pub = None
        self._worker = PlanningWorker(self._on_wake)   # started by configure, stopped by cleanup and shutdown
        self._input_group = MutuallyExclusiveCallbackGroup()
        self._service_group = MutuallyExclusiveCallbackGroup()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        drop_event_handlers(self, getattr(self, '_parameter_event_publisher', None))   # rclpy's (interfaces.py)
        try:
            self._autostart()
        except Exception:
            self.destroy_node()
            raise

    # ------------------------------------------------------------------ lifecycle hooks
    def _configure(self) -> None:
        if self._param_problems:
            raise ConfigError('; '.join(self._param_problems.values()))
        cfg = {name: self.get_parameter(name).value for name in PARAMETERS}
        cfg['bounds'] = [float(v) for v in cfg['bounds']]
        validate_config(cfg)
        budget = PlanBudget()
        planner = self._load_planner(cfg)
        scene = self._load_scene(cfg['default_scene'], cfg)
        state = self._state_from_scene(scene)
        problem = budget.problem(conv.discs_array(state.discs), cfg, graph_size(planner, cfg['grid_size']),
                                 state.goal, field_marker_count(cfg))
        if problem:
            raise ConfigError(f"scene '{scene.name}': {problem}")
        with self._lock:
            self._cfg, self._planner, self._budget = cfg, planner, budget
            self._discs, self._start, self._goal = state.discs, state.start, state.goal
            self._field_key = self._field_msg = None
            self._release_maps()                   # a map arrives on the 'map' topic (latched: again after cleanup)
            self._scene_discs = dict(state.discs)
            self._inbox.reset(state)
            self._commit_revision('start-up')
            self._fresh = True
            self._create_interfaces()
        self.get_logger().info(
            f"metric_planner configured: frame '{cfg['global_frame']}', bounds {cfg['bounds']}, "
            f"grid {cfg['grid_size']}, scene '{scene.name}' with {len(state.discs)} obstacle(s); "
            f"planning from {state.start.tolist()} to {state.goal.tolist()}; limits: "
            f"{cfg['max_obstacles']} obstacles, {cfg['max_grid_cells']} grid cells, "
            f"{cfg['max_field_markers']} field markers, {cfg['max_planning_time']:g} s per plan, "
            f"{cfg['max_map_cells']} map cells")

    def _create_interfaces(self) -> None:
        add, pub, sub = self._interface, no_publisher_events, no_subscription_events   # interfaces.py: no QoS events
        self._plan_pub = add(self.create_lifecycle_publisher(PathMsg, 'plan', LATCHED_QOS, event_callbacks=pub()))
        self._field_pub = add(self.create_lifecycle_publisher(MarkerArray, 'metric_field', LATCHED_QOS,
                                                              event_callbacks=pub()))
        self._diag_pub = add(self.create_lifecycle_publisher(DiagnosticArray, 'diagnostics', 10, event_callbacks=pub()))
        # raw: the serialized size is checked before anything is deserialised
        add(self.create_subscription(MarkerArray, 'obstacles', self._on_obstacles_raw, INPUT_QOS,
                                     callback_group=self._input_group, raw=True, event_callbacks=sub()))
        add(self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, INPUT_QOS,
                                     callback_group=self._input_group, event_callbacks=sub()))
        add(self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose, INPUT_QOS,
                                     callback_group=self._input_group, event_callbacks=sub()))
        add(self._create_map_subscription(sub()))  # raw, like obstacles; transient local, as map_server publishes
        add(self.create_service(GetPlan, '~/make_plan', self._on_make_plan, callback_group=self._service_group))
        self._worker.start()

    def _activate(self) -> None:
        with self._lock:
            self._active = True
            pending = self._inbox.take()               # inputs received while inactive: the newest state
            self._replan_request = None                # activation replans anyway
            if pending is None or not self._plan_pending(pending):
                self._replan_and_publish('start-up' if self._fresh else 'activate', stamp_ns=self._now_ns())
            self._fresh = False
        self._kick()

    def _deactivate(self) -> None:
        with self._lock:                               # a plan in progress finishes publishing first
            self._active = False

    def _release(self) -> None:
        if not self._worker.stop(DRAIN_TIMEOUT):     # not under the lock: its plan in progress needs it
            self.get_logger().warning(f'planning worker still running after {DRAIN_TIMEOUT:g} s')
        with self._lock:
            self._active = False
            self._inbox.reset(None)                    # input callbacks in flight see an unconfigured node
            if self._planner is not None:
                self._planner.clear_cache()
            self._planner = None
            self._field_key = self._field_msg = None
            self._release_maps()
            self._reset_replanning()
            self._field_due = False                            # a field timer still running finds nothing due

    # ------------------------------------------------------------------ limits and revisions
    def _graph_size(self, grid_size: int) -> int:
        return graph_size(self._planner, grid_size)

    def _estimate(self, discs, cfg, goal=None, field=False, occupancy=None) -> float | None:
        """Estimated seconds to plan on ``discs`` (warm when the planner holds this scene and goal); None on a map."""
        if occupancy is not None:
            return None
        return self._budget.estimate(conv.discs_array(discs), cfg, self._graph_size(cfg['grid_size']), goal,
                                     field_marker_count(cfg) if field else 0)

    def _limit_problem(self, discs, cfg=None, goal=None, field=False, occupancy=None) -> str | None:
        """Why planning on ``discs`` with ``cfg`` (on the map ``occupancy``) would go over a limit, or None."""
        cfg = self._cfg if cfg is None else cfg
        return self._budget.problem(conv.discs_array(discs), cfg, self._graph_size(cfg['grid_size']), goal,
                                    field_marker_count(cfg) if field else 0, timed=occupancy is None)

    @property
    def _revision(self) -> int:
        return self._revisions.current

    @property
    def _planner_gen(self) -> int:
        return self._budget.generation

    def _commit_revision(self, source: str) -> None:
        """The state changed: a new scene revision (kept in a bounded history)."""
        self._revisions.commit(source, conv.discs_array(self._discs), self._start, self._goal, self._cfg, self._map)

    def _commit_state(self, state: InputState, source: str) -> None:
        """Make ``state`` the committed one, as the next scene revision."""
        new_map = state.map is not self._map
        self._discs, self._start, self._goal, self._map = state.discs, state.start, state.goal, state.map
        self._commit_revision(source)
        if new_map:
            self._map_revision = self._revision

    # ------------------------------------------------------------------ the input stream
    def _offer(self, source: str, state: InputState, changes: set, stamp_ns: int):
        """Store an input's state as the newest pending one, or return why it is refused (over a limit).

        Called with the inbox lock held."""
        problem = self._limit_problem(state.discs, goal=state.goal, field=bool(changes & {'discs', 'goal', 'map'}),
                                      occupancy=state.map)
        if problem:
            return LIMIT_EXCEEDED, f'{source} refused: {problem}', state.start, state.goal
        self._inbox.put(state, source, changes, stamp_ns)
        return None

    def _settle(self, source: str, refusal, received_ns: int) -> None:
        """After an input: refuse it at once (a failed plan, state unchanged), or wake the planning worker."""
        if refusal:
            self._reject(source, *refusal, stamp_ns=received_ns)
        else:
            self._kick()

    def _kick(self) -> None:
        """Wake the planning worker (stopped: cleaned up meanwhile, nothing to plan any more); without an executor
        (a node driven by direct calls) plan right here."""
        if self.executor is None:
            self._drain()
        else:
            self._worker.wake()

    @never_raises
    def _on_wake(self) -> None:
        self._drain()

    def _drain(self) -> None:
        """The planning worker: plan the newest pending state until there is none (one at a time)."""
        while not self._gate.closed:
            self._turns.let_requests_go_first()
            with self._lock:
                if not self._active:
                    return                           # kept pending: activation plans it
                request, self._replan_request = self._replan_request, None
                if request is not None:              # a parameter change on a map (see _request_replan)
                    self._replan_and_publish(*request)
                    continue
                pending = self._inbox.take()
                if pending is None:
                    self._publish_field_when_idle()    # latest wins for the field too
                    return
                self._plan_pending(pending)

    def _plan_pending(self, pending) -> bool:
        """Plan a taken state; commit and publish it, or refuse it (state unchanged). True if committed."""
        state, changes = pending.state, pending.changes
        field = bool(changes & {'discs', 'goal', 'map'})
        problem = self._limit_problem(state.discs, goal=state.goal, field=field, occupancy=state.map)
        if problem:                                  # a parameter may have changed
            return self._refuse_pending(pending, LIMIT_EXCEEDED, f'{pending.source} refused: {problem}')
        bounds = state.bounds(self._cfg)             # a start or goal the bounds moved away from (a parameter)
        for which in ('start', 'goal'):
            xy = getattr(state, which)
            if which in changes and not inside_map(xy, bounds):
                return self._refuse_pending(pending, f'{which.upper()}_OUTSIDE_MAP',
                                            f'{which} {xy.tolist()} outside bounds {list(bounds)}')
        estimate = self._estimate(state.discs, self._cfg, goal=state.goal, field=field, occupancy=state.map)
        result = self._plan(state.discs, state.start, state.goal, occupancy=state.map, consistent=True)
        if result.reason in ('INVALID_INPUT', LIMIT_EXCEEDED) and not result.success:
            return self._refuse_pending(pending, result.reason, result.message)
        self._commit_state(state, pending.source)
        self._answer(result, pending.source, estimate, pending.stamp_ns, pending.skipped, field='idle',
                     seq=(pending.seq, pending.accepted))
        return True

    def _refuse_pending(self, pending, reason: str, message: str) -> bool:
        self._inbox.revert(InputState(self._discs, self._start, self._goal, self._map))
        self._reject(pending.source, reason, message, pending.state.start, pending.state.goal,
                     pending.stamp_ns, pending.skipped)
        return False

    # ------------------------------------------------------------------ callbacks
    def _take(self, source: str, received: int, update) -> None:
        """Apply an input to the newest accepted state and store the result, or refuse it (then nothing changes).

        ``update(head, cfg)`` returns (new state, changes, stamp ns), or a refusal (reason, message[, start, goal]);
        it runs under the inbox lock, so a concurrent reset (a new default_scene) cannot slip in between."""
        with self._inbox.lock:
            head = self._inbox.head
            if head is None:                         # unconfigured (or being cleaned up)
                return
            out = update(head, self._cfg)
            refusal = self._offer(source, *out) if isinstance(out[0], InputState) else out
        self._settle(source, refusal, received)

    def _on_raw(self, data: bytes, source: str, msg_type, limits, deserialize, take) -> None:
        """A raw subscription: refuse a message over ``limits(cfg)`` = (bytes, why) unread, or bytes rclpy cannot
        read as a ``msg_type``; else ``take(msg, received)``."""
        received = self._now_ns()
        cfg = self._cfg
        if cfg is None or self._inbox.head is None:
            return
        limit, over = limits(cfg)
        name = msg_type.__name__
        if len(data) > limit:
            self._reject(source, LIMIT_EXCEEDED, f'{name} refused unread: {len(data)} bytes serialized, over {limit} '
                         f'({over})', stamp_ns=received)
            return
        try:
            msg = deserialize(data, msg_type)
        except Exception as e:  # noqa: BLE001 - bytes rclpy cannot read as that type
            self._reject(source, 'INVALID_INPUT', f'{name} not readable: {type(e).__name__}: {e}', stamp_ns=received)
            return
        take(msg, received)

    @staticmethod
    def _marker_bytes(cfg) -> tuple[int, str]:
        markers, limit = marker_array_limits(cfg['max_obstacles'])
        return limit, (f'{MARKER_ARRAY_OVERHEAD} + {MARKER_BYTES} bytes x {markers} markers, '
                       f'{MARKERS_PER_OBSTACLE} x max_obstacles {cfg["max_obstacles"]} + 1')

    @never_raises
    def _on_obstacles_raw(self, data: bytes) -> None:
        """The obstacles subscription (raw): an oversized message is refused unread."""
        self._on_raw(data, 'obstacles', MarkerArray, self._marker_bytes, deserialize_message, self._take_obstacles)

    @never_raises
    def _on_obstacles(self, msg: MarkerArray) -> None:
        self._take_obstacles(msg, self._now_ns())

    def _take_obstacles(self, msg: MarkerArray, received: int) -> None:
        def update(head, cfg):
            limit, _ = marker_array_limits(cfg['max_obstacles'])
            if len(msg.markers) > limit:
                return (LIMIT_EXCEEDED, f'MarkerArray refused: {len(msg.markers)} markers, over {limit} '
                                        f'({MARKERS_PER_OBSTACLE} x max_obstacles {cfg["max_obstacles"]} + 1)')
            try:
                discs, warnings = conv.apply_marker_array(head.discs, msg, cfg['global_frame'])
            except conv.InputError as e:
                return 'INVALID_INPUT', f'MarkerArray rejected: {e}'
            for w in warnings:
                self.get_logger().warning(f'obstacles: {w}')
            self.get_logger().info(f'obstacles: {len(discs)} disc(s) after {len(msg.markers)} marker(s)')
            return head.with_(discs=discs), {'discs'}, input_stamp_ns((m.header.stamp for m in msg.markers), received)
        self._take('obstacles', received, update)

    @never_raises
    def _on_goal(self, msg: PoseStamped) -> None:
        self._on_pose(msg, 'goal_pose', 'goal')

    @never_raises
    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        self._on_pose(msg, 'initialpose', 'start')

    def _on_pose(self, msg, source: str, which: str) -> None:
        """A new goal (``which='goal'``) or start from RViz's tools: store it, or refuse it with a reason."""
        received = self._now_ns()

        def update(head, cfg):
            try:
                xy = conv.pose_to_xy(msg, cfg['global_frame'], source)
            except conv.InputError as e:
                return 'INVALID_INPUT', str(e)
            state, bounds = head.with_(**{which: xy}), head.bounds(cfg)
            if not inside_map(xy, bounds):
                return (f'{which.upper()}_OUTSIDE_MAP', f'{which} {xy.tolist()} outside bounds {list(bounds)}',
                        state.start, state.goal)
            return state, {which}, input_stamp_ns([msg.header.stamp], received)
        self._take(source, received, update)

    @never_raises
    def _on_make_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        # One consistent view: frame, obstacles and planner are read under the lock that every
        # state change takes, so an answer never mixes two scene revisions.
        received = self._now_ns()
        path = np.zeros((0, 2))
        with self._turns.request():
            frame = self._cfg['global_frame'] if self._cfg else ''
            if not self._active:
                self.get_logger().warning(f'make_plan refused: INACTIVE (the node is {self.lifecycle_state}; '
                                          f'activate it through ~/change_state)')
            else:
                path = self._serve(request, frame, received)
        response.plan = conv.path_to_msg(path, frame, self.get_clock().now().to_msg())
        return response

    def _serve(self, request: GetPlan.Request, frame: str, received: int) -> np.ndarray:
        """Plan a make_plan request on the committed state (lock held); the path, empty on failure."""
        try:
            start = conv.pose_to_xy(request.start, frame, 'make_plan start')
            goal = conv.pose_to_xy(request.goal, frame, 'make_plan goal')
            tolerance = float(request.tolerance)
            if not math.isfinite(tolerance) or tolerance < 0.0:
                raise conv.InputError(f'make_plan tolerance must be finite and >= 0, got {tolerance}')
        except conv.InputError as e:
            self.get_logger().warning(f'make_plan: {e}')
            raw = request.start.pose.position
            self._report(Rejected('INVALID_INPUT', str(e), start=np.array([raw.x, raw.y])), 'make_plan',
                         stamp_ns=received)
            return np.zeros((0, 2))
        problem = self._limit_problem(self._discs, goal=goal, occupancy=self._map)
        if problem:
            self.get_logger().warning(f'make_plan refused: {problem}')
            self._report(Rejected(LIMIT_EXCEEDED, f'make_plan refused: {problem}', start=start, goal=goal),
                         'make_plan', stamp_ns=received)
            return np.zeros((0, 2))
        estimate = self._estimate(self._discs, self._cfg, goal=goal, occupancy=self._map)
        result = self._plan(self._discs, start, goal, tolerance, occupancy=self._map)
        self._report(result, 'make_plan', estimate, stamp_ns=received)
        return result.path if result.success else np.zeros((0, 2))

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
        """(discs (N, 3), start, goal) copies of the committed state."""
        with self._lock:
            return conv.discs_array(self._discs), self._start.copy(), self._goal.copy()

    @property
    def occupancy_map(self):
        """The committed map (an OccupancyMap, read-only), or None."""
        with self._lock:
            return self._map

    @property
    def map_preparations(self) -> int:
        """How many times a map was prepared so far (a new start or goal reuses the preparation)."""
        with self._lock:
            return self._preparations

    def stream_counts(self) -> dict:
        """Inputs accepted and superseded so far, and whether a state is pending (not yet planned)."""
        accepted, superseded, pending = self._inbox.snapshot()
        return {'accepted': accepted, 'superseded': superseded, 'pending': pending is not None}

    def snapshot(self) -> dict:
        """Everything a rejected input must leave unchanged, as plain comparable values."""
        with self._lock:
            return {
                'discs': dict(self._discs), 'start': tuple(self._start.tolist()), 'goal': tuple(self._goal.tolist()),
                'revision': self._revision, 'cfg': {k: (tuple(v) if isinstance(v, list) else v)
                                                    for k, v in (self._cfg or {}).items()},
                'parameters': {k: (tuple(v) if isinstance(v, (list, tuple)) else v)
                               for k, v in ((n, self.get_parameter(n).value) for n in PARAMETERS)},
                'planner': (id(self._planner), self._planner_gen,
                            tuple(getattr(self._planner, k, None) for k in PLANNER_OPTIONS)),
                'field_key': self._field_snapshot(),
                'map': map_identity(self._map), 'map_revision': self._map_revision,
                'pending': self._inbox.snapshot()[2], **self._replanning_snapshot(),
            }


def main(args=None) -> int:
    """Entry point of ``metric_planner_node``: spin until Ctrl-C or shutdown, then end cleanly.

    Exits 1 with ``metric_planner: cannot start: <reason>`` when, with autostart, the configuration,
    the scene or the checkpoint cannot be used (the node never starts on a model it could not verify).
    """
    return run_node(MetricPlannerNode, args)


if __name__ == '__main__':
    sys.exit(main())
