"""A clean end with messages in flight: the node process on SIGINT / SIGTERM, and rclpy.shutdown in-process.

No error may be logged: no ERROR line, no Traceback, no InvalidHandle (a callback running on a
destroyed handle), and the process exits 0.
"""
from __future__ import annotations

import signal
import subprocess
import threading

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from visualization_msgs.msg import MarkerArray

from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.node import MetricPlannerNode
from ros_harness import FAST, REPO, TIMEOUT, VOLATILE, wait_for
from test_ros_executables import NODE, env

NOISE = ('ERROR', 'Traceback', 'InvalidHandle')


def _big_bytes(n=50_000) -> bytes:
    return serialize_message(conv.discs_to_marker_array(
        np.column_stack([np.linspace(-1.4, 1.4, n), np.zeros(n), np.full(n, 0.01)]), 'map', ns='huge'))


class Output:
    """Collects a process's merged output line by line (so a test can wait for a line)."""

    def __init__(self, proc):
        self.lines: list[str] = []
        self.thread = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self.thread.start()

    def _read(self, stream):
        for line in iter(stream.readline, ''):
            self.lines.append(line)

    def has(self, text: str) -> bool:
        return any(text in line for line in list(self.lines))

    def text(self) -> str:
        self.thread.join(timeout=10)
        return ''.join(self.lines)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_the_node_process_ends_cleanly_with_messages_in_flight(ros, sig):
    proc = subprocess.Popen(NODE + ['--ros-args', '-p', 'grid_size:=41', '-p', 'field_stride:=8'], cwd=REPO,
                            env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = Output(proc)
    sender = rclpy.create_node('shutdown_sender')
    try:
        obstacles = sender.create_publisher(MarkerArray, 'obstacles', VOLATILE)
        goals = sender.create_publisher(PoseStamped, 'goal_pose', VOLATILE)
        wait_for(lambda: obstacles.get_subscription_count() and goals.get_subscription_count(), timeout=60,
                 what='the node to subscribe')
        wait_for(lambda: out.has('plan[start-up] OK'), timeout=60, what='the start-up plan')
        rng = np.random.default_rng(1)
        scenes = [conv.discs_to_marker_array(np.column_stack([rng.uniform(-0.6, 0.6, 4), rng.uniform(-0.6, 0.6, 4),
                                                              np.full(4, 0.1)]), 'map', ns='s') for _ in range(40)]
        obstacles.publish(_big_bytes())                            # refused unread, but it must be taken first
        for i, msg in enumerate(scenes):
            obstacles.publish(msg)
            goals.publish(conv.xy_to_pose_stamped(1.0, -1.0 + 0.05 * i, 'map'))
            if i == 5:       # the big message went first on this publisher: it has been taken
                wait_for(lambda: out.has('plan[obstacles]'), timeout=60, what='the node to be planning the stream')
        proc.send_signal(sig)                                      # while the rest is still arriving
        proc.wait(timeout=30)
    finally:
        sender.destroy_node()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = out.text()
    assert proc.returncode == 0, text[-3000:]
    assert not [line for line in text.splitlines() if any(word in line for word in NOISE)], text[-3000:]
    assert 'refused unread' in text


def test_rclpy_shutdown_during_a_plan_logs_no_error(capfd):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = MetricPlannerNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in FAST.items()])
    sender = rclpy.create_node('shutdown_sender', context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    executor.add_node(sender)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    entered = threading.Event()
    original = node.planner.plan

    def slow(*a, **k):
        entered.set()
        threading.Event().wait(0.5)
        return original(*a, **k)
    node.planner.plan = slow
    goals = sender.create_publisher(PoseStamped, 'goal_pose', VOLATILE)
    wait_for(lambda: goals.get_subscription_count() > 0, what='goal_pose to match')
    goals.publish(conv.xy_to_pose_stamped(1.0, -1.0, 'map'))
    assert entered.wait(TIMEOUT)
    for i in range(10):                                              # more input behind the running plan
        goals.publish(conv.xy_to_pose_stamped(1.0, -0.9 + 0.1 * i, 'map'))
    rclpy.shutdown(context=context)                                  # mid-plan, messages queued
    thread.join(timeout=TIMEOUT)
    node.close()                                                     # what main() does after the spin
    executor.shutdown(timeout_sec=1.0)
    sender.destroy_node()
    assert not thread.is_alive()
    err = capfd.readouterr().err
    assert not [line for line in err.splitlines() if any(word in line for word in NOISE)], err[-3000:]


def test_start_up_objects_are_frozen_out_of_full_collections():
    """run_node freezes what start-up built (shutdown.freeze_startup_objects): a full collection then walks only
    what was made since (in the node: 96 ms -> a few ms per full collection)."""
    import gc
    from metric_planner_ros.ros.shutdown import freeze_startup_objects
    try:
        frozen = freeze_startup_objects()
        assert frozen == gc.get_freeze_count() and frozen > 10_000      # modules, numpy, rclpy, the core...
        young = [[i] for i in range(1000)]                              # made after: still collected as usual
        assert all(gc.is_tracked(x) for x in young[:3]) and len(gc.get_objects()) < frozen
    finally:
        gc.unfreeze()
