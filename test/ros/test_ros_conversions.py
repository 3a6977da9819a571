"""Pure tests of metric_planner_ros.ros.conversions (message classes only, no node)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.core import PlanResult
from metric_planner_ros.ros import conversions as conv

NAN = float('nan')


def marker(ns='o', id_=0, x=0.0, y=0.0, d=0.2, type_=Marker.CYLINDER, action=Marker.ADD, frame='map', sy=None):
    m = Marker(ns=ns, id=id_, type=type_, action=action)
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y = x, y
    m.scale.x, m.scale.y, m.scale.z = d, d if sy is None else sy, 0.1
    return m


def arr(*markers):
    return MarkerArray(markers=list(markers))


# ---------------------------------------------------------------------------------- obstacles
def test_cylinders_and_spheres_become_discs_keyed_by_ns_and_id():
    discs, warnings = conv.apply_marker_array({}, arr(marker(id_=0, x=1, y=2, d=0.5),
                                                     marker(ns='p', id_=0, d=1.0, type_=Marker.SPHERE)), 'map')
    assert discs == {('o', 0): (1.0, 2.0, 0.25), ('p', 0): (0.0, 0.0, 0.5)}
    assert warnings == []
    again, _ = conv.apply_marker_array(discs, arr(marker(id_=0, x=-1, d=0.2)), 'map')   # same key: modified
    assert again[('o', 0)] == (-1.0, 0.0, 0.1) and len(again) == 2


def test_delete_deleteall_and_order_within_one_array():
    start = {('o', 0): (0.0, 0.0, 0.1), ('o', 1): (1.0, 0.0, 0.1), ('x', 0): (2.0, 0.0, 0.1)}
    out, _ = conv.apply_marker_array(start, arr(marker(id_=1, action=Marker.DELETE)), 'map')
    assert set(out) == {('o', 0), ('x', 0)}
    out, _ = conv.apply_marker_array(start, arr(Marker(action=Marker.DELETEALL), marker(id_=5, d=0.4)), 'map')
    assert out == {('o', 5): (0.0, 0.0, 0.2)}
    out, _ = conv.apply_marker_array(start, arr(marker(id_=5, d=0.4), Marker(action=Marker.DELETEALL)), 'map')
    assert out == {}
    assert len(start) == 3, 'the input dict must not be modified'


def test_other_marker_types_are_ignored_with_a_warning():
    base = {('o', 0): (0.0, 0.0, 0.1)}
    out, warnings = conv.apply_marker_array(base, arr(marker(type_=Marker.CUBE, id_=3), marker(type_=Marker.ARROW)),
                                            'map')
    assert out == base
    assert len(warnings) == 2 and 'CUBE' in warnings[0] and 'ARROW' in warnings[1]
    _, warnings = conv.apply_marker_array({}, arr(marker(id_=9, action=Marker.DELETE)), 'map')
    assert 'unknown' in warnings[0]
    out, warnings = conv.apply_marker_array({}, arr(marker(d=0.4, sy=0.2)), 'map')
    assert out[('o', 0)][2] == pytest.approx(0.2) and 'scale.y' in warnings[0]


@pytest.mark.parametrize('bad, text', [
    (arr(), 'empty MarkerArray'),
    (arr(marker(d=0.0)), 'must be > 0'),
    (arr(marker(d=-1.0)), 'must be > 0'),
    (arr(marker(x=NAN)), 'non-finite'),
    (arr(marker(d=float('inf'))), 'non-finite'),
    (arr(marker(frame='odom')), "frame 'odom'"),
    (arr(marker(id_=0), marker(id_=1, d=-0.1)), 'marker[1]'),
    (arr(marker(action=7)), 'unknown action'),
])
def test_bad_marker_arrays_raise_input_error(bad, text):
    with pytest.raises(conv.InputError) as e:
        conv.apply_marker_array({('o', 0): (0.0, 0.0, 0.1)}, bad, 'map')
    assert text in str(e.value)


def test_empty_frame_means_global_frame_and_round_trip():
    out, _ = conv.apply_marker_array({}, arr(marker(frame='')), 'map')
    assert len(out) == 1
    discs = np.array([[0.0, 0.0, 0.3], [0.5, -0.5, 0.1]])
    msg = conv.discs_to_marker_array(discs, 'map', ns='s')
    assert msg.markers[0].action == Marker.DELETEALL and len(msg.markers) == 3
    back, warnings = conv.apply_marker_array({('old', 1): (9.0, 9.0, 1.0)}, msg, 'map')
    assert warnings == []
    np.testing.assert_allclose(conv.discs_array(back), discs)
    assert conv.discs_array({}).shape == (0, 3)


# ---------------------------------------------------------------------------------- poses
def test_pose_conversions_check_frame_and_finiteness():
    ps = conv.xy_to_pose_stamped(0.5, -0.25, 'map', yaw=1.0)
    np.testing.assert_allclose(conv.pose_to_xy(ps, 'map'), [0.5, -0.25])
    assert conv.quaternion_to_yaw(ps.pose.orientation) == pytest.approx(1.0)
    pwc = conv.xy_to_pose_with_covariance(-1.0, 1.0, 'map')
    assert isinstance(pwc, PoseWithCovarianceStamped)
    np.testing.assert_allclose(conv.pose_to_xy(pwc, 'map'), [-1.0, 1.0])
    np.testing.assert_allclose(conv.pose_to_xy(conv.xy_to_pose_stamped(1, 2, ''), 'map'), [1, 2])
    with pytest.raises(conv.InputError, match="frame 'odom'"):
        conv.pose_to_xy(conv.xy_to_pose_stamped(0, 0, 'odom'), 'map')
    for bad in (conv.xy_to_pose_stamped(NAN, 0, 'map'), conv.xy_to_pose_stamped(0, float('-inf'), 'map')):
        with pytest.raises(conv.InputError, match='non-finite'):
            conv.pose_to_xy(bad, 'map')
    q = PoseStamped()
    q.header.frame_id = 'map'
    q.pose.orientation.z = NAN
    with pytest.raises(conv.InputError, match='orientation'):
        conv.pose_to_xy(q, 'map')
    with pytest.raises(conv.InputError):
        conv.pose_to_xy(Marker(), 'map')


# ---------------------------------------------------------------------------------- paths
def test_path_round_trip_and_headings():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]])
    msg = conv.path_to_msg(pts, 'map')
    assert msg.header.frame_id == 'map' and all(p.header.frame_id == 'map' for p in msg.poses)
    np.testing.assert_allclose(conv.path_from_msg(msg), pts)
    yaws = [conv.quaternion_to_yaw(p.pose.orientation) for p in msg.poses]
    np.testing.assert_allclose(yaws, [0.0, math.pi / 2, math.pi / 2, math.pi, math.pi], atol=1e-12)
    empty = conv.path_to_msg(np.zeros((0, 2)), 'map')
    assert empty.poses == [] and conv.path_from_msg(empty).shape == (0, 2)
    one = conv.path_to_msg(np.array([[0.5, -0.5]]), 'odom')
    assert len(one.poses) == 1 and one.poses[0].header.frame_id == 'odom'


def test_path_headings_face_the_next_distinct_waypoint():
    rng = np.random.default_rng(0)
    pts = np.round(rng.uniform(-1, 1, (40, 2)), 1)
    pts[[0, 5, 6, 20]] = pts[[1, 4, 5, 19]]            # repeated waypoints, also the very first one
    pts[-1] = pts[-2]
    ref, yaw = [], 0.0                                  # the definition, one waypoint at a time
    for i in range(len(pts)):
        if i + 1 < len(pts) and np.any(pts[i + 1] != pts[i]):
            yaw = math.atan2(*(pts[i + 1] - pts[i])[::-1])
        ref.append(yaw)
    np.testing.assert_allclose(conv.path_yaws(pts), ref, atol=1e-12)
    msg = conv.path_to_msg(pts, 'map')
    got = [conv.quaternion_to_yaw(p.pose.orientation) for p in msg.poses]
    np.testing.assert_allclose(np.cos(got), np.cos(ref), atol=1e-12)
    np.testing.assert_allclose(np.sin(got), np.sin(ref), atol=1e-12)
    np.testing.assert_allclose(conv.path_from_msg(msg), pts)


# ---------------------------------------------------------------------------------- metric field
def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def test_long_axis_is_the_cheapest_direction():
    theta = 0.7
    R = rot(theta)
    G = R @ np.diag([1.0, 4.0]) @ R.T          # cheap along (cos t, sin t), 2x longer than across
    msg = conv.metric_field_to_marker_array([0.0], [0.0], G[None, None], 'map')
    m = msg.markers[1]
    assert m.scale.x / m.scale.y == pytest.approx(2.0)
    yaw = conv.quaternion_to_yaw(m.pose.orientation)
    assert abs(math.cos(yaw - theta)) == pytest.approx(1.0)


def test_field_markers_layout_and_colour():
    xs, ys = np.linspace(-1, 1, 5), np.linspace(-1, 1, 3)
    G = np.tile(np.eye(2), (3, 5, 1, 1))
    G[0, 0] *= 100.0                            # expensive sample
    msg = conv.metric_field_to_marker_array(xs, ys, G, 'map', ns='f')
    assert msg.markers[0].action == Marker.DELETEALL
    ells = msg.markers[1:]
    assert len(ells) == 15 and len({m.id for m in ells}) == 15
    assert (ells[1].pose.position.x, ells[1].pose.position.y) == (xs[1], ys[0])
    assert ells[5].pose.position.y == ys[1]
    cheap, dear = ells[1].color, ells[0].color
    assert dear.r > cheap.r and cheap.b > dear.b
    assert ells[0].scale.x < ells[1].scale.x    # expensive -> small
    with pytest.raises(ValueError):
        conv.metric_field_to_marker_array(xs, ys, G[:2], 'map')


def test_degenerate_metrics_never_give_zero_or_nan_scales():
    G = np.array([[[[NAN, 0], [0, 1]], [[0, 0], [0, 0]], [[1, 0], [0, -1]]],
                  [[[1e300, 0], [0, 1e-300]], [[1, 2], [0, 1]], [[float('inf'), 0], [0, 1]]]])
    msg = conv.metric_field_to_marker_array([0, 1, 2], [0, 1], G, 'map')
    for m in msg.markers[1:]:
        vals = [m.scale.x, m.scale.y, m.scale.z, m.pose.orientation.z, m.pose.orientation.w,
                m.color.r, m.color.g, m.color.b, m.color.a]
        assert all(math.isfinite(v) for v in vals)
        assert m.scale.x > 0 and m.scale.y > 0 and m.scale.z > 0


spd = st.tuples(st.floats(-6, 6), st.floats(-6, 6), st.floats(0, math.pi))


@settings(max_examples=60, deadline=None)
@given(st.lists(spd, min_size=1, max_size=12))
def test_ellipse_axes_properties(samples):
    Gs = np.array([rot(t) @ np.diag([math.exp(a), math.exp(b)]) @ rot(t).T for a, b, t in samples])
    long_ax, short_ax, yaw, log_det, valid = conv.ellipse_axes(Gs, 0.1)
    assert valid.all()
    assert np.all(np.isfinite(long_ax)) and np.all(short_ax > 0) and np.all(long_ax >= short_ax)
    assert np.all(long_ax <= 0.95 * 0.1 + 1e-12) and np.all(short_ax >= 0.08 * 0.1 - 1e-12)
    for G, y, ld, (a, b, _) in zip(Gs, yaw, log_det, samples):
        v = np.array([math.cos(y), math.sin(y)])
        assert v @ G @ v == pytest.approx(min(math.exp(a), math.exp(b)), rel=1e-6)
        assert ld == pytest.approx(a + b, abs=1e-6)


def test_field_lattice_subsamples_the_planner_grid():
    xs, ys = conv.field_lattice([-1.5, 1.5, -1.0, 1.0], 101, 5)
    assert len(xs) == len(ys) == 21
    assert xs[0] == -1.5 and xs[-1] == 1.5 and ys[-1] == 1.0
    xs, _ = conv.field_lattice([0, 1, 0, 1], 11, 1)
    assert len(xs) == 11


# ---------------------------------------------------------------------------------- diagnostics
def _result(success=True):
    if success:
        return PlanResult(True, True, '', 'ok', np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros(2), np.array([1.0, 0]),
                          cost=1.5, cost_grid=1.6, length=1.0, clearance=0.2,
                          timings={'total': 12.5, 'field': 3.0})
    return PlanResult(False, False, 'GOAL_OCCUPIED', 'goal inside obstacle', np.zeros((0, 2)), np.zeros(2),
                      np.zeros(2), timings={'total': 0.4})


def test_diagnostics_and_summary_from_plan_results():
    ok = conv.plan_result_to_diagnostics(_result(True), source='goal_pose')
    st0 = ok.status[0]
    assert st0.level == st0.OK and st0.hardware_id == 'metric_planner'
    values = {kv.key: kv.value for kv in st0.values}
    assert values['success'] == 'true' and values['cost'] == '1.5' and values['clearance'] == '0.2'
    assert values['time_total_ms'] == '12.5' and values['source'] == 'goal_pose' and values['waypoints'] == '2'
    bad = conv.plan_result_to_diagnostics(_result(False))
    st1 = bad.status[0]
    assert st1.level == st1.WARN and 'GOAL_OCCUPIED' in st1.message
    values = {kv.key: kv.value for kv in st1.values}
    assert values['reason'] == 'GOAL_OCCUPIED' and values['cost'] == 'inf'
    line = conv.plan_summary(_result(True), 'x')
    assert 'OK' in line and 'cost=1.5' in line and 'length=1.000' in line and 'clearance=0.200' in line
    assert '12.5 ms' in line
    assert 'FAILED GOAL_OCCUPIED' in conv.plan_summary(_result(False))
