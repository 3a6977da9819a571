"""Planning one state and publishing the node's answer: ``diagnostics``, ``plan`` and ``metric_field``.

A mixin of :class:`metric_planner_ros.ros.node.MetricPlannerNode` (it uses the node's planner,
configuration, budget and revisions; on a map, map_planning.MapMixin's preparation). The publishers
are lifecycle publishers: while the node is not active they drop everything, so an answer computed
then is only logged.

Every diagnostics status carries, besides the plan's own values: ``scene_revision``,
``obstacles``, ``time_limit_ms``, ``time_limit_exceeded``, ``estimated_ms`` (when estimated),
``skipped_revisions`` (inputs superseded since the previous plan, see stream.py), ``latency_ms`` (from the
newest input's stamp to the publication) and ``input_stamp`` (that stamp, ns); an answer published on ``plan``
also ``plan_stamp`` (the ``header.stamp`` of that Path, ns: it pairs the two messages); a plan of a stream input also
``input_seq`` (the number of its newest input among the inputs the node accepted) and ``inputs_accepted`` (how
many the node had accepted when the plan started: a plan on the newest state has ``input_seq ==
inputs_accepted``); ``homotopy`` and ``field_update`` (replanning.py).

The node's own plans of stream inputs publish ``diagnostics`` and ``plan`` first and the ``metric_field``
afterwards, once no newer input is pending (``_publish_field_when_idle``): a field superseded before it was
drawn is never built, and building one never delays the plan it belongs to. While inputs stream in, that field
goes out at most every ``FIELD_MIN_PERIOD`` seconds: computing the field and writing its 441 ellipses as
serialized bytes (field_markers.py) costs the worker ~2-3 ms (as Marker objects it was ~20-30 ms, half of a 20 Hz
period, and a message arriving meanwhile waited for it). The newest scene's field is always published: when it is
not yet time, a one-shot ``threading.Timer`` wakes the worker (worker.py) then. Not an rclpy timer: a cancelled rclpy
timer stays in the executor's wait set and makes the MultiThreadedExecutor spin (rcl reports it ready; seen
here as a node that stopped answering ~/make_plan). Other answers (start-up, activation, a parameter change) publish their
field at once. ``snapshot()`` reports the key of the field due (``_field_snapshot``), so a deferred field going
out changes nothing a test compares.
"""
from __future__ import annotations

import threading
import time

import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.core import Scene
from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.limits import LIMIT_EXCEEDED
from metric_planner_ros.ros.safety import Rejected
from metric_planner_ros.ros.stream import stamp_to_ns

FIELD_MIN_PERIOD = 0.25      # seconds between two metric_field messages of the plans of a busy stream


