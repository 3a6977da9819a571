"""Load: one client fires 2,000 ~/make_plan requests while another publishes 200 obstacle updates and
10 parameter changes, over real DDS, against the node on its MultiThreadedExecutor.

Every answer must be a collision-free path on the scene revision it names (checked against that
revision's discs, map and robot radius, kept by the node) or an empty plan with a reason; the node
must not crash. Latency figures go to reliability_load.json (see results.py / docs/RELIABILITY.md).
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.ros import conversions as conv
from reliability_support import FUZZ_PARAMS, REASONS, Recorder, check_verified_path, inflated, path_of
from results import write_results
from ros_harness import TIMEOUT, VOLATILE, Harness, wait_for

N_REQUESTS = 2000
N_UPDATES = 200
PARAM_EVERY = 20               # one parameter change every 20 obstacle updates (10 in all)
WINDOW = 4                     # requests in flight at once
GOALS = [(1.3, y) for y in np.linspace(-1.3, 1.3, 8)]
PARAM_CYCLE = [{'robot_radius': 0.03}, {'refine': False}, {'neighbourhood': 8}, {'robot_radius': 0.0},
               {'refine': True}, {'neighbourhood': 16}, {'field_stride': 8}, {'robot_radius': 0.02}, {'field_stride': 4},
               {'robot_radius': 0.01}]


def goal_of(i: int) -> tuple[float, float]:
    """Mostly free goals on the right; every 25th the map centre (inside a disc in some revisions)."""
    return (0.0, 0.0) if i % 25 == 0 else GOALS[i % len(GOALS)]


def start_of(i: int) -> tuple[float, float]:
    """A distinct start per request (distinct also in the 6 significant digits of the diagnostics);
    every 100th is off the map (an empty plan with START_OUTSIDE_MAP)."""
    if i % 100 == 99:
        return (-1.6 - 0.001 * i, 0.0)
    return (-1.35 + 0.005 * (i % 40), -1.35 + 0.05 * (i // 40) * (2.7 / (0.05 * (N_REQUESTS // 40))))


def scene_update(rng, k: int) -> np.ndarray:
    """A full scene (DELETEALL + discs) in the middle of the map, away from every start and goal."""
    n = int(rng.integers(3, 7))
    return np.column_stack([rng.uniform(-0.75, 0.75, n), rng.uniform(-1.2, 1.2, n), rng.uniform(0.05, 0.28, n)])


def rss_mb() -> float:
    """Resident memory of this process (node + clients), MB."""
    for line in open('/proc/self/status'):
        if line.startswith('VmRSS:'):
            return round(int(line.split()[1]) / 1024, 1)
    return float('nan')


class Spinner:
    def __init__(self, name: str):
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


@pytest.mark.load
@pytest.mark.figures
def test_load_2000_requests_200_updates_10_parameter_changes(ros, capfd):
    h = Harness(**FUZZ_PARAMS)
    rec = Recorder(h.node)
    planner_client, scene_client = Spinner('load_planner_client'), Spinner('load_scene_client')
    try:
        _run(h, rec, planner_client, scene_client, capfd)
    finally:
        alive = h.thread.is_alive()
        planner_client.close()
        scene_client.close()
        h.close()
    assert alive, 'the node executor died'


def _run(h, rec, planner_client, scene_client, capfd):
    node = h.node
    client = planner_client.node.create_client(GetPlan, '/metric_planner/make_plan')
    pub = scene_client.node.create_publisher(MarkerArray, 'obstacles', VOLATILE)
    params = scene_client.node.create_client(SetParameters, '/metric_planner/set_parameters')
    assert client.wait_for_service(timeout_sec=TIMEOUT) and params.wait_for_service(timeout_sec=TIMEOUT)
    wait_for(lambda: pub.get_subscription_count() > 0, what='obstacles to match')
    rev0 = node.revision

    latency = np.full(N_REQUESTS, np.nan)
    responses: list = [None] * N_REQUESTS
    completed = threading.Semaphore(0)
    slots = threading.Semaphore(WINDOW)
    done_count = [0]
    lock = threading.Lock()

    def fire():
        for i in range(N_REQUESTS):
            slots.acquire()
            req = GetPlan.Request(start=conv.xy_to_pose_stamped(*start_of(i), 'map'),
                                  goal=conv.xy_to_pose_stamped(*goal_of(i), 'map'))
            t0 = time.perf_counter()

            def done(f, i=i, t0=t0):
                latency[i] = time.perf_counter() - t0
                responses[i] = f.result()
                with lock:
                    done_count[0] += 1
                slots.release()
                completed.release()
            client.call_async(req).add_done_callback(done)

    param_results = []

    def scene():
        rng = np.random.default_rng(2024)
        for k in range(N_UPDATES):
            while done_count[0] < (k + 1) * N_REQUESTS // (N_UPDATES + 1):     # spread over the requests
                time.sleep(0.005)
            pub.publish(conv.discs_to_marker_array(scene_update(rng, k), 'map', ns='load'))
            if (k + 1) % PARAM_EVERY == 0:
                change = PARAM_CYCLE[(k + 1) // PARAM_EVERY - 1]
                fut = params.call_async(SetParameters.Request(
                    parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in change.items()]))
                ev = threading.Event()
                fut.add_done_callback(lambda _f: ev.set())
                assert ev.wait(TIMEOUT), 'set_parameters did not answer'
                param_results.append((change, [r.successful for r in fut.result().results]))

    rss0 = rss_mb()
    t_start = time.perf_counter()
    threads = [threading.Thread(target=fire, daemon=True), threading.Thread(target=scene, daemon=True)]
    for t in threads:
        t.start()
    for _ in range(N_REQUESTS):
        assert completed.acquire(timeout=60), f'a request got no answer within 60 s ({done_count[0]} done)'
    for t in threads:
        t.join(timeout=TIMEOUT)
    wall = time.perf_counter() - t_start
    rss1 = rss_mb()
    assert h.thread.is_alive()

    # ------------------------------------------------------------------ check every answer
    diags = rec.since((0, 0, 0))[0]
    by_start = {d['start']: d for d in diags if d['source'] == 'make_plan'}
    updates = [d for d in diags if d['source'] == 'obstacles']
    assert len(updates) == N_UPDATES, f'{len(updates)} of {N_UPDATES} obstacle updates were handled'
    assert all(ok for _, oks in param_results for ok in oks) and len(param_results) == N_UPDATES // PARAM_EVERY
    final_rev = node.revision
    assert final_rev == rev0 + N_UPDATES + len(param_results)
    reasons: dict[str, int] = {}
    revisions_used = set()
    would_collide_elsewhere = 0
    service_ms = []
    for i in range(N_REQUESTS):
        start, goal = start_of(i), goal_of(i)
        diag = by_start[conv.format_xy(start)]
        rev = int(diag['scene_revision'])
        record = node.scene_at(rev)
        assert record is not None and rev0 <= rev <= final_rev, f'request {i}: unknown revision {rev}'
        revisions_used.add(rev)
        path = path_of(responses[i].plan)
        assert responses[i].plan.header.frame_id == 'map'
        service_ms.append(float(diag.get('time_wall_ms', diag['time_total_ms'])))
        if len(path):
            assert diag['success'] == 'true'
            check_verified_path(path, start, goal, record.discs, record.bounds, record.robot_radius,
                                what=f'request {i} (revision {rev})')
            reasons['verified plan'] = reasons.get('verified plan', 0) + 1
            others = [node.scene_at(r) for r in (rev - 1, rev + 1) if node.scene_at(r) is not None]
            if any(polyline_clearance(path, inflated(o.discs, o.robot_radius)) <= 0 for o in others):
                would_collide_elsewhere += 1
        else:
            assert diag['success'] == 'false' and diag['reason'] in REASONS and diag['message'], diag
            reasons[diag['reason']] = reasons.get(diag['reason'], 0) + 1
    err = capfd.readouterr().err
    assert 'Traceback' not in err and 'unexpected' not in err, err[-3000:]
    lat_ms = 1e3 * latency
    figures = {
        'requests': N_REQUESTS, 'in_flight': WINDOW, 'obstacle_updates': N_UPDATES,
        'parameter_changes': [c for c, _ in param_results], 'grid_size': FUZZ_PARAMS['grid_size'],
        'wall_seconds': round(wall, 1), 'requests_per_second': round(N_REQUESTS / wall, 1),
        'latency_ms': {q: round(float(np.percentile(lat_ms, p)), 1)
                       for q, p in (('p50', 50), ('p90', 90), ('p99', 99), ('max', 100))},
        'service_ms': {q: round(float(np.percentile(service_ms, p)), 1)
                       for q, p in (('p50', 50), ('p99', 99), ('max', 100))},
        'answers': reasons, 'crashes': 0, 'process_rss_mb': {'before': rss0, 'after': rss1}, 'scene_revisions_used_by_answers': len(revisions_used),
        'answers_that_would_collide_with_a_neighbouring_revision': would_collide_elsewhere,
    }
    path = write_results('load', figures)
    print(f'load figures -> {path}: {figures}')
