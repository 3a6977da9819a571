"""The tf front end without a node (ros/tf_in.py's take, ros/log_throttle.py): a message's links into the session's
buffer, bad transforms skipped and logged throttled."""
import math
from types import SimpleNamespace

from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from metric_planner_ros.ros.log_throttle import Throttle
from metric_planner_ros.ros.robot_pose import RobotPose
from metric_planner_ros.ros.shutdown import CallbackGate
from metric_planner_ros.ros.tf_in import TfIn


def stamped(parent, child, sec, x, y=0.0, yaw=0.0):
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id, t.header.stamp.sec = parent, child, sec
    t.transform.translation.x, t.transform.translation.y = float(x), float(y)
    t.transform.rotation.z, t.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return t


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def front_end():
    logger = Logger()
    ctx = SimpleNamespace(logger=logger, gate=CallbackGate(), now_ns=lambda: 0)
    session = SimpleNamespace(tf=RobotPose())
    return TfIn(ctx, session), session, logger


def test_throttle_logs_the_first_then_counts():
    t = Throttle(period=10.0)
    assert t.note(0.0, 'a') == 'a'
    assert [t.note(s, 'b') for s in (1.0, 2.0, 9.9)] == [None, None, None] and t.pending == 3
    line = t.note(10.5, 'c')
    assert line.startswith('c (and 3 more since the last report') and t.pending == 0 and t.total == 5
    assert t.note(30.0, 'd') == 'd'                       # quiet for a while: no count to report


def test_take_applies_the_good_links_and_skips_a_nan_one():
    tf_in, session, logger = front_end()
    bad = stamped('odom', 'base_footprint', 100, math.nan)
    msg = TFMessage(transforms=[stamped('map', 'odom', 100, 1.0), bad,
                                stamped('base_footprint', 'base_link', 100, 0.1)])
    problems = tf_in.take(msg, static=False)
    assert len(problems) == 1 and 'not finite' in problems[0]
    assert len(session.tf) == 2 and tf_in.skipped == 1 and tf_in.messages == 1
    assert len(logger.lines) == 1 and logger.lines[0].startswith('/tf: 1 of 3 transforms skipped: transforms[1]')


def test_a_flood_of_bad_messages_logs_one_line():
    tf_in, session, logger = front_end()
    for _ in range(1000):
        tf_in.take(TFMessage(transforms=[stamped('map', 'odom', 1, math.inf)]), static=True)
    assert len(logger.lines) == 1 and logger.lines[0].startswith('/tf_static: 1 of 1')
    assert tf_in.skipped == 1000 and len(session.tf) == 0


def test_static_links_never_go_stale():
    tf_in, session, _ = front_end()
    tf_in.take(TFMessage(transforms=[stamped('map', 'odom', 0, 2.0, 1.0, math.pi / 2)]), static=True)
    tf_in.take(TFMessage(transforms=[stamped('odom', 'base_link', 100, 1.0)]), static=False)
    cfg = {'global_frame': 'map', 'robot_base_frame': 'base_link', 'transform_tolerance': 0.1}
    xy, yaw = session.tf.robot(cfg, 100_050_000_000)
    assert math.hypot(xy[0] - 2.0, xy[1] - 2.0) < 1e-9 and abs(yaw - math.pi / 2) < 1e-9


def test_to_global_moves_a_pose_from_its_frame_and_takes_an_empty_frame_as_global():
    from metric_planner_ros.core.world.transforms import Transform2D
    tf = RobotPose()
    assert tf.apply([Transform2D('map', 'odom', 0.0, 2.0, 1.0, math.pi / 2, True)]) == []
    xy, yaw = tf.to_global('map', 'odom', [1.0, 0.0], 0.25, 5.0, 0.1)
    assert math.hypot(xy[0] - 2.0, xy[1] - 2.0) < 1e-9 and abs(yaw - (math.pi / 2 + 0.25)) < 1e-9
    for frame in ('', 'map'):                           # Nav2: an empty frame_id is the global frame
        xy, yaw = tf.to_global('map', frame, [3.0, -1.0], 0.5, 5.0, 0.1)
        assert list(xy) == [3.0, -1.0] and yaw == 0.5
