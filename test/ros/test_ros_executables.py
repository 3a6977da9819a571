"""The console scripts as subprocesses: metric_planner_scene, metric_planner_client, metric_planner_node."""
from __future__ import annotations

import json
import os
import signal
import subprocess

import numpy as np
from nav_msgs.msg import Path as PathMsg
from visualization_msgs.msg import MarkerArray

from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.ros import conversions as conv, scene_publisher
from ros_harness import REPO, executable, late_join

SCENE = executable('metric_planner_scene', 'metric_planner_ros.ros.scene_publisher')
CLIENT = executable('metric_planner_client', 'metric_planner_ros.ros.client')
NODE = executable('metric_planner_node', 'metric_planner_ros.ros.node')


def env():
    e = dict(os.environ)
    e['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [p for p in [e.get('PYTHONPATH')] if p])
    e['PYTHONUNBUFFERED'] = '1'
    return e


def run(cmd, timeout=60):
    return subprocess.run(cmd, cwd=REPO, env=env(), capture_output=True, text=True, timeout=timeout)


def run_all(cmds, timeout=60):
    """Run independent commands concurrently (each start-up imports torch: ~2 s)."""
    procs = [subprocess.Popen(c, cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c in cmds]
    out = []
    for c, p in zip(cmds, procs):
        try:
            stdout, stderr = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, stderr = p.communicate()
        out.append(subprocess.CompletedProcess(c, p.returncode, stdout, stderr))
    return out


def write_scene(path, obstacles='[[0.0, 0.5, 0.3], [0.2, -0.5, 0.35]]'):
    path.write_text(f'name: two\nbounds: [-1.5, 1.5, -1.5, 1.5]\nstart: [-1.1, 0.1]\ngoal: [1.1, -0.2]\n'
                    f'obstacles: {obstacles}\n')
    return path


# ---------------------------------------------------------------------------------- metric_planner_scene
def test_scene_publisher_delivers_a_scene_to_a_running_node(harness, tmp_path):
    f = write_scene(tmp_path / 'two.yaml')
    r = run(SCENE + [str(f), '--wait-plan', '--timeout', '30'])
    assert r.returncode == 0, r.stderr
    assert "sent scene 'two'" in r.stdout and 'plan with' in r.stdout
    discs, start, goal = harness.node.state()
    np.testing.assert_allclose(discs, [[0.0, 0.5, 0.3], [0.2, -0.5, 0.35]])
    np.testing.assert_allclose(start, [-1.1, 0.1])
    np.testing.assert_allclose(goal, [1.1, -0.2])
    path = conv.path_from_msg(harness.plans[-1])
    np.testing.assert_allclose(path[[0, -1]], [[-1.1, 0.1], [1.1, -0.2]])
    assert polyline_clearance(path, discs) > 0


def test_scene_publisher_rejects_bad_files(tmp_path, capsys):
    bad = write_scene(tmp_path / 'bad.yaml', obstacles='[[0.0, 0.0, -0.3], [0.0, .nan, 0.1]]')
    r = run(SCENE + [str(bad)])
    assert r.returncode == 2 and 'BAD_RADIUS' in r.stderr and 'NON_FINITE' in r.stderr
    # the same entry point in-process (it fails before touching ROS)
    (tmp_path / 'junk.yaml').write_text('{not: yaml: at all')
    for f in (tmp_path / 'missing.yaml', tmp_path / 'junk.yaml'):
        assert scene_publisher.main([str(f)]) == 2
        assert f.name in capsys.readouterr().err


def test_scene_publisher_times_out_without_a_node(ros, tmp_path):
    r = run(SCENE + [str(write_scene(tmp_path / 's.yaml')), '--timeout', '1'])
    assert r.returncode == 1 and 'timed out' in r.stderr


# ---------------------------------------------------------------------------------- metric_planner_client
def test_client_success_failure_tolerance_and_json(harness):
    ok, failed_json, failed, relaxed, outside = run_all([
        CLIENT + ['--start', '-1', '-1', '--goal', '1', '1'],
        CLIENT + ['--start', '-1', '-1', '--goal', '0.05', '0', '--json'],
        CLIENT + ['--start', '-1', '-0.9', '--goal', '0.05', '0'],
        CLIENT + ['--start', '-1', '-0.8', '--goal', '0.05', '0', '--tolerance', '0.4', '--json'],
        CLIENT + ['--start', '9', '0', '--goal', '1', '1']])
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.startswith('plan: ') and 'waypoints' in ok.stdout and "frame 'map'" in ok.stdout
    assert failed_json.returncode == 1
    out = json.loads(failed_json.stdout)
    assert out['success'] is False and out['reason'] == 'GOAL_OCCUPIED' and out['waypoints'] == []
    assert failed.returncode == 1 and 'GOAL_OCCUPIED' in failed.stderr
    assert relaxed.returncode == 0, relaxed.stderr
    out = json.loads(relaxed.stdout)
    end = np.array(out['waypoints'][-1])
    assert np.hypot(*(end - [0.05, 0.0])) <= 0.4 + 1e-9 and out['length'] > 0
    assert outside.returncode == 1 and 'START_OUTSIDE_MAP' in outside.stderr


def test_client_times_out_without_the_service(ros):
    r = run(CLIENT + ['--start', '0', '0', '--goal', '1', '1', '--service', '/no_such/make_plan',
                      '--timeout', '1'])
    assert r.returncode == 3 and 'not available' in r.stderr


# ---------------------------------------------------------------------------------- metric_planner_node
def test_node_executable_with_params_file_serves_and_stops_cleanly_on_sigint(ros):
    cmd = NODE + ['--ros-args', '--params-file', str(REPO / 'config' / 'metric_planner.yaml'),
                  '-p', 'grid_size:=41', '-p', 'field_stride:=8']
    proc = subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got = late_join({'plan': PathMsg, 'metric_field': MarkerArray}, timeout=60)
        path = conv.path_from_msg(got['plan'])
        np.testing.assert_allclose(path[[0, -1]], [[-1, -1], [1, 1]])
        assert polyline_clearance(path, np.array([[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]])) > 0
        xs, ys = conv.field_lattice([-1.5, 1.5, -1.5, 1.5], 41, 8)
        assert len(got['metric_field'].markers) == 1 + len(xs) * len(ys)
        r = run(CLIENT + ['--start', '-1', '0', '--goal', '1', '0'])
        assert r.returncode == 0, r.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            raise AssertionError('node did not stop on SIGINT:\n' + out)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out, out
    assert 'plan[start-up] OK' in out and 'plan[make_plan] OK' in out


def test_node_executable_refuses_a_bad_configuration(ros):
    bad_range, bad_scene = run_all([NODE + ['--ros-args', '-p', 'neighbourhood:=12'],
                                    NODE + ['--ros-args', '-p', 'default_scene:=/nonexistent/scene.yaml']])
    assert bad_range.returncode != 0 and 'neighbourhood' in bad_range.stderr
    assert bad_scene.returncode != 0 and 'cannot start' in bad_scene.stderr and 'nonexistent' in bad_scene.stderr
