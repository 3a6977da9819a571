"""The console scripts as subprocesses: metric_planner_scene, metric_planner_client, metric_planner_node."""
from __future__ import annotations

import json
import os
import signal
import subprocess

import numpy as np
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from visualization_msgs.msg import MarkerArray

from map_checks import SANDBOX, path_clear_of_cells
from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.core.world.occupancy import load_map
from metric_planner_ros.ros import conversions as conv, scene_publisher
from ros_harness import REPO, executable, late_join, wait_for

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


def not_discovered(r) -> bool:
    """The scene publisher gave up waiting for the node's subscriptions (exit 1, its timeout message)."""
    return r.returncode == 1 and 'timed out after' in r.stderr and 'to subscribe to' in r.stderr


def run_to_node(cmd, timeout=60):
    """``run`` for a scene publisher that must find the harness node, once more if it timed out finding it.

    Discovery between this process and a new one on this host has, once in a clean-clone CI run (1 of ~1250
    tests), not happened for a whole minute (the publisher saw none of the node's subscriptions); a second try
    is a new DDS participant. Any other failure, or a second timeout, is returned as it is."""
    r = run(cmd, timeout)
    if not_discovered(r):
        print('the scene publisher did not discover the node; trying once more:', r.stderr.strip())
        r = run(cmd, timeout)
    return r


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
    r = run_to_node(SCENE + [str(f), '--wait-plan', '--timeout', '30'])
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


