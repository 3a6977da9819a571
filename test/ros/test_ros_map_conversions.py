"""Pure tests of the map conversions (nav_msgs/OccupancyGrid <-> the core's OccupancyMap) and of the map field
stride, without a node."""
from __future__ import annotations

import math

import numpy as np
import pytest
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message, serialize_message

from map_checks import SANDBOX, path_clear_of_cells
from metric_planner_ros.core.world.occupancy import OccupancyMap, load_map
from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.limits import MAP_MESSAGE_OVERHEAD, map_message_limit
from metric_planner_ros.ros.map_planning import field_stride


@pytest.fixture(scope='module')
def sandbox():
    return load_map(SANDBOX)


def small_map(values=None, width=4, height=3, resolution=0.25, origin=(-1.0, 2.0, 0.0)):
    occ = np.zeros((height, width), np.int8) if values is None else np.asarray(values, np.int8).reshape(height, width)
    return OccupancyMap(occ, resolution, origin)


def test_a_map_survives_the_message_both_ways_serialized(sandbox):
    msg = conv.map_to_occupancy_grid(sandbox, 'map')
    assert (msg.info.width, msg.info.height) == (384, 384) and msg.header.frame_id == 'map'
    assert msg.info.origin.orientation.w == 1.0
    back = conv.occupancy_grid_to_map(deserialize_message(serialize_message(msg), OccupancyGrid), 'map', 10 ** 6)
    np.testing.assert_array_equal(back.occupancy, sandbox.occupancy)
    np.testing.assert_array_equal(back.blocked, sandbox.blocked)
    assert back.resolution == 0.05                 # float32 on the wire, the decimal it stands for back
    assert back.origin == sandbox.origin and back.bounds == sandbox.bounds


def test_row_zero_is_at_the_origin_and_data_is_row_major():
    values = np.arange(12).reshape(3, 4) % 3 * 50 - 1      # -1, 49, 99 ...
    m = small_map(values)
    msg = conv.map_to_occupancy_grid(m, 'map')
    assert list(msg.data) == values.ravel().tolist()
    back = conv.occupancy_grid_to_map(msg, 'map', 100)
    assert back.cell_state(-1.0 + 0.1, 2.0 + 0.1) == 'unknown'          # data[0]: the cell at the origin
    assert back.cell_state(-1.0 + 3 * 0.25 + 0.1, 2.0 + 2 * 0.25 + 0.1) == back.cell_state(
        *m.map_to_world(3, 2))                                           # data[11]: row 2, col 3


def test_an_empty_frame_means_the_global_frame_and_another_frame_is_refused():
    msg = conv.map_to_occupancy_grid(small_map(), '')
    assert conv.occupancy_grid_to_map(msg, 'map', 100).frame_id == 'map'
    msg.header.frame_id = 'odom'
    with pytest.raises(conv.InputError, match="frame 'odom'") as e:
        conv.occupancy_grid_to_map(msg, 'map', 100)
    assert e.value.reason == 'INVALID_INPUT'


@pytest.mark.parametrize('field, change, words', [
    ('data', lambda m: setattr(m, 'data', list(m.data)[:-1]), 'data: len(data) = 11'),
    ('data', lambda m: setattr(m.info, 'width', 5), 'data: len(data) = 12, expected width * height = 15'),
    ('data', lambda m: m.data.__setitem__(7, 101), 'data[7] = 101'),
    ('data', lambda m: m.data.__setitem__(0, -2), 'data[0] = -2'),
    ('data', lambda m: m.data.__setitem__(3, -128), 'data[3] = -128'),
    ('info.width', lambda m: setattr(m.info, 'width', 0), 'info.width: width must be an integer > 0'),
    ('info.resolution', lambda m: setattr(m.info, 'resolution', 0.0), 'info.resolution: must be > 0'),
    ('info.resolution', lambda m: setattr(m.info, 'resolution', -0.05), 'info.resolution: must be > 0'),
    ('info.resolution', lambda m: setattr(m.info, 'resolution', math.nan), 'info.resolution: non-finite'),
    ('info.resolution', lambda m: setattr(m.info, 'resolution', math.inf), 'info.resolution: non-finite'),
    ('info.resolution', lambda m: setattr(m.info, 'resolution', 1e38), 'reaches beyond'),
    ('info.origin', lambda m: setattr(m.info.origin.position, 'x', math.nan), 'info.origin: non-finite'),
    ('info.origin', lambda m: setattr(m.info.origin.position, 'y', -math.inf), 'info.origin: non-finite'),
    ('info.origin', lambda m: setattr(m.info.origin.position, 'x', 1e300), 'beyond'),
    ('info.origin', lambda m: setattr(m.info.origin.orientation, 'w', math.nan), 'info.origin: non-finite'),
    ('info.origin', lambda m: m.info.origin.__setattr__('orientation', conv.yaw_to_quaternion(0.5)),
     'rotated maps are not supported'),
])
def test_bad_maps_are_refused_naming_the_field(field, change, words):
    msg = conv.map_to_occupancy_grid(small_map(), 'map')
    change(msg)
    with pytest.raises(conv.InputError) as e:
        conv.occupancy_grid_to_map(msg, 'map', 100)
    assert e.value.reason == 'INVALID_INPUT'
    assert str(e.value).startswith(field) and words in str(e.value), str(e.value)


