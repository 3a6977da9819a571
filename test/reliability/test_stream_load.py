"""The moving-obstacle stream of issue 13, bounded: 20 discs published at 20 Hz for 5 s (100 messages) plus
``~/make_plan`` at 10 Hz (50 calls), over real DDS against the node (grid 101) on its MultiThreadedExecutor.

Asserted (counts only; the latency and CPU targets are measured by ``python -m bench.stream_load``):
every plan is on the newest input when it started (``input_seq == inputs_accepted``) and never on an older input
than an earlier plan; every plan is clear of the discs of the very message it names, which is the scene of the
revision it names; every ``~/make_plan`` call is answered with a path clear of its revision's discs; nothing
queues up (at most one pending state; plans + superseded inputs = accepted inputs; the last message is planned);
the node is alive and logged no error.
"""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from nav_msgs.srv import GetPlan

from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.ros import conversions as conv
from ros_harness import TIMEOUT, Harness, diag_values, wait_for

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.stream_load import (BOUNDS, GOAL, START, MovingDiscs, check_stream, make_plan_request_points,  # noqa: E402
                               pair_plans)

MESSAGES, RATE, PLAN_RATE, DISCS = 100, 20.0, 10.0, 20
CALLS = 50                     # make_plan calls, paced at PLAN_RATE alongside the messages


@pytest.mark.load
def test_twenty_moving_discs_at_20_hz_with_make_plan_at_10_hz(ros, tmp_path, capfd):
    stream = MovingDiscs(DISCS, seed=1, rate=RATE)
    f = tmp_path / 'stream.yaml'
    f.write_text(f'name: stream\nbounds: {list(BOUNDS)}\nstart: {list(START)}\ngoal: {list(GOAL)}\nobstacles:\n'
                 + ''.join(f'  - [{float(x)!r}, {float(y)!r}, {float(r)!r}]\n' for x, y, r in stream.scene()))
    h = Harness(grid_size=101, field_stride=10, default_scene=str(f))
    try:
        _run(h, stream, capfd)
    finally:
        alive = h.thread.is_alive()
        h.close()
    assert alive, 'the node executor died'


def _run(h, stream, capfd):
    node = h.node
    n_plans, n_diags = len(h.plans), len(h.diags)
    counts0 = node.stream_counts()
    sent: dict[int, np.ndarray] = {}
    calls: list[dict] = []

    def query():
        t0 = time.monotonic()
        for i in range(CALLS):
            start, goal = make_plan_request_points(i)
            call = {'start': start, 'goal': goal, 'resp': None}
            calls.append(call)
            fut = h.make_plan_client.call_async(GetPlan.Request(start=conv.xy_to_pose_stamped(*start, 'map'),
                                                                goal=conv.xy_to_pose_stamped(*goal, 'map')))
            fut.add_done_callback(lambda fu, call=call: call.__setitem__('resp', fu.result()))
            time.sleep(max(0.0, t0 + (i + 1) / PLAN_RATE - time.monotonic()))

    querier = threading.Thread(target=query, daemon=True)
    querier.start()
    t0 = time.monotonic()
    for k in range(MESSAGES):
        discs = stream.step()
        stamp = h.probe.get_clock().now()
        sent[stamp.nanoseconds] = discs
        h.pub_obstacles.publish(conv.discs_to_marker_array(discs, 'map', stamp.to_msg(), ns='load'))
        time.sleep(max(0.0, t0 + (k + 1) / RATE - time.monotonic()))
    last = max(sent)                       # the newest message's stamp (its publication time)
    querier.join(TIMEOUT)

    def own():
        return [diag_values(d) for d in h.diags[n_diags:] if diag_values(d)['source'] == 'obstacles']
    wait_for(lambda: any(int(d['input_stamp']) == last for d in own()), what='the plan of the last message')
    wait_for(lambda: all(c['resp'] is not None for c in calls), what='every make_plan answer')
    wait_for(lambda: not node.stream_counts()['pending'], what='nothing pending')
    wait_for(lambda: len(pair_plans(own(), h.plans[n_plans:])[0]) == len(own()), what='every plan message')
    counts = node.stream_counts()

    diags = own()
    pairs, unpaired = pair_plans(diags, h.plans[n_plans:])
    figs = check_stream(pairs, sent)
    print(f"stream: {len(sent)} messages, {figs['plans']} plans, {figs['skipped_revisions']} superseded, "
          f"latency p50 {np.percentile(figs['latency_ms'], 50):.1f} ms (not asserted), homotopy {figs['homotopy']}, "
          f"{figs['class_changes']} class changes, {len(calls)} make_plan calls")
    # nothing stale, nothing colliding, every plan is the message it names
    assert unpaired == 0 and figs['plans'] == len(diags) > 0
    assert figs['stale'] == 0 and figs['older_than_a_previous_plan'] == 0 and figs['unknown_input'] == 0
    assert figs['colliding'] == 0 and figs['succeeded'] + sum(figs['failed'].values()) == figs['plans']
    assert set(figs['failed']) <= {'NO_VALID_PATH'}, figs['failed']
    for d, _ in pairs:
        record = node.scene_at(int(d['scene_revision']))
        assert sorted(map(tuple, record.discs)) == sorted(map(tuple, sent[int(d['input_stamp'])]))
    revisions = figs['revisions']
    assert revisions == list(range(revisions[0], revisions[0] + len(revisions)))       # one revision per plan
    # nothing queues up: every accepted input was planned or superseded, the last one was planned
    accepted = counts['accepted'] - counts0['accepted']
    assert accepted <= len(sent) and figs['plans'] + figs['skipped_revisions'] == accepted
    assert counts['superseded'] - counts0['superseded'] == figs['skipped_revisions']
    assert int(diags[-1]['input_stamp']) == last and int(diags[-1]['input_seq']) == int(diags[-1]['inputs_accepted'])
    # ... and nothing was left to work off: once the last input was accepted, the node made one plan, on it
    final = int(diags[-1]['inputs_accepted'])
    assert [int(d['inputs_accepted']) == final for d in diags].count(True) == 1
    # the node kept answering make_plan, on the revision each answer names
    mp = {d['start']: d for d in map(diag_values, h.diags[n_diags:]) if d['source'] == 'make_plan'}
    assert len(calls) == CALLS
    for c in calls:
        d = mp[conv.format_xy(c['start'])]
        path = conv.path_from_msg(c['resp'].plan)
        record = node.scene_at(int(d['scene_revision']))
        if len(path):
            assert d['success'] == 'true' and polyline_clearance(path, record.discs) > 0, d
            np.testing.assert_allclose(path[[0, -1]], [c['start'], c['goal']])
        else:
            assert d['reason'] == 'NO_VALID_PATH', d
    err = capfd.readouterr().err
    assert '[ERROR]' not in err and 'Traceback' not in err, err[-3000:]
