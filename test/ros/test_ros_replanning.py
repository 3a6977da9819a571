"""Temporal consistency in the node (issue 13): its own plans keep their homotopy class (``switch_margin``),
``~/make_plan`` is a plain one-off query that leaves that state alone, the diagnostics say how each plan was
made; and the crossing scenario: a disc crosses the start-goal line at 0.2 m/s while obstacles are published
at 20 Hz, the plans flip side at most once with ``switch_margin`` 0.05 (the naive count is reported beside it)."""
from __future__ import annotations

import time

import numpy as np
import pytest

from metric_planner_ros.core.plan.homotopy import sides
from metric_planner_ros.core.research.crossing import crossing_scenes
from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.ros import conversions as conv
from ros_harness import FAST, Harness, diag_values, wait_for

RATE = 20.0                   # Hz: obstacle messages, one crossing step (0.2 m/s / 20 Hz = 1 cm) each
CROSS_START, CROSS_GOAL = (-1.2, -1.2), (1.2, 1.2)
MOVING_RADIUS = 0.3           # crossing_scenes: the moving disc (the static ones are 0.2 and 0.15)


def own_answers(h, n_plans, n_diags, source):
    """(diagnostics values, path) of the node's answers on ``plan`` since the marks, paired by ``plan_stamp``
    (a diagnostics whose plan has not arrived yet is left out: the two are on different topics)."""
    by_stamp = {p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec: p for p in h.plans[n_plans:]}
    out = []
    for d in map(diag_values, h.diags[n_diags:]):
        if d['source'] == source and int(d['plan_stamp']) in by_stamp:
            out.append((d, conv.path_from_msg(by_stamp[int(d['plan_stamp'])])))
    return out


def test_diagnostics_of_own_plans_and_make_plan_leaves_the_class_alone(harness):
    h, node = harness, harness.node
    plan, d = h.set_obstacles([[0.0, 0.05, 0.3], [0.6, -0.5, 0.15]])
    assert d['success'] == 'true' and d['homotopy'] in ('same', 'kept', 'switched')   # the start-up plan came first
    assert d['field_update'] in ('full', 'incremental') and d['input_seq'] == d['inputs_accepted']
    done, of = (int(v) for v in d['field_tiles'].split('/'))
    assert 0 < done <= of
    assert int(d['plan_stamp']) == plan.header.stamp.sec * 1_000_000_000 + plan.header.stamp.nanosec
    plan2, d2 = h.set_obstacles([[0.0, 0.05, 0.3], [0.62, -0.5, 0.15]])     # one disc moved a little
    assert d2['homotopy'] in ('same', 'kept') and int(d2['input_seq']) == int(d['input_seq']) + 1
    if d2['field_update'] == 'incremental':
        assert int(d2['field_changed_discs']) >= 1 and int(d2['field_tiles'].split('/')[0]) < of
    before = node.snapshot()
    path, q = h.make_plan((-1.0, 1.0), (1.0, -1.0))
    assert len(path) and q['success'] == 'true' and 'homotopy' not in q and 'input_seq' not in q
    assert 'plan_stamp' not in q and q['field_update'] in ('full', 'incremental', 'cached')
    assert node.snapshot() == before                                       # the class state included
    plan3, d3 = h.send_goal(1.0, 0.2)                                       # a new goal: a new class
    assert d3['homotopy'] == 'new'


def test_switch_margin_is_validated_and_a_change_keeps_the_class(harness):
    h = harness
    for bad in (1.0, -0.1, float('nan')):
        res = h.set_params(switch_margin=bad)
        assert not res[0].successful and res[0].reason, bad
        assert h.node.get_parameter('switch_margin').value == 0.05
    n = len(h.diags)
    assert h.set_params(switch_margin=0.2)[0].successful
    wait_for(lambda: any(diag_values(x)['source'] == 'parameters' for x in h.diags[n:]), what='the replan')
    d = next(diag_values(x) for x in h.diags[n:] if diag_values(x)['source'] == 'parameters')
    assert d['success'] == 'true' and d['homotopy'] in ('same', 'kept')
    assert h.set_params(switch_margin=0.0)[0].successful                   # the naive replanner
    plan, d = h.set_obstacles([[0.0, 0.05, 0.3]])
    assert d['homotopy'] == 'naive'