def test_a_map_over_the_cell_limit_is_a_limit_refusal_even_with_little_data():
    msg = conv.map_to_occupancy_grid(small_map(), 'map')
    with pytest.raises(conv.InputError, match='12 cells, over max_cells 11') as e:
        conv.occupancy_grid_to_map(msg, 'map', 11)
    assert e.value.reason == 'LIMIT_EXCEEDED'
    msg.info.width = msg.info.height = 2 ** 32 - 1           # claims 1.8e19 cells, carries 12
    with pytest.raises(conv.InputError) as e:
        conv.occupancy_grid_to_map(msg, 'map', 4_000_000)
    assert e.value.reason == 'LIMIT_EXCEEDED'


def test_the_byte_limit_admits_every_map_within_the_cell_limit():
    for cells, frame in ((1, 'map'), (4096, 'f' * 900), (250_000, 'map')):
        side = math.isqrt(cells)
        m = small_map(np.zeros(side * side), side, side, 0.05, (0.0, 0.0, 0.0))
        n = len(serialize_message(conv.map_to_occupancy_grid(m, frame)))
        assert n <= map_message_limit(side * side) and n > side * side, (cells, n)
    assert map_message_limit(10) == MAP_MESSAGE_OVERHEAD + 10


def test_float32_values_read_back_as_their_decimal():
    for v in (0.05, 0.025, 0.1, 1.0, 0.0123):
        assert conv.float32_value(float(np.float32(v))) == v
    assert math.isnan(conv.float32_value(math.nan)) and conv.float32_value(math.inf) == math.inf


def test_the_field_stride_is_raised_only_as_far_as_the_marker_cap_needs():
    assert field_stride(385, 385, 5, 10201) == 5                      # 77 x 77 samples
    s = field_stride(2001, 2001, 5, 10201)

    def per_side(k):
        return -(-2001 // k)                                           # ceil(2001 / k)
    assert per_side(s) ** 2 <= 10201 < per_side(s - 1) ** 2            # the smallest stride that fits
    assert field_stride(10, 10, 3, 10 ** 6) == 3 and field_stride(7, 9, 1, 1) >= 9


def test_the_independent_dense_check_sees_paths_through_and_near_a_cell():
    occ = np.zeros((10, 10), np.int8)
    occ[5, 5] = 100                                                   # the square [0.5, 0.6] x [0.5, 0.6]
    m = OccupancyMap(occ, 0.1, (0.0, 0.0, 0.0))
    assert not path_clear_of_cells([[0.0, 0.55], [1.0, 0.55]], m, 0.0)          # through it
    assert path_clear_of_cells([[0.0, 0.3], [1.0, 0.3]], m, 0.19)               # 0.2 below it
    assert not path_clear_of_cells([[0.0, 0.3], [1.0, 0.3]], m, 0.21)
    assert path_clear_of_cells([[0.45, 0.45]], m, 0.07)                         # 0.0707 from its corner
    assert not path_clear_of_cells([[0.45, 0.45]], m, 0.075)
    assert not path_clear_of_cells([[0.0, 0.0], [0.52, 0.52]], m, 0.0)          # ends inside it
    assert path_clear_of_cells([[0.0, 0.55], [1.0, 0.55]], m, 0.0, blocked=np.zeros_like(m.blocked))
