"""pytest set-up for the reliability suite: ROS isolation, the ROS harness, hypothesis profiles, the load marker.

Isolation is the same as test/ros (see test/ros/ros_harness.py): discovery on this host only and a
per-run ROS_DOMAIN_ID unless the caller chose one. rclpy is initialised per module and shut down
after it, so this suite can run before, after or without test/ros in one pytest session.

Hypothesis profiles: see fuzz_profiles.py (``METRIC_PLANNER_FUZZ=thorough`` for 10x the examples).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

_ROS_TESTS = str(Path(__file__).resolve().parents[1] / 'ros')
if _ROS_TESTS not in sys.path:
    sys.path.insert(0, _ROS_TESTS)          # ros_harness is shared with test/ros

import pytest  # noqa: E402
import rclpy  # noqa: E402

from metric_planner_ros.ros.shutdown import SWITCH_INTERVAL  # noqa: E402

import fuzz_profiles  # noqa: E402,F401 - registers the hypothesis profiles


def pytest_configure(config):
    config.addinivalue_line('markers', 'load: the reliability load test (part of the default run, < 2 min)')
    config.addinivalue_line('markers', 'figures: writes the figures quoted in docs/RELIABILITY.md (see results.py)')


@pytest.fixture(scope='module')
def ros():
    """rclpy for one module (reuses a context someone else opened, and then leaves it open)."""
    sys.setswitchinterval(SWITCH_INTERVAL)     # as the node's executable runs (ros/shutdown.py)
    owned = not rclpy.ok()
    if owned:
        rclpy.init()
    yield
    if owned:
        rclpy.try_shutdown()
