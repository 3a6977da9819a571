"""Concurrency and misbehaving peers, over real DDS: the node in-process on a MultiThreadedExecutor.

- callback groups: topics and ~/make_plan in separate mutually exclusive groups, parameters in the
  node's default group; one lock makes every answer use one consistent scene revision;
- a scene update that arrives during a plan waits, and the answer names the revision it used;
- a client that vanishes mid-request (destroyed in-process, or SIGKILLed in another process);
- publishers that flood a topic with valid and with garbage messages.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from nav_msgs.srv import GetPlan
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.ros import conversions as conv
from reliability_support import FUZZ_PARAMS, Recorder, call_make_plan, check_verified_path, inflated, path_of
from ros_harness import TIMEOUT, Harness, wait_for
from results import write_results

TRAIN = np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]])


@pytest.fixture
def h(ros):
    harness = Harness(**FUZZ_PARAMS)
    harness.rec = Recorder(harness.node)
    yield harness
    alive = harness.thread.is_alive()
    harness.close()
    assert alive, 'the executor thread died: an exception escaped a callback'


def request(start, goal, tolerance=0.0):
    return GetPlan.Request(start=conv.xy_to_pose_stamped(*start, 'map'), goal=conv.xy_to_pose_stamped(*goal, 'map'),
                           tolerance=float(tolerance))


def slow_planner(node, monkeypatch, delay):
    """Make every plan take ``delay`` s longer, recording the discs each plan saw."""
    seen = []
    original = node.planner.plan

    def plan(scene, *a, **k):
        seen.append(np.array(scene.obstacles))
        time.sleep(delay)
        return original(scene, *a, **k)
    monkeypatch.setattr(node.planner, 'plan', plan)
    return seen


def test_callback_groups_and_executor(h):
    node = h.node
    subs = {s.topic_name: s.callback_group for s in node.subscriptions}
    groups = set(subs.values()) | {s.callback_group for s in node.services}
    assert {type(g) for g in groups} == {MutuallyExclusiveCallbackGroup}
    srv = next(s for s in node.services if s.srv_name.endswith('/make_plan'))
    assert subs['/obstacles'] is subs['/goal_pose'] is subs['/initialpose']
    assert srv.callback_group is not subs['/obstacles'] and srv.callback_group is not node.default_callback_group
    params = [s for s in node.services if 'parameter' in s.srv_name]
    assert params and all(s.callback_group is node.default_callback_group for s in params)


def test_a_scene_update_during_a_plan_never_mixes_scenes(h, monkeypatch):
    seen = slow_planner(h.node, monkeypatch, 0.4)
    rev0 = h.node.revision
    mark = h.rec.mark()
    future = h.make_plan_client.call_async(request((-1.0, -1.0), (1.0, -1.0)))
    wait_for(lambda: len(seen) >= 1, what='the plan to start')
    new = np.array([[0.0, -1.0, 0.25]])                    # right across the straight line of the request
    h.pub_obstacles.publish(conv.discs_to_marker_array(new, 'map', ns='mid'))
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(TIMEOUT)
    wait_for(lambda: h.node.revision == rev0 + 1, what='the obstacle update to be applied')
    diags, _, _ = h.rec.since(mark)
    answer = next(d for d in diags if d['source'] == 'make_plan')
    update = next(d for d in diags if d['source'] == 'obstacles')
    assert answer['scene_revision'] == str(rev0) and update['scene_revision'] == str(rev0 + 1)
    np.testing.assert_array_equal(seen[0], h.node.scene_at(rev0).discs)     # the plan saw only its revision
    np.testing.assert_array_equal(h.node.scene_at(rev0 + 1).discs, new)
    path = path_of(future.result().plan)
    check_verified_path(path, (-1, -1), (1, -1), h.node.scene_at(rev0).discs, (-1.5, 1.5, -1.5, 1.5))
    # and the next request is planned on the new revision
    path, diag = h.make_plan((-1.0, -1.0), (1.0, -1.0))
    assert diag['scene_revision'] == str(rev0 + 1)
    check_verified_path(path, (-1, -1), (1, -1), new, (-1.5, 1.5, -1.5, 1.5))


def test_a_client_that_disappears_mid_request(h, monkeypatch, capfd):
    seen = slow_planner(h.node, monkeypatch, 0.5)
    # (1) an in-process client node destroyed while its request is being planned
    ghost = rclpy.create_node('vanishing_client')
    client = ghost.create_client(GetPlan, '/metric_planner/make_plan')
    assert client.wait_for_service(timeout_sec=TIMEOUT)
    client.call_async(request((-1.0, -1.0), (1.0, 0.5)))
    ex = SingleThreadedExecutor()
    ex.add_node(ghost)
    ex.spin_once(timeout_sec=0.05)
    wait_for(lambda: len(seen) >= 1, what='the ghost request to reach the planner')
    ghost.destroy_node()
    ex.shutdown()
    # (2) a client in another process, SIGKILLed mid-request
    code = ('import rclpy, sys; from nav_msgs.srv import GetPlan; rclpy.init(); n = rclpy.create_node("doomed"); '
            'c = n.create_client(GetPlan, "/metric_planner/make_plan"); c.wait_for_service(timeout_sec=30); '
            'r = GetPlan.Request(); r.start.header.frame_id = r.goal.header.frame_id = "map"; '
            'r.start.pose.position.x = r.start.pose.position.y = -1.0; r.goal.pose.position.x = 1.0; '
            # re-sent every 0.5 s: a request written before the server has matched this new client's
            # request writer can be lost in discovery, and this test is about the client vanishing, not DDS
            'c.call_async(r); n.create_timer(0.5, lambda: c.call_async(r)); print("sent", flush=True); '
            'rclpy.spin(n)')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        assert proc.stdout.readline().strip() == 'sent'
        n = len(seen)
        wait_for(lambda: len(seen) > n, timeout=30, what='the doomed request to reach the planner')
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    monkeypatch.undo()
    time.sleep(1.0)                                         # both answers go to nobody
    path, diag = h.make_plan((-1.0, -1.0), (1.0, 1.0))        # the node keeps serving
    check_verified_path(path, (-1, -1), (1, 1), TRAIN, (-1.5, 1.5, -1.5, 1.5))
    assert h.thread.is_alive()
    err = capfd.readouterr().err
    assert 'Traceback' not in err and 'unexpected' not in err, err[-2000:]


@pytest.mark.figures
def test_flooded_topics(h):
    """2000 valid obstacle updates, 500 garbage ones and 500 goals as fast as possible, while a client plans."""
    node, rec = h.node, h.rec
    rng = np.random.default_rng(7)
    latencies, answers = [], []
    stop = threading.Event()

    def client():
        while not stop.is_set():
            path, diag, latency = call_make_plan(h.make_plan_client, rec, (-1.2, -1.3), (1.3, -1.2))
            latencies.append(latency)
            answers.append((path, diag))
    worker = threading.Thread(target=client, daemon=True)
    worker.start()
    t0 = time.perf_counter()
    last = None
    garbage = MarkerArray(markers=[Marker(ns='g', id=1, type=Marker.CYLINDER, action=Marker.ADD)])
    garbage.markers[0].scale.x = float('nan')
    for i in range(2000):
        discs = np.column_stack([rng.uniform(-0.8, 0.8, 3), rng.uniform(-0.8, 0.8, 3), rng.uniform(0.05, 0.2, 3)])
        last = conv.discs_to_marker_array(discs, 'map', ns='flood')
        h.pub_obstacles.publish(last)
        if i % 4 == 0:
            h.pub_obstacles.publish(garbage)
            last_goal = (1.3, float(rng.uniform(-1.3, 1.3)))
            h.pub_goal.publish(conv.xy_to_pose_stamped(*last_goal, 'map'))
    publish_s = time.perf_counter() - t0
    expected = {('flood', i): tuple(float(v) for v in row) for i, row in enumerate(conv_discs(last))}
    # reliable + KEEP_LAST(10): the newest messages of each topic always arrive, older ones may be superseded
    wait_for(lambda: node.snapshot()['discs'] == expected and node.snapshot()['goal'] == last_goal, timeout=60,
             what='the last flooded obstacles and goal to be applied')
    settle_s = time.perf_counter() - t0
    stop.set()
    worker.join(timeout=TIMEOUT)
    n = -1
    while n != len(rec.diags):                      # until the node has nothing left in its queues
        n = len(rec.diags)
        time.sleep(0.5)
    diags = rec.since((0, 0, 0))[0]
    handled = {s: sum(1 for d in diags if d['source'] == s) for s in ('obstacles', 'goal_pose', 'make_plan')}
    refused = sum(1 for d in diags if d['source'] == 'obstacles' and d['reason'] == 'INVALID_INPUT')
    assert h.thread.is_alive()
    assert len(answers) >= 3 and max(latencies) < 30.0
    for path, diag in answers:
        if diag['success'] == 'true':
            rec_ = node.scene_at(int(diag['scene_revision']))
            check_verified_path(path, (-1.2, -1.3), (1.3, -1.2), rec_.discs, rec_.bounds, what='flood make_plan')
    write_results('flood', {
        'published': {'obstacles_valid': 2000, 'obstacles_garbage': 500, 'goal_pose': 500},
        'publish_seconds': round(publish_s, 2), 'until_last_applied_seconds': round(settle_s, 2),
        'handled_by_node': handled, 'garbage_refused': refused,
        'dropped_by_qos_depth_10': 3000 - handled['obstacles'] - handled['goal_pose'],
        'make_plan_calls_during_flood': len(latencies),
        'make_plan_latency_ms': {'p50': round(1e3 * float(np.percentile(latencies, 50)), 1),
                                 'max': round(1e3 * max(latencies), 1)},
    })


def conv_discs(msg: MarkerArray) -> np.ndarray:
    return np.array([[m.pose.position.x, m.pose.position.y, m.scale.x / 2.0] for m in msg.markers[1:]])


def test_slow_subscriber_does_not_block_the_node(h):
    """A subscriber of plan/diagnostics that never spins: the node still plans and answers."""
    lazy = rclpy.create_node('lazy_subscriber')      # never added to an executor: it never takes a message
    try:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Path as PathMsg
        lazy.create_subscription(PathMsg, 'plan', lambda m: None, 1)
        lazy.create_subscription(DiagnosticArray, 'diagnostics', lambda m: None, 1)
        lazy.create_subscription(MarkerArray, 'metric_field', lambda m: None, 1)
        time.sleep(0.5)
        for i in range(30):
            h.send_goal(1.0, -1.0 + i * 0.05)
        path, diag = h.make_plan((-1.0, -1.0), (1.0, 1.0))
        assert diag['success'] == 'true'
        check_verified_path(path, (-1, -1), (1, 1), inflated(TRAIN, 0.0), (-1.5, 1.5, -1.5, 1.5))
    finally:
        lazy.destroy_node()
