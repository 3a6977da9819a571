"""Planning on a map: the ``map`` subscription (nav_msgs/OccupancyGrid) and the node's prepared map.

A mixin of :class:`metric_planner_ros.ros.node.MetricPlannerNode`. The map is one more input of the
stream (latest wins, ``stream.py``): the callback only checks the serialized size (the subscription is
raw: a map over ``1024 + max_map_cells`` bytes is refused unread), converts the message
(``conversions.occupancy_grid_to_map``: frame, data length, values, resolution, origin, size; a bad map
is refused with a reason naming the field) and stores the new state. The planning worker commits it.

With a map, the bounds are the map's and every plan (``plan``, ``~/make_plan``) runs on the core's
``MetricPlanner.prepare_map`` / ``plan_map``; the MarkerArray discs are obstacles on top of the map
(``extra_discs``). The preparation (disc cover, guard, obstacle field, graph) runs in the planning
worker, never in an input callback, and is kept while the map, the discs, ``robot_radius``,
``allow_unknown``, ``resolution`` and the planner are unchanged: a new start or goal reuses it. One
preparation is held at a time (the old one is released before the next is built: two of a large map do not coexist). The
first map replaces the discs of the start-up scene (``default_scene``: a stand-in world without a map)
that are still as loaded.
"""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from metric_planner_ros.core import Scene
from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.limits import MAP_MESSAGE_OVERHEAD, map_message_limit
from metric_planner_ros.ros.safety import never_raises
from metric_planner_ros.ros.stream import input_stamp_ns

