"""The 2-D transform tree (core/world/transforms.py): chains against matrix products, staleness, loops, bad links.

The reference is independent of the module: 3 x 3 homogeneous matrices (numpy) multiplied along the chain, and
for the 3-D projection, 4 x 4 matrices built from the quaternions.
"""
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from metric_planner_ros.core.world.transforms import (ChainPose, Transform2D, TransformBuffer, TransformError,
                                                      compose, compose_points, from_3d, invert,
                                                      yaw_from_quaternion)

coord = st.floats(-50.0, 50.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)
link_values = st.tuples(coord, coord, angle)


def matrix(x, y, yaw):
    """The homogeneous matrix of the pose (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def pose_of(m):
    return m[0, 2], m[1, 2], math.atan2(m[1, 0], m[0, 0])


def assert_pose(p: ChainPose, m, tol=1e-9):
    x, y, yaw = pose_of(m)
    scale = 1.0 + abs(x) + abs(y)
    assert abs(p.x - x) <= tol * scale and abs(p.y - y) <= tol * scale
    assert abs(math.remainder(p.yaw - yaw, math.tau)) <= 1e-9
    assert -math.pi < p.yaw <= math.pi


def chain_buffer(values, names, stamp=100.0, static=False):
    buf = TransformBuffer()
    for (x, y, yaw), parent, child in zip(values, names[:-1], names[1:]):
        assert buf.set(Transform2D(parent, child, stamp, x, y, yaw, static))
    return buf


@settings(max_examples=100, deadline=None)
@given(link_values, st.lists(st.tuples(coord, coord), min_size=1, max_size=6))
def test_compose_points_places_each_point_as_the_homogeneous_matrix_does(pose, points):
    got = compose_points(pose, points)
    ref = (matrix(*pose) @ np.column_stack([np.array(points), np.ones(len(points))]).T).T[:, :2]
    assert np.allclose(got, ref, rtol=0, atol=1e-9 * (1 + np.abs(ref).max()))
    assert np.allclose(got[0], compose(pose, (*points[0], 0.0))[:2])


@settings(max_examples=150, deadline=None)
@given(st.lists(link_values, min_size=1, max_size=8))
def test_a_chain_is_the_product_of_its_links_both_ways(values):
    names = [f"f{i}" for i in range(len(values) + 1)]
    buf = chain_buffer(values, names)
    m = np.eye(3)
    for v in values:
        m = m @ matrix(*v)
    p = buf.lookup(names[0], names[-1], now=100.05, tolerance=0.1)
    assert_pose(p, m)
    assert p.frames == tuple(names) and p.stamp == 100.0
    assert_pose(buf.lookup(names[-1], names[0], now=100.05, tolerance=0.1), np.linalg.inv(m))
    i, j = sorted((len(values) // 3, len(values)))              # a sub-chain in the middle
    sub = np.eye(3)
    for v in values[i:j]:
        sub = sub @ matrix(*v)
    assert_pose(buf.lookup(names[i], names[j], now=100.0, tolerance=0.0), sub)


@settings(max_examples=100, deadline=None)
@given(st.lists(link_values, min_size=1, max_size=5), st.lists(link_values, min_size=1, max_size=5),
       st.lists(link_values, min_size=0, max_size=3))
def test_between_two_branches_through_their_common_ancestor(left, right, trunk):
    """root -> t1 -> ... -> common, then common -> a1 -> ... (left) and common -> b1 -> ... (right)."""
    buf = TransformBuffer()
    trunk_names = ["root"] + [f"t{i}" for i in range(len(trunk))]
    for v, parent, child in zip(trunk, trunk_names[:-1], trunk_names[1:]):
        buf.set(Transform2D(parent, child, 5.0, *v, static=True))
    common = trunk_names[-1]
    a = [common] + [f"a{i}" for i in range(len(left))]
    b = [common] + [f"b{i}" for i in range(len(right))]
    for vals, names in ((left, a), (right, b)):
        for v, parent, child in zip(vals, names[:-1], names[1:]):
            buf.set(Transform2D(parent, child, 10.0, *v))
    ma = np.linalg.multi_dot([np.eye(3), np.eye(3)] + [matrix(*v) for v in left])
    mb = np.linalg.multi_dot([np.eye(3), np.eye(3)] + [matrix(*v) for v in right])
    p = buf.lookup(a[-1], b[-1], now=10.0, tolerance=0.1)
    assert_pose(p, np.linalg.inv(ma) @ mb, tol=1e-8)
    assert p.frames == tuple(reversed(a)) + tuple(b[1:])
    mt = np.linalg.multi_dot([np.eye(3), np.eye(3)] + [matrix(*v) for v in trunk])
    assert_pose(buf.lookup("root", b[-1], now=10.0, tolerance=0.1), mt @ mb, tol=1e-8)


def test_the_nav2_chain_map_odom_base_footprint_base_link():
    buf = TransformBuffer()
    buf.set(Transform2D("map", "odom", 10.00, 1.0, 2.0, math.pi / 2))                 # localisation
    buf.set(Transform2D("odom", "base_footprint", 10.02, 3.0, 0.0, math.pi / 2))       # odometry
    buf.set(Transform2D("base_footprint", "base_link", 0.0, 0.0, 0.0, 0.0, static=True))
    p = buf.lookup("map", "base_link", now=10.05, tolerance=0.1)
    assert (p.x, p.y, p.yaw) == pytest.approx((1.0, 5.0, math.pi))
    assert p.frames == ("map", "odom", "base_footprint", "base_link")
    assert p.stamp == 10.00                                                        # the oldest dynamic link


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=6), st.floats(0.01, 0.5), st.data())
def test_a_link_older_than_now_minus_tolerance_is_stale_and_named(ages, tolerance, data):
    names = [f"f{i}" for i in range(len(ages) + 1)]
    now = 1000.0
    buf = TransformBuffer()
    for age, parent, child in zip(ages, names[:-1], names[1:]):
        buf.set(Transform2D(parent, child, now - age, 0.5, 0.0, 0.1))
    stale = [(p, c) for age, p, c in zip(ages, names[:-1], names[1:]) if now - age < now - tolerance]
    if stale:
        with pytest.raises(TransformError) as e:
            buf.lookup(names[0], names[-1], now, tolerance)
        assert e.value.kind == "STALE" and e.value.link in stale
        assert f"{e.value.link[0]!r} -> {e.value.link[1]!r} is stale" in str(e.value)
    else:
        p = buf.lookup(names[0], names[-1], now, tolerance)
        assert p.stamp == pytest.approx(now - max(ages))
    # the same chain, every link static: never stale
    static = TransformBuffer()
    for t in buf.links():
        static.set(Transform2D(t.parent, t.child, 0.0, t.x, t.y, t.yaw, static=True))
    assert static.lookup(names[0], names[-1], now + 1e6, 0.0).stamp is None


def test_stamps_ahead_of_now_are_accepted_and_the_boundary_is_inclusive():
    buf = TransformBuffer()
    buf.set(Transform2D("map", "base_link", 10.5, 1.0, 0.0, 0.0))
    assert buf.lookup("map", "base_link", now=10.0, tolerance=0.1).x == 1.0        # from the future: as Nav2
    assert buf.lookup("map", "base_link", now=10.6, tolerance=0.1).x == 1.0        # exactly tolerance old
    with pytest.raises(TransformError, match="stale"):
        buf.lookup("map", "base_link", now=10.6001, tolerance=0.1)


def test_latest_per_child_and_static_forever():
    buf = TransformBuffer()
    assert buf.set(Transform2D("odom", "base_link", 2.0, 1.0, 0.0, 0.0))
    assert not buf.set(Transform2D("odom", "base_link", 1.0, 9.0, 0.0, 0.0))       # late and older: ignored
    assert buf.lookup("odom", "base_link", 2.0, 0.1).x == 1.0
    assert buf.set(Transform2D("odom", "base_link", 2.0, 2.0, 0.0, 0.0))            # same stamp: replaces
    assert buf.lookup("odom", "base_link", 2.0, 0.1).x == 2.0
    buf.set(Transform2D("base_link", "laser", 0.0, 0.2, 0.0, 0.0, static=True))
    assert buf.lookup("base_link", "laser", 1e9, 0.0).x == 0.2                      # static: forever
    buf.set(Transform2D("base_link", "laser", 0.0, 0.3, 0.0, 0.0, static=True))     # a later static replaces it
    assert buf.lookup("base_link", "laser", 1e9, 0.0).x == 0.3
    buf.set(Transform2D("/map", "/odom", 2.0, 0.0, 5.0, 0.0))                       # a leading '/' as tf2 strips it
    assert buf.lookup("map", "base_link", 2.0, 0.1).y == 5.0
    assert len(buf) == 3


def test_reparenting_a_frame_moves_it():
    buf = TransformBuffer()
    buf.set(Transform2D("a", "x", 1.0, 1.0, 0.0, 0.0))
    buf.set(Transform2D("b", "x", 1.0, 2.0, 0.0, 0.0))                             # x's parent is now b
    assert buf.lookup("b", "x", 1.0, 0.1).x == 2.0
    with pytest.raises(TransformError) as e:
        buf.lookup("a", "x", 1.0, 0.1)
    assert e.value.kind == "UNKNOWN_FRAME"                                          # nothing names a any more
    buf.set(Transform2D("a", "y", 1.0, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError) as e:
        buf.lookup("a", "x", 1.0, 0.1)
    assert e.value.kind == "NOT_CONNECTED"


@pytest.mark.parametrize("links, target, source", [
    ([("a", "b"), ("b", "a")], "a", "b"),
    ([("a", "b"), ("b", "c"), ("c", "a")], "c", "a"),
    ([("root", "x"), ("a", "b"), ("b", "c"), ("c", "a"), ("c", "leaf")], "root", "leaf"),
])
def test_a_tf_loop_is_an_error_not_a_hang(links, target, source):
    buf = TransformBuffer()
    for parent, child in links:
        buf.set(Transform2D(parent, child, 1.0, 1.0, 0.0, 0.0))
    with pytest.raises(TransformError) as e:
        buf.lookup(target, source, 1.0, 0.1)
    assert e.value.kind == "LOOP" and "tf loop" in str(e.value)


def test_a_loop_elsewhere_in_the_buffer_does_not_break_a_good_chain():
    buf = TransformBuffer()
    buf.set(Transform2D("map", "base_link", 1.0, 1.0, 0.0, 0.0))
    buf.set(Transform2D("p", "q", 1.0, 1.0, 0.0, 0.0))
    buf.set(Transform2D("q", "p", 1.0, 1.0, 0.0, 0.0))
    assert buf.lookup("map", "base_link", 1.0, 0.1).x == 1.0


def test_missing_links_name_where_the_chain_breaks():
    buf = TransformBuffer()
    buf.set(Transform2D("odom", "base_footprint", 1.0, 0.0, 0.0, 0.0))
    buf.set(Transform2D("base_footprint", "base_link", 1.0, 0.0, 0.0, 0.0, static=True))
    buf.set(Transform2D("map", "landmark", 1.0, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError) as e:                      # map -> odom missing (no localisation yet)
        buf.lookup("map", "base_link", 1.0, 0.1)
    assert e.value.kind == "NOT_CONNECTED"
    assert "ends at 'odom'" in str(e.value) and "ends at 'map'" in str(e.value)
    with pytest.raises(TransformError) as e:
        buf.lookup("earth", "base_link", 1.0, 0.1)
    assert e.value.kind == "UNKNOWN_FRAME" and "'earth'" in str(e.value)
    with pytest.raises(TransformError) as e:
        TransformBuffer().lookup("map", "base_link", 1.0, 0.1)
    assert e.value.kind == "UNKNOWN_FRAME"
    assert buf.lookup("base_link", "base_link", 1.0, 0.1).frames == ("base_link",)     # identity


@pytest.mark.parametrize("bad", [
    dict(x=math.nan), dict(y=math.inf), dict(yaw=-math.inf), dict(stamp=math.nan),
])
def test_non_finite_links_are_refused_and_the_buffer_is_unchanged(bad):
    buf = TransformBuffer()
    buf.set(Transform2D("map", "base_link", 1.0, 1.0, 2.0, 0.5))
    before = buf.links()
    values = dict(parent="map", child="base_link", stamp=2.0, x=0.0, y=0.0, yaw=0.0)
    with pytest.raises(TransformError) as e:
        buf.set(Transform2D(**{**values, **bad}))
    assert e.value.kind == "NON_FINITE" and e.value.link == ("map", "base_link")
    assert buf.links() == before


@pytest.mark.parametrize("parent, child", [("", "a"), ("a", ""), ("a", "a"), ("/a", "a"), (None, "a")])
def test_invalid_links_are_refused(parent, child):
    buf = TransformBuffer()
    with pytest.raises(TransformError) as e:
        buf.set(Transform2D(parent, child, 1.0, 0.0, 0.0, 0.0))
    assert e.value.kind == "INVALID"
    assert len(buf) == 0


@pytest.mark.parametrize("now, tolerance", [(math.nan, 0.1), (1.0, -0.1), (1.0, math.inf), ("x", 0.1)])
def test_bad_now_or_tolerance_is_invalid(now, tolerance):
    buf = TransformBuffer()
    buf.set(Transform2D("map", "base_link", 1.0, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError) as e:
        buf.lookup("map", "base_link", now, tolerance)
    assert e.value.kind == "INVALID"


def test_huge_translations_that_overflow_are_an_error():
    buf = TransformBuffer()
    buf.set(Transform2D("a", "b", 1.0, 1e308, 0.0, 0.0))
    buf.set(Transform2D("b", "c", 1.0, 1e308, 0.0, 0.0))
    with pytest.raises(TransformError) as e:
        buf.lookup("a", "c", 1.0, 0.1)
    assert e.value.kind == "NON_FINITE"


def test_the_number_of_frames_is_bounded():
    buf = TransformBuffer(max_frames=3)
    for i in range(3):
        buf.set(Transform2D("root", f"c{i}", 1.0, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError, match="3 frames"):
        buf.set(Transform2D("root", "c3", 1.0, 0.0, 0.0, 0.0))
    assert buf.set(Transform2D("root", "c0", 2.0, 1.0, 0.0, 0.0))                   # an existing frame: fine


@settings(max_examples=200, deadline=None)
@given(link_values, link_values)
def test_compose_and_invert_are_the_matrix_ones(a, b):
    assert_pose(ChainPose("", "", *compose(a, b), None, ()), matrix(*a) @ matrix(*b))
    assert_pose(ChainPose("", "", *invert(a), None, ()), np.linalg.inv(matrix(*a)))


def quaternion(roll, pitch, yaw):
    """(x, y, z, w) of the rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def rotation(qx, qy, qz, qw):
    return np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                     [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                     [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.4, 1.4), st.floats(-1.4, 1.4), angle, st.floats(0.1, 10.0))