def test_scene_publisher_sends_a_map_then_a_scene_on_it(harness, tmp_path):
    f = tmp_path / 'sandbox_scene.yaml'
    f.write_text('name: sb\nbounds: [-10, 9.2, -10, 9.2]\nstart: [-2.0, -0.5]\ngoal: [1.5, 0.5]\nobstacles: []\n')
    r = run_to_node(SCENE + [str(f), '--map', str(SANDBOX), '--wait-plan', '--timeout', '60'], timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'sent map' in r.stdout and '384 x 384 cells at 0.05 m' in r.stdout and 'plan with' in r.stdout
    sandbox = load_map(SANDBOX)
    m = harness.node.occupancy_map
    np.testing.assert_array_equal(m.occupancy, sandbox.occupancy)
    assert m.bounds == sandbox.bounds
    path = conv.path_from_msg(harness.plans[-1])
    np.testing.assert_allclose(path[[0, -1]], [[-2.0, -0.5], [1.5, 0.5]])
    assert path_clear_of_cells(path, sandbox, 0.0)


def test_scene_publisher_stays_to_serve_the_map_latched_in_its_frame(ros):
    import rclpy
    proc = subprocess.Popen(SCENE + ['--map', str(SANDBOX), '--stay', '--frame', 'world'], cwd=REPO,
                            env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = rclpy.create_node('map_probe')
    try:
        wait_for(lambda: probe.count_publishers('/map') > 0, timeout=60, what='the map publisher')   # no node needed
        got = late_join({'map': OccupancyGrid}, timeout=60)['map']       # a late joiner, as from map_server
        assert got.header.frame_id == 'world' and (got.info.width, got.info.height) == (384, 384)
        back = conv.occupancy_grid_to_map(got, 'world', 10 ** 6)
        np.testing.assert_array_equal(back.occupancy, load_map(SANDBOX).occupancy)
    finally:
        probe.destroy_node()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert 'serving the map' in out and 'Traceback' not in out


def test_scene_publisher_rejects_bad_map_files_naming_the_field(tmp_path, capsys):
    good = SANDBOX.read_text()
    (tmp_path / 'garbage.pgm').write_bytes(b'P5\n# not really\n10 10\n255\n' + b'\x00' * 7)   # truncated pixels
    cases = {
        'resolution': good.replace('resolution: 0.050000', 'resolution: -0.05'),
        'origin': good.replace('origin: [-10.000000, -10.000000, 0.000000]', 'origin: [.nan, 0, 0]'),
        'image': good.replace('image: tb3_sandbox.pgm', 'image: missing.pgm'),
        'BAD_IMAGE': good.replace('image: tb3_sandbox.pgm', 'image: garbage.pgm'),
        'occupied_thresh': good.replace('occupied_thresh: 0.65', 'occupied_thresh: 1.5'),
    }
    for field, text in cases.items():
        f = tmp_path / f'{field}.yaml'
        f.write_text(text)
        assert scene_publisher.main(['--map', str(f)]) == 2, field
        err = capsys.readouterr().err
        assert f.name in err and field in err, (field, err)
    assert scene_publisher.main([]) == 2 and 'give a scene file, --map' in capsys.readouterr().err
    r = run(SCENE + ['--map', str(tmp_path / 'resolution.yaml')])
    assert r.returncode == 2 and 'resolution: must be > 0' in r.stderr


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


def test_the_client_takes_its_reason_from_its_own_failed_plan():
    # concurrent clients share the node's diagnostics: a plan from the same start that succeeded, or failed for
    # another goal, answered between our call and our answer, is not our reason (a CI run took '' from the
    # success of a concurrent client with the same start)
    from metric_planner_ros.core import PlanResult
    from metric_planner_ros.ros.client import _reason

    def diag(ok, goal, reason):
        r = PlanResult(ok, ok, reason, f'{reason} message', np.zeros((2 if ok else 0, 2)), np.array([-1.0, -1.0]),
                       np.array(goal, float))
        return conv.plan_result_to_diagnostics(r, source='make_plan')
    ours = diag(False, [0.05, 0.0], 'GOAL_OCCUPIED')
    other = diag(False, [0.3, 0.0], 'NO_VALID_PATH')
    success = diag(True, [1.0, 1.0], '')
    assert _reason([ours, success], [-1, -1], [0.05, 0.0]) == ('GOAL_OCCUPIED', 'GOAL_OCCUPIED message')
    assert _reason([ours, other, success], [-1, -1], [0.05, 0.0])[0] == 'GOAL_OCCUPIED'
    assert _reason([ours, other], [-1, -1], [0.7, 0.0])[0] == 'NO_VALID_PATH'      # no goal matches: the newest
    assert _reason([success], [-1, -1], [1.0, 1.0]) is None
    assert _reason([ours], [-1, -0.9], [0.05, 0.0]) is None                        # another start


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


def _fresh_harness(**params):
    """A harness in a context (a DDS participant) of its own, made now, and a function that closes both."""
    import rclpy
    from ros_harness import FAST, Harness
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        h = Harness(context=ctx, **{**FAST, **params})
    except BaseException:
        rclpy.try_shutdown(context=ctx)
        raise

    def close():
        h.close()
        rclpy.try_shutdown(context=ctx)
    return h, close


def _check_costmap_run(h, r, costmap_file, load_costmap, grid_values_on):
    assert r.returncode == 0, r.stderr
    assert 'sent costmap' in r.stdout and 'on global_costmap/costmap' in r.stdout and 'plan with' in r.stdout
    costmap = load_costmap(costmap_file)
    m = h.node.occupancy_map
    assert m.inflated and m.bounds == costmap.bounds
    np.testing.assert_array_equal(m.occupancy, costmap.occupancy)
    path = conv.path_from_msg(h.plans[-1])
    np.testing.assert_allclose(path[[0, -1]], [[-2.0, -0.5], [1.5, 0.5]])
    assert grid_values_on(path, costmap).max() < 99


def test_scene_publisher_sends_a_costmap_file_as_nav2_and_a_scene_on_it(ros, tmp_path, capsys):
    """The node runs in a DDS participant made for this test (and a new one on a second try): in some full runs
    the scene publisher did not discover the session's long-lived participant in two tries of a minute each (the
    likeliest cause: localhost discovery announces only to the ports of the first few participants)."""
    from metric_planner_ros.core.world.costmap import load_costmap
    from map_checks import grid_values_on
    f = tmp_path / 'sandbox_scene.yaml'
    f.write_text('name: sb\nbounds: [-10, 9.2, -10, 9.2]\nstart: [-2.0, -0.5]\ngoal: [1.5, 0.5]\nobstacles: []\n')
    costmap_file = SANDBOX.with_name('tb3_sandbox_costmap.yaml')
    cmd = SCENE + [str(f), '--costmap', str(costmap_file), '--wait-plan', '--timeout', '60']
    h, close = _fresh_harness(world='costmap', robot_radius=0.22)
    try:
        r = run(cmd, 120)
        if not_discovered(r):
            print('the scene publisher did not discover the node; a new participant:', r.stderr.strip())
            close()
            h, close = _fresh_harness(world='costmap', robot_radius=0.22)
            r = run(cmd, 120)
        _check_costmap_run(h, r, costmap_file, load_costmap, grid_values_on)
    finally:
        close()
    # a static map file is not a costmap file (its mode is trinary), and --map with --costmap is a usage error
    assert scene_publisher.main(['--costmap', str(SANDBOX)]) == 2 and 'mode' in capsys.readouterr().err
    assert scene_publisher.main(['--map', str(SANDBOX), '--costmap', str(costmap_file)]) == 2