def crossing(switch_margin: float, tmp_path, jitter: float = 0.02):
    """Publish the crossing at 20 Hz to a node (grid 101) and return (flips, plans, homotopy counts)."""
    scenes = [s.obstacles for s in crossing_scenes(rate=RATE, jitter=jitter, seed=0)]
    assert all(abs(s[0, 2] - MOVING_RADIUS) < 1e-12 for s in scenes)
    f = tmp_path / f'crossing_{switch_margin}.yaml'
    f.write_text('name: crossing\nbounds: [-1.5, 1.5, -1.5, 1.5]\n'
                 f'start: {list(CROSS_START)}\ngoal: {list(CROSS_GOAL)}\n'
                 'obstacles:\n' + ''.join(f'  - [{float(x)!r}, {float(y)!r}, {float(r)!r}]\n' for x, y, r in scenes[0]))
    h = Harness(**{**FAST, 'grid_size': 101, 'field_stride': 10, 'default_scene': str(f),
                   'switch_margin': switch_margin})
    try:
        node = h.node
        n_plans, n_diags = len(h.plans), len(h.diags)
        sent = {}
        t0 = time.monotonic()
        for k, discs in enumerate(scenes[1:]):
            stamp = h.probe.get_clock().now()
            sent[stamp.nanoseconds] = discs
            h.pub_obstacles.publish(conv.discs_to_marker_array(discs, 'map', stamp.to_msg(), ns='cross'))
            pause = t0 + (k + 1) / RATE - time.monotonic()
            if pause > 0:
                time.sleep(pause)
        last = max(sent)
        wait_for(lambda: any(int(diag_values(x).get('input_stamp', -1)) == last and diag_values(x)['source'] ==
                             'obstacles' for x in h.diags[n_diags:]), what='the plan of the last message')
        wait_for(lambda: len(own_answers(h, n_plans, n_diags, 'obstacles')) ==
                 sum(diag_values(x)['source'] == 'obstacles' for x in h.diags[n_diags:]), what='every plan')
        answers = own_answers(h, n_plans, n_diags, 'obstacles')
        side_seq, how = [], {}
        for d, path in answers:
            assert d['success'] == 'true' and d['input_seq'] == d['inputs_accepted'], d
            discs = sent[int(d['input_stamp'])]                                   # the message it names ...
            record = node.scene_at(int(d['scene_revision'])).discs                # ... is that revision's scene
            assert sorted(map(tuple, record)) == sorted(map(tuple, discs))
            assert polyline_clearance(path, discs) > 0, d['scene_revision']
            np.testing.assert_allclose(path[[0, -1]], [CROSS_START, CROSS_GOAL])
            side_seq.append(int(sides(path, discs[:1])[0]))
            how[d['homotopy']] = how.get(d['homotopy'], 0) + 1
        revisions = [int(d['scene_revision']) for d, _ in answers]
        assert revisions == sorted(revisions) and len(set(revisions)) == len(revisions)
        assert len(answers) >= 20, f'only {len(answers)} plans of {len(sent)} messages'
        # the disc really crossed: the first plan and the last pass it on opposite sides (so at least one flip)
        assert side_seq[0] != side_seq[-1] and 0 not in side_seq
        flips = sum(a != b for a, b in zip(side_seq, side_seq[1:]))
        return flips, len(answers), len(sent), how
    finally:
        h.close()


def test_crossing_disc_at_20_hz_flips_at_most_once_and_the_naive_count_is_reported(ros, tmp_path, record_property,
                                                                                    capsys):
    flips, plans, sent, how = crossing(0.05, tmp_path)
    naive_flips, naive_plans, _, naive_how = crossing(0.0, tmp_path)
    report = (f'crossing at 20 Hz, {sent} messages, jitter 0.02 m: switch_margin 0.05 -> {flips} flip(s) in '
              f'{plans} plans {how}; naive (switch_margin 0) -> {naive_flips} flip(s) in {naive_plans} plans')
    record_property('crossing', report)
    with capsys.disabled():
        print('\n' + report)
    assert flips <= 1
    assert set(naive_how) == {'naive'} and 'kept' in how
