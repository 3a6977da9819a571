"""``metric_planner_client --start X Y --goal X Y [--tolerance T]``: call ``/metric_planner/make_plan``.

Prints a one-line summary of the path (or, with ``--json``, the waypoints); exits 0 with a
plan, 1 when planning failed (empty plan; the reason is taken from the node's ``diagnostics``
when it arrives in time) and 3 when the service is unavailable or does not answer in time.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import rclpy
import rclpy.utilities
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.srv import GetPlan

from metric_planner_ros.ros import conversions as conv
from metric_planner_ros.ros.executable import run_with_node

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_TIMEOUT = 0, 1, 2, 3


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='metric_planner_client', description=__doc__.splitlines()[0])
    p.add_argument('--start', nargs=2, type=float, required=True, metavar=('X', 'Y'))
    p.add_argument('--goal', nargs=2, type=float, required=True, metavar=('X', 'Y'))
    p.add_argument('--tolerance', type=float, default=0.0,
                   help='relax an obstructed goal to the nearest free point within this distance (m)')
    p.add_argument('--frame', default='map', help="frame_id of start and goal (default 'map')")
    p.add_argument('--service', default='/metric_planner/make_plan', help='GetPlan service name')
    p.add_argument('--timeout', type=float, default=15.0, help='seconds to wait (default 15)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    return p


def _reason(diags: list, start, goal) -> tuple[str, str] | None:
    """Reason and message of the node's diagnostics for our failed request, if seen: the newest failed make_plan
    with our start and goal, else with our start. Clients share the topic: another client's plan from the same
    start, answered between our call and our answer, is not ours."""
    want, want_goal = conv.format_xy(start), conv.format_xy(goal)
    failed = []
    for arr in reversed(diags):
        for st in arr.status:
            values = {kv.key: kv.value for kv in st.values}
            if values.get('source') == 'make_plan' and values.get('success') == 'false' and values.get('start') == want:
                failed.append(values)
    ours = next((v for v in failed if v.get('goal') == want_goal), failed[0] if failed else None)
    return None if ours is None else (ours.get('reason', ''), ours.get('message', ''))


def main(args=None) -> int:
    argv = rclpy.utilities.remove_ros_args(args=sys.argv if args is None else ['metric_planner_client'] + list(args))
    opts = _parser().parse_args(argv[1:])
    return run_with_node('metric_planner_client', lambda node: _job(node, opts), args, interrupted=EXIT_FAILED)


def _job(node, opts) -> int:
    diags: list = []
    node.create_subscription(DiagnosticArray, 'diagnostics', diags.append, 10)
    client = node.create_client(GetPlan, opts.service)
    deadline = time.monotonic() + opts.timeout
    if not client.wait_for_service(timeout_sec=opts.timeout):
        print(f'metric_planner_client: service {opts.service} not available after {opts.timeout:g} s',
              file=sys.stderr)
        return EXIT_TIMEOUT
    request = GetPlan.Request(start=conv.xy_to_pose_stamped(*opts.start, opts.frame),
                              goal=conv.xy_to_pose_stamped(*opts.goal, opts.frame),
                              tolerance=float(opts.tolerance))
    # Give the diagnostics subscription a moment to match so the failure reason can be shown.
    settle = min(deadline, time.monotonic() + 1.0)
    while not node.count_publishers(node.resolve_topic_name('diagnostics')) and time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    sent = len(diags)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=max(0.1, deadline - time.monotonic()))
    if not future.done() or future.result() is None:
        print(f'metric_planner_client: no answer from {opts.service} within {opts.timeout:g} s',
              file=sys.stderr)
        return EXIT_TIMEOUT
    pts = conv.path_from_msg(future.result().plan)
    success = len(pts) > 0
    reason = message = ''
    if not success:
        wait = time.monotonic() + 1.0
        while _reason(diags[sent:], opts.start, opts.goal) is None and time.monotonic() < wait:
            rclpy.spin_once(node, timeout_sec=0.05)
        reason, message = _reason(diags[sent:], opts.start, opts.goal) or ('', '')
    length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
    if opts.json:
        print(json.dumps({'success': success, 'reason': reason, 'message': message,
                          'frame_id': future.result().plan.header.frame_id, 'length': length,
                          'waypoints': pts.tolist()}))
    elif success:
        print(f'plan: {len(pts)} waypoints, length {length:.3f} m, '
              f'from ({pts[0, 0]:.3f}, {pts[0, 1]:.3f}) to ({pts[-1, 0]:.3f}, {pts[-1, 1]:.3f}) '
              f"in frame '{future.result().plan.header.frame_id}'")
    else:
        why = f'{reason}: {message}' if reason else 'see the node log for the reason'
        print(f'metric_planner_client: planning failed ({why})', file=sys.stderr)
    return EXIT_OK if success else EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