class AnswersMixin:
    """plan -> report (log + diagnostics) -> plan message -> metric field."""

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _base_scene(self, discs) -> Scene:
        """The map and obstacles; start and goal are passed to the planner as overrides."""
        b = self._cfg['bounds']
        centre = [(b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0]
        return Scene(name='ros', bounds=tuple(b), start=np.array(centre), goal=np.array(centre),
                     obstacles=conv.discs_array(discs))

    def _plan(self, discs, start, goal, tolerance: float = 0.0, occupancy=None, consistent: bool = False):
        """Plan on ``discs`` (and on the map ``occupancy``, an OccupancyMap, when given); never raises.

        ``consistent``: the node's own plan (kept in its homotopy class, replanning.py); else a one-off query."""
        t0 = time.perf_counter()
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        try:
            if occupancy is None:
                result = self._plan_scene(self._base_scene(discs), start, goal, float(tolerance), consistent)
            else:
                result = self._plan_on_map(occupancy, discs, start, goal, float(tolerance))
        except ValueError as e:   # includes SceneError; on a map, a lattice over the planner's size limit
            text = str(e).replace('\n', ' ')
            return Rejected(LIMIT_EXCEEDED if 'max_lattice_points' in text else 'INVALID_INPUT', text,
                            start=start, goal=goal)
        except Exception as e:  # noqa: BLE001 - the node keeps serving whatever the planner does
            self.get_logger().error(f'planner failed: {type(e).__name__}: {e}')
            return Rejected('INVALID_INPUT', f'planner error: {type(e).__name__}: {e}', start=start, goal=goal)
        timings = getattr(result, 'timings', None)
        if isinstance(timings, dict):
            timings['wall'] = (time.perf_counter() - t0) * 1e3     # as the node saw it (diagnostics: time_wall_ms)
        else:
            timings = {}
        result.extra_diagnostics = self._replanning_report(result, consistent, occupancy is not None)
        cfg = self._cfg
        if occupancy is None:     # the time model is the grid planner's
            self._budget.observe(timings, conv.discs_array(discs), result.goal, cfg,
                                 self._graph_size(cfg['grid_size']), getattr(self._planner, 'cache_size', 1))
        return result

    def _report(self, result, source: str, estimate: float | None = None, stamp_ns: int | None = None,
                skipped: int = 0, seq: tuple | None = None, plan_stamp=None) -> None:
        """Log the result and publish its diagnostics (latency measured now, just before the plan goes out)."""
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
        now = self.get_clock().now()
        extra = {'scene_revision': self._revision, 'obstacles': len(self._discs),
                 'time_limit_ms': limit_ms, 'time_limit_exceeded': over, 'skipped_revisions': int(skipped),
                 'latency_ms': 0.0 if stamp_ns is None else max(0.0, (now.nanoseconds - stamp_ns) / 1e6)}
        if stamp_ns is not None:
            extra['input_stamp'] = int(stamp_ns)
        if seq is not None:
            extra['input_seq'], extra['inputs_accepted'] = seq
        if plan_stamp is not None:
            extra['plan_stamp'] = stamp_to_ns(plan_stamp)
        if estimate is not None:
            extra['estimated_ms'] = 1e3 * estimate
        extra.update(getattr(result, 'extra_diagnostics', None) or {})
        extra.update(self._map_report())
        self._diag_pub.publish(conv.plan_result_to_diagnostics(result, now.to_msg(), source=source, extra=extra))

    def _plan_msg(self, result):
        path = result.path if result.success else np.zeros((0, 2))
        return conv.path_to_msg(path, self._cfg['global_frame'], self.get_clock().now().to_msg())

    def _answer(self, result, source: str, estimate=None, stamp_ns=None, skipped: int = 0, field: bool = True,
                seq: tuple | None = None):
        """Publish one answer: diagnostics, then the plan (and, with ``field``, the metric field; ``'idle'``: once
        no newer input is pending, see _publish_field_when_idle).

        Not active: nothing at all (not even the log line; a refusal has logged its warning already)."""
        if not self._active:
            return
        msg = self._plan_msg(result)
        self._report(result, source, estimate, stamp_ns, skipped, seq, plan_stamp=msg.header.stamp)
        self._plan_pub.publish(msg)
        if field == 'idle':
            self._field_due = True
            try:
                self._field_due_key = self._field_key_now()
            except Exception:  # noqa: BLE001 - _publish_field reports it
                self._field_due_key = None
        elif field:
            self._field_due = False
            self._publish_field()

    def _publish_field_when_idle(self) -> None:
        """The worker found no pending input: publish the field of the newest committed scene if it is due, or, less
        than FIELD_MIN_PERIOD after the last one, arm the field timer (without an executor: at once)."""
        if not (self._field_due and self._active):
            return
        wait = self._field_sent + FIELD_MIN_PERIOD - time.monotonic()
        if wait > 0 and self.executor is not None:
            timer = self._field_timer
            if timer is None or not timer.is_alive():
                timer = self._field_timer = threading.Timer(wait, self._on_field_timer)
                timer.daemon = True
                timer.start()
            return
        self._field_due = False
        self._publish_field()

    def _on_field_timer(self) -> None:
        """The field timer's thread: wake the worker (it publishes the due field if it is idle then)."""
        try:
            if self.executor is not None and not self._gate.closed:
                self._kick()
        except Exception:  # noqa: BLE001 - ending meanwhile (node destroyed, context shut down): nothing to publish
            pass

    def _field_snapshot(self):
        """The key of the field due, else of the last one built (snapshot(): a deferred field changes nothing)."""
        return self._field_due_key if self._field_due else self._field_key

    def _field_key_now(self) -> tuple:
        """The key of the committed state's field (on a map: of its preparation, which the plan just used)."""
        if self._map is not None:
            return self._map_field_key()
        cfg = self._cfg
        return (conv.discs_array(self._discs).tobytes(), self._goal.tobytes(), tuple(cfg['bounds']), cfg['grid_size'],
                cfg['field_stride'], cfg['global_frame'], self._planner_gen)

    def _publish_field(self) -> None:
        """Publish the metric field for the current obstacles, goal and map (cached per change)."""
        cfg = self._cfg
        stamp = self.get_clock().now().to_msg()
        try:
            key = self._field_key_now()
            if key != self._field_key:
                self._field_key, self._field_msg = key, self._field_message(stamp)
        except Exception as e:  # noqa: BLE001 - a bad field must not take the node down
            self.get_logger().warning(f'metric_field not available: {e}'.replace('\n', ' '))
            msg = MarkerArray(markers=[Marker(ns='metric_field', action=Marker.DELETEALL)])
            msg.markers[0].header.frame_id = cfg['global_frame']
            msg.markers[0].header.stamp = stamp
            self._field_key, self._field_msg = None, msg
        self._field_pub.publish(self._field_msg)
        self._field_sent = time.monotonic()

    def _field_message(self, stamp) -> bytes:
        """The committed scene's metric field, serialized (a MarkerArray; field_markers.py)."""
        if self._map is not None:
            return self._map_field_message(stamp)
        cfg = self._cfg
        scene = self._base_scene(self._discs).with_(goal=self._goal)
        xs, ys = conv.field_lattice(cfg['bounds'], cfg['grid_size'], cfg['field_stride'])
        return conv.metric_field_serialized(xs, ys, self._planner.metric_field(scene, xs, ys), cfg['global_frame'],
                                            stamp)

    def _replan_and_publish(self, source: str, stamp_ns=None, skipped: int = 0) -> None:
        """Plan the committed state and publish the answer."""
        estimate = self._estimate(self._discs, self._cfg, goal=self._goal, field=True, occupancy=self._map)
        result = self._plan(self._discs, self._start, self._goal, occupancy=self._map, consistent=True)
        self._answer(result, source, estimate, stamp_ns, skipped)

    def _reject(self, source: str, reason: str, message: str, start=None, goal=None, stamp_ns=None,
                skipped: int = 0) -> None:
        """Refuse an input: warn, publish a failed plan (only while active), keep the state."""
        self.get_logger().warning(f'{source}: {message}; state unchanged (scene revision {self._revision})')
        self._answer(Rejected(reason, message, start=start, goal=goal), source, stamp_ns=stamp_ns, skipped=skipped,
                     field=False)
