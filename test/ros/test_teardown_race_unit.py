"""ros/safety.teardown_race without ROS: which executor exceptions are rclpy's teardown race, not errors."""
from __future__ import annotations

from types import SimpleNamespace

from rclpy.exceptions import InvalidHandle

from metric_planner_ros.ros.safety import teardown_race


def test_only_a_destroyed_entity_after_the_node_destroyed_some_is_the_race():
    gone = InvalidHandle('cannot use Destroyable because destruction was requested')
    assert teardown_race(SimpleNamespace(interfaces_destroyed=3), gone)
    assert not teardown_race(SimpleNamespace(interfaces_destroyed=0), gone)     # nothing destroyed yet: an error
    assert not teardown_race(SimpleNamespace(interfaces_destroyed=3), InvalidHandle('other'))
    assert not teardown_race(SimpleNamespace(interfaces_destroyed=3), RuntimeError(str(gone)))
    assert not teardown_race(SimpleNamespace(), gone)
