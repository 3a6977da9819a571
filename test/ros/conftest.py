"""pytest set-up for the ROS tests (see ros_harness for the isolation rules)."""
from __future__ import annotations

import os
import sys

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

import pytest  # noqa: E402
import rclpy  # noqa: E402

from metric_planner_ros.ros.shutdown import SWITCH_INTERVAL  # noqa: E402
from ros_harness import FAST, Harness  # noqa: E402


@pytest.fixture(scope='session')
def ros():
    sys.setswitchinterval(SWITCH_INTERVAL)     # as the node's executable runs (ros/shutdown.py)
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def harness(ros):
    """A fresh node on the default (training) scene with a small grid."""
    h = Harness(**FAST)
    yield h
    h.close()


@pytest.fixture
def make_harness(ros):
    """Factory for a node with specific parameters; closed after the test."""
    made = []

    def make(**params):
        h = Harness(**{**FAST, **params})
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()
