"""The metric field written straight as serialized bytes (ros/field_markers.py) against Marker objects built one by
one, field by field, from the same ellipse geometry: every lattice shape, frame and namespace length (the CDR
padding differs with them), stamp and degenerate metric."""
from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from metric_planner_ros.ros import field_markers as fm

STOPS = [(0.0, (0.1, 0.2, 0.9)), (0.35, (0.1, 0.8, 0.9)), (0.7, (0.95, 0.9, 0.1)), (1.0, (0.9, 0.1, 0.1))]


def colour_one(t: float) -> tuple:
    """The colour scale, one sample at a time (as the node drew it before the bytes)."""
    t = min(1.0, max(0.0, t if math.isfinite(t) else 0.5))
    for (t0, c0), (t1, c1) in zip(STOPS, STOPS[1:]):
        if t <= t1:
            u = (t - t0) / (t1 - t0)
            return tuple(a + u * (c - a) for a, c in zip(c0, c1)) + (0.8,)
    return (0.9, 0.1, 0.1, 0.8)


def reference(xs, ys, G, frame, stamp, ns) -> MarkerArray:
    """The field as Marker objects, one ellipse at a time."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    steps = [np.min(np.diff(a)) for a in (xs, ys) if len(a) > 1]
    long_ax, short_ax, yaw, log_det, valid = fm.ellipse_axes(G, float(min(steps)) if steps else 0.1)
    finite = log_det[valid]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
    header = Header(frame_id=frame, stamp=stamp)
    out = MarkerArray(markers=[Marker(header=header, ns=ns, id=0, action=Marker.DELETEALL)])
    k = 0
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            m = Marker(header=header, ns=ns, id=k, type=Marker.CYLINDER, action=Marker.ADD)
            m.pose.position.x, m.pose.position.y = float(x), float(y)
            m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw[j, i] / 2), math.cos(yaw[j, i] / 2)
            m.scale.x, m.scale.y, m.scale.z = float(long_ax[j, i]), float(short_ax[j, i]), fm.FIELD_THICKNESS
            c = colour_one((log_det[j, i] - lo) / (hi - lo) if hi > lo else 0.5) if valid[j, i] else fm.INVALID_COLOUR
            m.color = ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))
            out.markers.append(m)
            k += 1
    return out


def assert_same(got: MarkerArray, want: MarkerArray) -> None:
    assert len(got.markers) == len(want.markers)
    for a, b in zip(got.markers, want.markers):
        assert (a.header.frame_id, a.header.stamp.sec, a.header.stamp.nanosec, a.ns, a.id, a.type, a.action) == \
               (b.header.frame_id, b.header.stamp.sec, b.header.stamp.nanosec, b.ns, b.id, b.type, b.action)
        assert (a.pose.position.x, a.pose.position.y, a.pose.position.z) == \
               (b.pose.position.x, b.pose.position.y, b.pose.position.z)
        for u, v in ((a.pose.orientation, b.pose.orientation), (a.scale, b.scale)):
            np.testing.assert_allclose([getattr(u, f) for f in u.get_fields_and_field_types()],
                                       [getattr(v, f) for f in v.get_fields_and_field_types()], rtol=0, atol=1e-15)
        # float32 colours: numpy's interpolation and the scalar formula may round 1 ulp apart
        np.testing.assert_allclose([a.color.r, a.color.g, a.color.b, a.color.a],
                                   [b.color.r, b.color.g, b.color.b, b.color.a], rtol=0, atol=2e-7)
        assert a.lifetime == b.lifetime and a.frame_locked == b.frame_locked and list(a.points) == []


def random_metrics(rng, ny, nx, bad: float) -> np.ndarray:
    A = rng.normal(size=(ny, nx, 2, 2)) * rng.uniform(0.1, 5.0, size=(ny, nx, 1, 1))
    G = A @ np.swapaxes(A, -1, -2) + 1e-3 * np.eye(2)
    mask = rng.random((ny, nx)) < bad
    G[mask] = np.nan                            # masked samples (e.g. unsafe map cells): grey
    return G


@settings(max_examples=40, deadline=None)
@given(nx=st.integers(1, 9), ny=st.integers(1, 9), frame=st.text('abcmap_/', min_size=0, max_size=11),
       ns=st.text('abcf_', min_size=0, max_size=9), sec=st.integers(0, 2 ** 31 - 1),
       nanosec=st.integers(0, 999_999_999), seed=st.integers(0, 10 ** 6), bad=st.sampled_from([0.0, 0.3, 1.0]))
def test_serialized_field_is_the_marker_array_built_marker_by_marker(nx, ny, frame, ns, sec, nanosec, seed, bad):
    rng = np.random.default_rng(seed)
    xs = np.sort(rng.uniform(-50, 50, nx)) if nx > 1 else np.array([rng.uniform(-5, 5)])
    ys = np.cumsum(rng.uniform(0.05, 2.0, ny)) - 3.0
    G = random_metrics(rng, ny, nx, bad)
    stamp = Time(sec=sec, nanosec=nanosec)
    data = fm.metric_field_serialized(xs, ys, G, frame, stamp, ns)
    want = reference(xs, ys, G, frame, stamp, ns)
    assert_same(deserialize_message(data, MarkerArray), want)
    assert len(data) == len(serialize_message(want))
    assert_same(fm.metric_field_to_marker_array(xs, ys, G, frame, stamp, ns), want)


def test_one_lattice_reused_with_other_values_and_lattices_kept_apart():
    rng = np.random.default_rng(3)
    xs, ys = np.linspace(-1.5, 1.5, 21), np.linspace(-1.5, 1.5, 21)
    for k in range(3):                      # the cached template: each field writes its own values
        G = random_metrics(rng, 21, 21, 0.1)
        stamp = Time(sec=k, nanosec=7 * k)
        assert_same(deserialize_message(fm.metric_field_serialized(xs, ys, G, 'map', stamp), MarkerArray),
                    reference(xs, ys, G, 'map', stamp, 'metric_field'))
    xs2 = xs + 0.5                           # another lattice (a map's), then the first one again
    for x in (xs2, xs):
        G = random_metrics(rng, 21, 21, 0.0)
        assert_same(fm.metric_field_to_marker_array(x, ys, G, 'odom'), reference(x, ys, G, 'odom', Time(),
                                                                                  'metric_field'))


def test_wrong_shape_is_refused():
    with pytest.raises(ValueError, match='shape'):
        fm.metric_field_serialized(np.arange(3.0), np.arange(2.0), np.ones((3, 2, 2, 2)), 'map')


def test_cost_colours_match_the_scale_one_by_one():
    t = np.concatenate([np.linspace(-0.5, 1.5, 401), [0.35, 0.7, np.nan, np.inf, -np.inf]])
    got = fm.cost_colours(t)
    want = np.array([colour_one(float(v) if math.isfinite(v) else (1.0 if v > 0 else 0.0) if not math.isnan(v)
                                else float('nan')) for v in t])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize('frame_len', range(9))
def test_every_padding_phase_of_the_ellipses(frame_len):
    """Frame and namespace lengths move where each ellipse starts modulo 8 (the pose's doubles are 8-aligned): the
    assembled template must match rclpy's own serialization for every combination, also past the probes' size."""
    rng = np.random.default_rng(frame_len)
    xs, ys = np.linspace(-2.0, 3.0, 5), np.linspace(-1.0, 1.0, 3)
    for ns_len in range(9):
        frame, ns = 'f' * frame_len, 'n' * ns_len
        G = random_metrics(rng, 3, 5, 0.2)
        stamp = Time(sec=frame_len, nanosec=ns_len)
        want = reference(xs, ys, G, frame, stamp, ns)
        data = fm.metric_field_serialized(xs, ys, G, frame, stamp, ns)
        assert len(data) == len(serialize_message(want))
        assert_same(deserialize_message(data, MarkerArray), want)


def test_a_large_lattice():
    rng = np.random.default_rng(11)
    xs, ys = np.linspace(-10, 10, 60), np.linspace(0, 7, 35)
    G = random_metrics(rng, 35, 60, 0.05)
    want = reference(xs, ys, G, 'map', Time(sec=1, nanosec=2), 'metric_field')
    data = fm.metric_field_serialized(xs, ys, G, 'map', Time(sec=1, nanosec=2))
    assert len(data) == len(serialize_message(want))
    assert_same(deserialize_message(data, MarkerArray), want)