# as map_server publishes it: late joiners get the map
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def field_stride(mx: int, my: int, stride: int, max_markers: int) -> int:
    """The smallest stride >= ``stride`` that samples an mx x my lattice with at most ``max_markers`` points."""
    s = max(1, int(stride))
    while -(-mx // s) * -(-my // s) > max_markers:
        s += 1
    return s


def describe_map(m) -> str:
    """One line about a map: size, resolution, origin, blocked and unknown cells."""
    return (f'{m.width} x {m.height} cells at {m.resolution:g} m, origin ({m.origin[0]:g}, {m.origin[1]:g}), '
            f'bounds {[round(v, 6) for v in m.bounds]}, {int(m.blocked.sum())} blocked '
            f'({int((m.occupancy < 0).sum())} unknown)')


class MapMixin:
    """The map input, its preparation (cached), plans and the metric field on it, its diagnostics."""

    def _init_maps(self) -> None:
        self._map = None                   # the committed OccupancyMap; None: the 'bounds' parameter is the map
        self._map_revision = 0             # the scene revision that committed it
        self._prep_key = self._prep = None
        self._preparations = 0             # preparations made so far (a new goal must not add one)
        self._replan_request = None        # (source, stamp_ns, skipped): a parameter change the worker replans
        self._scene_discs = {}             # the discs of default_scene, as loaded

    def _create_map_subscription(self, event_callbacks=None):
        return self.create_subscription(OccupancyGrid, 'map', self._on_map_raw, MAP_QOS,
                                        callback_group=self._input_group, raw=True, event_callbacks=event_callbacks)

    # ------------------------------------------------------------------ the input
    @never_raises
    def _on_map_raw(self, data: bytes) -> None:
        """The map subscription (raw): a message over 1024 + max_map_cells bytes is refused unread."""
        self._on_raw(data, 'map', OccupancyGrid, self._map_bytes, deserialize_message, self._take_map)

    @staticmethod
    def _map_bytes(cfg) -> tuple[int, str]:
        return map_message_limit(cfg['max_map_cells']), f'{MAP_MESSAGE_OVERHEAD} + max_map_cells {cfg["max_map_cells"]}'

    @never_raises
    def _on_map(self, msg: OccupancyGrid) -> None:
        self._take_map(msg, self._now_ns())

    def _take_map(self, msg: OccupancyGrid, received: int) -> None:
        def convert(cfg):
            """(map, its description) or a refusal (reason, message): the costly part (~35 ms for 2000 x 2000)."""
            try:
                m = conv.occupancy_grid_to_map(msg, cfg['global_frame'], cfg['max_map_cells'])
            except conv.InputError as e:
                return e.reason, f'map rejected: {e}'
            return m, describe_map(m)

        seen = self._cfg
        converted = None if seen is None else convert(seen)    # outside the inbox lock: the worker takes it

        def update(head, cfg):
            out = converted if cfg is seen else convert(cfg)    # a parameter changed meanwhile: convert again
            if isinstance(out[0], str):
                return out
            m, description = out
            self.get_logger().info(f'map: {description}')
            discs = head.discs       # the first map replaces the start-up scene's discs (not those of 'obstacles')
            if head.map is None:
                discs = {k: v for k, v in discs.items() if self._scene_discs.get(k) != v}
            changes = {'map'} | ({'discs'} if discs != head.discs else set())
            return head.with_(map=m, discs=discs), changes, input_stamp_ns([msg.header.stamp], received)
        self._take('map', received, update)

    # ------------------------------------------------------------------ preparation and plans
    def _prepared_map(self, m, discs):
        """The PreparedMap of map ``m`` with ``discs`` on top: the held one while nothing it depends on changed."""
        extra = conv.discs_array(discs)
        allow = bool(self._cfg['allow_unknown'])
        resolution = float(self._cfg['resolution']) or None        # 0: the map's own
        key = (extra.tobytes(), allow, float(self._cfg['robot_radius']), resolution, self._planner_gen)
        if self._prep is not None and self._prep_key[0] is m and self._prep_key[1:] == key:
            return self._prep
        self._prep_key = self._prep = None            # released before the next one is built
        effective = m if m.allow_unknown == allow else m.with_(allow_unknown=allow)
        prep = self._planner.prepare_map(effective, robot_radius=self._cfg['robot_radius'], extra_discs=extra,
                                         resolution=resolution)
        self._prep_key, self._prep = (m, *key), prep
        self._preparations += 1
        self.get_logger().info(f'map prepared in {prep.timings.get("total", 0.0):.0f} ms: {len(prep.discs)} discs '
                               f'({len(prep.extra)} from obstacles), graph {prep.lattice.nx} x {prep.lattice.ny}')
        return prep

    def _plan_on_map(self, m, discs, start, goal, tolerance: float):
        return self._planner.plan_map(self._prepared_map(m, discs), start, goal, goal_tolerance=tolerance)

    def _request_replan(self, source: str, stamp_ns: int, skipped: int = 0) -> None:
        """Replan the committed state: on a map in the worker (it may have to prepare the map), else at once."""
        if self._map is None:
            self._replan_and_publish(source, stamp_ns=stamp_ns, skipped=skipped)
            return
        self._replan_request = (source, stamp_ns, skipped)
        self._kick()

    # ------------------------------------------------------------------ metric field and diagnostics
    def _map_field_stride(self, prep) -> int:
        return field_stride(prep.lattice.mx, prep.lattice.my, self._cfg['field_stride'], self._cfg['max_field_markers'])

    def _map_field_key(self) -> tuple:
        prep = self._prepared_map(self._map, self._discs)
        goal = b'' if prep.g else self._goal.tobytes()     # a reusable field does not depend on the goal
        return ('map', self._preparations, goal, self._map_field_stride(prep), self._cfg['global_frame'])

    def _map_field_message(self, stamp):
        """The field of the prepared lattice, every effective-stride-th point; grey where the guard keeps out.

        A goal-free model's prepared field is the obstacles' (the goal's windowed term is not drawn);
        another model's field is evaluated at those points for the current goal."""
        prep = self._prepared_map(self._map, self._discs)
        lat, m, s = prep.lattice, prep.map, self._map_field_stride(prep)
        xmin, xmax, ymin, ymax = lat.bounds
        xs, ys = np.linspace(xmin, xmax, lat.mx)[::s], np.linspace(ymin, ymax, lat.my)[::s]
        if prep.g:
            gxx, gxy, gyy = (np.asarray(a).reshape(lat.my, lat.mx)[::s, ::s] for a in prep.g)
            G = np.stack([gxx, gxy, gxy, gyy], -1).reshape(len(ys), len(xs), 2, 2)
        else:
            goal = np.clip(self._goal, [xmin, ymin], [xmax, ymax])
            G = self._planner.metric_field(Scene(name='map', bounds=lat.bounds, start=goal, goal=goal,
                                                 obstacles=prep.discs), xs, ys)
        if self._planner.guard:
            j = np.clip(((xs - m.origin[0]) // m.resolution).astype(np.intp), 0, m.width - 1)
            i = np.clip(((ys - m.origin[1]) // m.resolution).astype(np.intp), 0, m.height - 1)
            G[prep.unsafe[np.ix_(i, j)]] = np.nan
        return conv.metric_field_serialized(xs, ys, G, self._cfg['global_frame'], stamp)

    def _map_report(self) -> dict:
        """Diagnostics of the committed map (empty without one)."""
        m = self._map
        if m is None:
            return {}
        out = {'map': f'{m.width}x{m.height}', 'map_cells': m.width * m.height, 'map_resolution': m.resolution,
               'map_bounds': ', '.join(f'{v:.6g}' for v in m.bounds), 'map_revision': self._map_revision,
               'map_preparations': self._preparations, 'allow_unknown': bool(self._cfg['allow_unknown'])}
        prep = self._prep if self._prep_key is not None and self._prep_key[0] is m else None
        if prep is not None:
            out.update(map_discs=len(prep.discs) - len(prep.extra), prepare_ms=float(prep.timings.get('total', 0.0)),
                       graph=f'{prep.lattice.nx}x{prep.lattice.ny}',
                       node_spacing=f'{prep.lattice.hx:.4g}x{prep.lattice.hy:.4g}',
                       field_stride_effective=self._map_field_stride(prep))
        return out

    def _release_maps(self) -> None:
        self._map = self._prep = self._prep_key = self._replan_request = None