def test_the_yaw_of_a_quaternion_is_the_heading_of_its_x_axis(roll, pitch, yaw, scale):
    q = quaternion(roll, pitch, yaw)
    r = rotation(*q)
    heading = math.atan2(r[1, 0], r[0, 0])                       # the rotated x axis, projected onto the plane
    got = yaw_from_quaternion(*(scale * c for c in q))           # not unit length: normalised
    assert abs(math.remainder(got - heading, math.tau)) < 1e-9
    if roll == 0 and pitch == 0:
        assert abs(math.remainder(got - yaw, math.tau)) < 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(coord, coord, st.floats(-5, 5), angle), min_size=1, max_size=5))
def test_level_3d_links_project_to_the_3d_product(links):
    """Rotations about z only (a ground robot's frames): the 2-D chain is the projection of the 3-D product."""
    names = [f"f{i}" for i in range(len(links) + 1)]
    buf = TransformBuffer()
    m = np.eye(4)
    for (x, y, z, yaw), parent, child in zip(links, names[:-1], names[1:]):
        q = quaternion(0.0, 0.0, yaw)
        buf.set(from_3d(parent, child, 1.0, x, y, z, *q))
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = rotation(*q), (x, y, z)
        m = m @ t
    p = buf.lookup(names[0], names[-1], 1.0, 0.1)
    assert_pose(p, np.array([[m[0, 0], m[0, 1], m[0, 3]], [m[1, 0], m[1, 1], m[1, 3]], [0, 0, 1]]), tol=1e-8)


def test_bad_quaternions():
    with pytest.raises(TransformError) as e:
        from_3d("map", "base_link", 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert e.value.kind == "INVALID" and e.value.link == ("map", "base_link") and "'map'" in str(e.value)
    with pytest.raises(TransformError) as e:
        from_3d("map", "base_link", 1.0, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 1.0)
    assert e.value.kind == "NON_FINITE"
