"""Helpers for the ROS tests: an isolated DDS domain and an in-process node harness.

Isolation: discovery is limited to this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and,
unless the caller chose one, the domain id is derived from the pid (1..101) so concurrent test
runs do not see each other. Subprocesses inherit both through the environment.

rclpy is imported unconditionally: without it these tests must fail, not skip.
"""
from __future__ import annotations

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path as PathMsg  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from metric_planner_ros.ros import conversions as conv  # noqa: E402
from metric_planner_ros.ros.interfaces import MAP_QOS, SERVICE_QOS  # noqa: E402
from metric_planner_ros.ros.node import MetricPlannerNode  # noqa: E402
from metric_planner_ros.ros.safety import spin_resilient  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 20.0
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
VOLATILE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# A small grid keeps every plan in the tens of milliseconds.
FAST = {'grid_size': 41, 'field_stride': 4}


def wait_for(pred, timeout=TIMEOUT, what='condition', interval=0.01):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(interval)


def diag_values(arr: DiagnosticArray) -> dict:
    return {kv.key: kv.value for kv in arr.status[0].values}


def late_join(topics: dict, timeout=TIMEOUT):
    """A brand-new node subscribing after the fact; returns the first message of each topic."""
    node = rclpy.create_node('late_joiner')
    got = {}
    try:
        for topic, msg_type in topics.items():
            node.create_subscription(msg_type, topic, lambda m, t=topic: got.setdefault(t, m), LATCHED)
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        while len(got) < len(topics) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
    finally:
        node.destroy_node()
    assert set(got) == set(topics), f'late joiner received only {sorted(got)}'
    return got


class Harness:
    """The planner node and a probe node, spun by one MultiThreadedExecutor in a thread."""

    def __init__(self, namespace: str = '', context=None, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = MetricPlannerNode(parameter_overrides=overrides, namespace=namespace, context=context)
        self.probe = rclpy.create_node('metric_planner_probe', namespace=namespace, context=context)
        self.plans: list[PathMsg] = []
        self.diags: list[DiagnosticArray] = []
        self.fields: list[MarkerArray] = []
        p = self.probe
        self.pub_obstacles = p.create_publisher(MarkerArray, 'obstacles', VOLATILE)
        self.pub_goal = p.create_publisher(PoseStamped, 'goal_pose', VOLATILE)
        self.pub_start = p.create_publisher(PoseWithCovarianceStamped, 'initialpose', VOLATILE)
        self.pub_map = p.create_publisher(OccupancyGrid, 'map', MAP_QOS)        # as map_server: latched
        qos_hist = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        p.create_subscription(PathMsg, 'plan', self.plans.append, qos_hist)
        p.create_subscription(MarkerArray, 'metric_field', self.fields.append, qos_hist)
        p.create_subscription(DiagnosticArray, 'diagnostics', self.diags.append, 100)
        fqn = self.node.get_fully_qualified_name()         # /metric_planner, or /ns/metric_planner
        self.make_plan_client = p.create_client(GetPlan, f'{fqn}/make_plan', qos_profile=SERVICE_QOS)
        self.set_params_client = p.create_client(SetParameters, f'{fqn}/set_parameters')
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        # spun as the node's executable spins it (ros/safety.spin_resilient)
        self.thread = threading.Thread(target=spin_resilient, args=(self.executor, self.node), daemon=True)
        self.thread.start()
        for pub in (self.pub_obstacles, self.pub_goal, self.pub_start):
            wait_for(lambda: pub.get_subscription_count() > 0, what=f'{pub.topic_name} to match')
        wait_for(lambda: self.make_plan_client.service_is_ready(), what='make_plan service')
        wait_for(lambda: self.set_params_client.service_is_ready(), what='set_parameters service')
        wait_for(lambda: len(self.plans) >= 1, what='the start-up plan')
        wait_for(lambda: len(self.fields) >= 1, what='the start-up metric field')

    # ------------------------------------------------------------------ inputs
    def _send(self, pub, msg, timeout=TIMEOUT):
        """Publish and wait for the plan the node publishes in answer (one per message)."""
        n_plan, n_diag = len(self.plans), len(self.diags)
        pub.publish(msg)
        wait_for(lambda: len(self.plans) > n_plan and len(self.diags) > n_diag, timeout=timeout,
                 what=f'a plan after {pub.topic_name}')
        time.sleep(0.05)   # nothing else should follow; make sure of it
        assert len(self.plans) == n_plan + 1, 'one input must produce exactly one plan'
        return self.plans[-1], diag_values(self.diags[-1])

    def send_obstacles(self, msg: MarkerArray):
        return self._send(self.pub_obstacles, msg)

    def set_obstacles(self, discs, frame='map'):
        return self.send_obstacles(conv.discs_to_marker_array(np.asarray(discs, float), frame, ns='test'))

    def send_map(self, occupancy_map, frame='map', timeout=4 * TIMEOUT):
        """Publish an OccupancyMap on ``map`` (latched); the first plan on a map may also prepare it."""
        return self._send(self.pub_map, conv.map_to_occupancy_grid(occupancy_map, frame), timeout)

    def send_goal(self, x, y, frame='map'):
        return self._send(self.pub_goal, conv.xy_to_pose_stamped(x, y, frame))

    def send_start(self, x, y, frame='map'):
        return self._send(self.pub_start, conv.xy_to_pose_with_covariance(x, y, frame))

    # ------------------------------------------------------------------ services
    def _call(self, client, request):
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        assert done.wait(TIMEOUT), f'no answer from {client.srv_name}'
        return future.result()

    def make_plan(self, start, goal, tolerance=0.0, frame='map'):
        """Call ~/make_plan; returns (path (N, 2), diagnostics values of that plan)."""
        return self.call_make_plan(GetPlan.Request(start=conv.xy_to_pose_stamped(*start, frame),
                                                   goal=conv.xy_to_pose_stamped(*goal, frame),
                                                   tolerance=float(tolerance)))

    def call_make_plan(self, req: GetPlan.Request):
        n_diag = len(self.diags)
        resp = self._call(self.make_plan_client, req)
        wait_for(lambda: len(self.diags) > n_diag, what='make_plan diagnostics')
        values = diag_values(self.diags[-1])
        assert values['source'] == 'make_plan'
        assert resp.plan.header.frame_id == self.node.get_parameter('global_frame').value
        return conv.path_from_msg(resp.plan), values

    def set_params(self, **params):
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        return self._call(self.set_params_client, req).results

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.probe.destroy_node()
        self.node.destroy_node()


def executable(name: str, module: str) -> list[str]:
    """The installed console script of this interpreter's environment, else ``python -m module``."""
    for script in (Path(sys.executable).parent / name, Path(sys.prefix) / 'lib' / 'metric_planner_ros' / name):
        if script.is_file() and os.access(script, os.X_OK):
            return [str(script)]
    return [sys.executable, '-m', module]
