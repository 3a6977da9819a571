"""Load of issue 13: 20 moving discs published at 20 Hz for 60 s plus 10 Hz ``~/make_plan`` calls, against the node.

    python -m bench.stream_load [--duration 60] [--quick] [--switch-margin 0.05] [--discs 20] [--grid 101]
                                [--naive] [--no-write]

The node runs as its own process (``python -m metric_planner_ros.ros.node``: 3×3 map, grid 101, log level INFO
to a file) on a DDS domain of its own, discovery limited to this host (loopback only). This process publishes a
full scene (DELETEALL + 20 discs, every marker stamped with the publication time) on ``obstacles`` every 50 ms,
calls ``~/make_plan`` every 100 ms (a different start and goal each time, on the left and right edges), and
records ``plan`` and ``diagnostics``. Checked and reported:

- latency: ``latency_ms`` of each plan's diagnostics (from the message's stamp to the plan's publication); of it,
  this process's own share: from the stamp to the return of its ``publish()`` (``publisher_stamp_to_sent_ms``);
- stale plans: ``input_seq != inputs_accepted`` (a newer input had been accepted when the plan started); also,
  measured from outside, plans whose input is older than the input of an earlier plan;
- colliding plans: every published plan (paired with its diagnostics by ``plan_stamp``) against the discs of
  the very message its ``input_stamp`` names (exact clearance, no tolerance); ``~/make_plan`` answers against
  the discs of the revision they name;
- class changes ("flips"): consecutive plans of the node that pass some disc of the later scene on different
  sides (``core.plan.homotopy.same_class``), and the node's own ``homotopy`` counts;
- CPU: the node process's CPU time (user + system, /proc) over the wall time of the stream; RSS at the start,
  the end and the maximum (sampled every 0.5 s);
- ``~/make_plan`` round trips p50 / p99 and failures (no answer within 5 s, or an empty plan).

``--quick``: 10 s. Writes docs/results/stream_load.json and docs/results/stream_load.md (not with --quick or
--no-write). Nothing is asserted here: test/reliability/test_stream_load.py asserts the counts on a bounded run.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .ros_bench import REPO, _isolate, _rss_kib, _stop

START, GOAL = (-1.3, -1.3), (1.3, 1.3)
BOUNDS = (-1.5, 1.5, -1.5, 1.5)
BOX = 1.1              # the discs move inside [-BOX, BOX]²: the start, the goal and make_plan's edges stay free
RESULTS = REPO / 'docs' / 'results'


# ------------------------------------------------------------------------------ the stream (shared with tests)
class MovingDiscs:
    """``n`` discs (r 0.06..0.12 m) moving at 0.2..0.5 m/s inside [-box, box]², reflected at its walls; ``step``
    advances them by 1/rate s and returns the scene (n, 3)."""

    def __init__(self, n: int = 20, seed: int = 0, rate: float = 20.0, box: float = BOX):
        rng = np.random.default_rng(seed)
        self.r = rng.uniform(0.06, 0.12, n)
        self.pos = np.column_stack([rng.uniform(-box + self.r, box - self.r), rng.uniform(-box + self.r, box - self.r)])
        angle, speed = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.2, 0.5, n)
        self.vel = np.column_stack([np.cos(angle), np.sin(angle)]) * speed[:, None]
        self.dt, self.box = 1.0 / rate, box

    def scene(self) -> np.ndarray:
        return np.column_stack([self.pos, self.r])

    def step(self) -> np.ndarray:
        self.pos = self.pos + self.vel * self.dt
        lim = self.box - self.r
        for d in range(2):
            over, under = self.pos[:, d] > lim, self.pos[:, d] < -lim
            self.pos[over, d] = 2 * lim[over] - self.pos[over, d]
            self.pos[under, d] = -2 * lim[under] - self.pos[under, d]
            self.vel[over | under, d] *= -1
        return self.scene()


def make_plan_request_points(i: int) -> tuple[tuple, tuple]:
    """The i-th ~/make_plan query: a start on the left edge and a goal on the right one, distinct for i < 1200
    (also in the 6 significant digits of the diagnostics' ``start``), outside the discs' box."""
    k = i % 1200
    return (-1.3, round(-1.3 + 0.0021 * k, 4)), (1.3, round(1.3 - 0.0021 * k, 4))


def pair_plans(diags: list[dict], plans: list) -> tuple[list, int]:
    """The node's answers on ``plan`` as (diagnostics values, path (N, 2)) pairs, matched by ``plan_stamp``;
    ``diags`` are diagnostics values dicts, ``plans`` nav_msgs/Path messages or their ``plan_record``s. Returns
    (pairs, unpaired diagnostics of answers that were published on ``plan``)."""
    by_stamp = dict(p if isinstance(p, tuple) else plan_record(p) for p in plans)
    pairs, unpaired = [], 0
    for d in diags:
        if 'plan_stamp' not in d:
            continue
        p = by_stamp.get(int(d['plan_stamp']))
        if p is None:
            unpaired += 1
        else:
            pairs.append((d, p))
    return pairs, unpaired


def plan_record(msg) -> tuple[int, np.ndarray]:
    """A nav_msgs/Path as (header stamp ns, waypoints (N, 2)): what the load client keeps of each plan, so that it
    does not hold ~60 pose messages per plan (a growing heap makes its own full garbage collections slower and
    slower: 65 ms after 30 s, delaying the stream it publishes)."""
    from metric_planner_ros.ros import conversions as conv
    from metric_planner_ros.ros.stream import stamp_to_ns
    return stamp_to_ns(msg.header.stamp), conv.path_from_msg(msg)


def check_stream(pairs: list, discs_by_stamp: dict) -> dict:
    """Counts over the node's own plans of ``obstacles`` inputs (pairs from ``pair_plans``), each checked
    against the discs of the message its ``input_stamp`` names (``discs_by_stamp``: stamp ns -> (N, 3))."""
    from metric_planner_ros.core.plan.homotopy import same_class
    from metric_planner_ros.core.world.geometry import polyline_clearance
    own = [(d, p) for d, p in pairs if d['source'] == 'obstacles']
    out = {'plans': len(own), 'succeeded': 0, 'failed': {}, 'stale': 0, 'older_than_a_previous_plan': 0,
           'unknown_input': 0, 'colliding': 0, 'min_clearance': float('inf'), 'class_changes': 0, 'homotopy': {},
           'latency_ms': [], 'plan_ms': [], 'wait_ms': [], 'skipped_revisions': 0, 'revisions': []}
    newest, prev = -1, None
    for d, path in own:
        out['latency_ms'].append(float(d['latency_ms']))
        wall = float(d.get('time_wall_ms', d.get('time_total_ms', 'nan')))
        out['plan_ms'].append(wall)
        out['wait_ms'].append(float(d['latency_ms']) - wall)
        out['skipped_revisions'] += int(d['skipped_revisions'])
        out['revisions'].append(int(d['scene_revision']))
        out['homotopy'][d.get('homotopy', '')] = out['homotopy'].get(d.get('homotopy', ''), 0) + 1
        if d['input_seq'] != d['inputs_accepted']:
            out['stale'] += 1
        stamp = int(d['input_stamp'])
        if stamp < newest:
            out['older_than_a_previous_plan'] += 1
        newest = max(newest, stamp)
        discs = discs_by_stamp.get(stamp)
        if discs is None:
            out['unknown_input'] += 1
            continue
        if d['success'] != 'true' or len(path) == 0:
            out['failed'][d['reason']] = out['failed'].get(d['reason'], 0) + 1
            prev = None
            continue
        out['succeeded'] += 1
        clearance = polyline_clearance(path, discs)
        out['min_clearance'] = min(out['min_clearance'], float(clearance))
        if clearance <= 0:
            out['colliding'] += 1
        if prev is not None and np.allclose(prev[[0, -1]], path[[0, -1]]) and not same_class(prev, path, discs):
            out['class_changes'] += 1
        prev = path
    return out


def percentiles(xs, qs=(50, 90, 99, 100)) -> dict:
    xs = [x for x in xs if np.isfinite(x)]
    names = {50: 'p50', 90: 'p90', 99: 'p99', 100: 'max'}
    return {names[q]: (round(float(np.percentile(xs, q)), 1) if xs else None) for q in qs}


# ------------------------------------------------------------------------------ the node process
def _cpu_seconds(pid: int) -> float:
    fields = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')       # utime + stime


def _node(scene_file: str, grid: int, switch_margin: float, log_path: str, field_stride: int = 5):
    cmd = [sys.executable, '-m', 'metric_planner_ros.ros.node', '--ros-args', '-p', f'grid_size:={grid}',
           '-p', f'default_scene:={scene_file}', '-p', f'switch_margin:={switch_margin}',
           '-p', f'field_stride:={field_stride}']
    log = open(log_path, 'w')
    return subprocess.Popen(cmd, cwd=str(REPO), stdout=log, stderr=subprocess.STDOUT), log


def _scene_file(directory: str, discs: np.ndarray) -> str:
    path = Path(directory) / 'stream_load.yaml'
    rows = ''.join(f'  - [{x:.6f}, {y:.6f}, {r:.6f}]\n' for x, y, r in discs)
    path.write_text(f'name: stream_load\nbounds: {list(BOUNDS)}\nstart: {list(START)}\ngoal: {list(GOAL)}\n'
                    f'obstacles:\n{rows}')
    return str(path)


def run(duration: float = 60.0, discs: int = 20, rate: float = 20.0, plan_rate: float = 10.0, grid: int = 101,
        switch_margin: float = 0.05, seed: int = 0, field_stride: int = 5, log=print) -> dict:
    domain = _isolate()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Path as PathMsg
    from nav_msgs.srv import GetPlan
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    from metric_planner_ros.core.world.geometry import polyline_clearance
    from metric_planner_ros.ros import conversions as conv

    stream = MovingDiscs(discs, seed, rate)
    tmp = tempfile.mkdtemp(prefix='stream_load_')
    node_log = os.path.join(tmp, 'node.log')
    proc, log_file = _node(_scene_file(tmp, stream.scene()), grid, switch_margin, node_log, field_stride)
    from metric_planner_ros.ros.shutdown import SWITCH_INTERVAL, freeze_startup_objects
    sys.setswitchinterval(SWITCH_INTERVAL)     # this process is a ROS client too: as the node (ros/shutdown.py)
    rclpy.init()
    client_node = rclpy.create_node('bench_stream_load')
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(client_node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    try:
        diags, plans, lock = [], [], threading.Lock()
        hist = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def on_diag(msg):
            with lock:
                diags.append({kv.key: kv.value for kv in msg.status[0].values})
        client_node.create_subscription(PathMsg, 'plan', lambda msg: plans.append(plan_record(msg)), hist)
        client_node.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 1000)
        pub = client_node.create_publisher(MarkerArray, 'obstacles', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
        service = client_node.create_client(GetPlan, '/metric_planner/make_plan')
        spin.start()
        deadline = time.monotonic() + 180
        while not (service.service_is_ready() and pub.get_subscription_count() > 0 and plans):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f'the node did not come up (see {node_log})')
            time.sleep(0.05)
        time.sleep(1.0)                                  # the start-up field is out: the node is idle
        log(f'domain {domain}; node pid {proc.pid} up; {discs} discs at {rate:g} Hz and make_plan at '
            f'{plan_rate:g} Hz for {duration:g} s (grid {grid}, switch_margin {switch_margin})')

        discs_by_stamp: dict[int, np.ndarray] = {}
        publish_ms: list[float] = []        # this process: from a message's stamp to the return of its publish()
        freeze_startup_objects()             # as the node does: no full collection pauses this client either
        calls: list[dict] = []
        rss = [_rss_kib(proc.pid)]
        stop = threading.Event()

        def publish():
            n = int(round(duration * rate))
            t0 = time.monotonic()
            for k in range(n):
                scene = stream.step()
                stamp = client_node.get_clock().now()
                discs_by_stamp[stamp.nanoseconds] = scene
                pub.publish(conv.discs_to_marker_array(scene, 'map', stamp.to_msg(), ns='load'))
                publish_ms.append((client_node.get_clock().now().nanoseconds - stamp.nanoseconds) / 1e6)
                pause = t0 + (k + 1) / rate - time.monotonic()
                if pause > 0:
                    time.sleep(pause)

        def query():
            t0, i = time.monotonic(), 0
            while not stop.is_set():
                start, goal = make_plan_request_points(i)
                call = {'i': i, 'start': start, 'goal': goal, 'sent': time.perf_counter(), 'ms': None, 'path': None}
                calls.append(call)

                def done(f, call=call):
                    call['ms'] = (time.perf_counter() - call['sent']) * 1e3
                    call['path'] = conv.path_from_msg(f.result().plan)
                service.call_async(GetPlan.Request(start=conv.xy_to_pose_stamped(*start, 'map'),
                                                   goal=conv.xy_to_pose_stamped(*goal, 'map'))).add_done_callback(done)
                i += 1
                pause = t0 + i / plan_rate - time.monotonic()
                if pause > 0:
                    stop.wait(pause)

        def sample():
            while not stop.is_set():
                rss.append(_rss_kib(proc.pid))
                stop.wait(0.5)

        cpu0, wall0, own0 = _cpu_seconds(proc.pid), time.monotonic(), time.process_time()
        threads = [threading.Thread(target=f, daemon=True) for f in (query, sample)]
        for t in threads:
            t.start()
        publish()
        stop.set()
        for t in threads:
            t.join(timeout=10)
        wall = time.monotonic() - wall0
        cpu = _cpu_seconds(proc.pid) - cpu0
        own = time.process_time() - own0              # this process: the stream's publisher and its clients
        settle = time.monotonic() + 10                     # the last answers
        while time.monotonic() < settle and not (all(c['ms'] is not None for c in calls)
                                                 and _last_input_planned(diags, lock, discs_by_stamp)):
            time.sleep(0.05)
        time.sleep(0.5)
        rss.append(_rss_kib(proc.pid))
        alive = proc.poll() is None

        with lock:
            diag_list = list(diags)
        pairs, unpaired = pair_plans(diag_list, list(plans))
        stream_figs = check_stream(pairs, discs_by_stamp)
        # ~/make_plan: its diagnostics by start; the revision's discs from the stream plan that committed it
        rev_discs = {int(d['scene_revision']): discs_by_stamp.get(int(d['input_stamp'])) for d in diag_list
                     if d['source'] == 'obstacles' and d['reason'] not in ('INVALID_INPUT', 'LIMIT_EXCEEDED')}
        mp_diag = {d['start']: d for d in diag_list if d['source'] == 'make_plan'}
        answered = [c for c in calls if c['ms'] is not None]
        empty = [c for c in answered if len(c['path']) == 0]
        mp_colliding, mp_checked, mp_reasons = 0, 0, {}
        for c in answered:
            d = mp_diag.get(conv.format_xy(c['start']))
            if d is None:
                continue
            if len(c['path']) == 0:
                mp_reasons[d['reason']] = mp_reasons.get(d['reason'], 0) + 1
                continue
            ds = rev_discs.get(int(d['scene_revision']))
            if ds is not None:
                mp_checked += 1
                mp_colliding += int(polyline_clearance(c['path'], ds) <= 0)
        own_diags = [d for d in diag_list if d['source'] == 'obstacles']
        accepted = max((int(d['inputs_accepted']) for d in own_diags if 'inputs_accepted' in d), default=0)
        published = len(discs_by_stamp)
        figures = {
            'duration_s': duration, 'wall_s': round(wall, 2), 'discs': discs, 'rate_hz': rate,
            'make_plan_rate_hz': plan_rate, 'grid_size': grid, 'switch_margin': switch_margin, 'seed': seed,
            'field_stride': field_stride,
            'messages_published': published, 'inputs_accepted_by_the_node': accepted,
            'plans': stream_figs['plans'], 'plans_succeeded': stream_figs['succeeded'],
            'plans_failed': stream_figs['failed'], 'skipped_revisions': stream_figs['skipped_revisions'],
            'plan_diagnostics_without_their_plan': unpaired,
            'latency_ms': percentiles(stream_figs['latency_ms']),
            'plan_wall_ms': percentiles(stream_figs['plan_ms']),
            'slowest_plans': [{'plan': int(i), 'of': len(stream_figs['latency_ms']),
                               'latency_ms': round(stream_figs['latency_ms'][i], 1),
                               'plan_ms': round(stream_figs['plan_ms'][i], 1)}
                              for i in np.argsort(stream_figs['latency_ms'])[::-1][:5]],
            'latency_minus_plan_ms': percentiles(stream_figs['wait_ms']),
            'publisher_stamp_to_sent_ms': percentiles(publish_ms),
            'stale_plans': stream_figs['stale'],
            'plans_on_an_older_input_than_a_previous_plan': stream_figs['older_than_a_previous_plan'],
            'plans_of_an_unknown_input': stream_figs['unknown_input'],
            'colliding_plans': stream_figs['colliding'],
            'min_clearance_m': round(stream_figs['min_clearance'], 4),
            'class_changes': stream_figs['class_changes'], 'homotopy': stream_figs['homotopy'],
            'cpu': {'node_cpu_s': round(cpu, 2), 'fraction_of_one_core': round(cpu / wall, 3),
                    'bench_client_fraction_of_one_core': round(own / wall, 3)},
            'rss_mib': {'start': round(rss[0] / 1024, 1), 'end': round(rss[-1] / 1024, 1),
                        'max': round(max(rss) / 1024, 1), 'growth': round((rss[-1] - rss[0]) / 1024, 1)},
            'make_plan': {'calls': len(calls), 'answered': len(answered), 'no_answer': len(calls) - len(answered),
                          'empty_plans': len(empty), 'empty_reasons': mp_reasons,
                          'round_trip_ms': percentiles([c['ms'] for c in answered]),
                          'in_node_ms': percentiles([float(d['latency_ms']) for d in mp_diag.values()]),
                          'planning_ms': percentiles([float(d['time_wall_ms']) for d in mp_diag.values()
                                                      if 'time_wall_ms' in d]),
                          'checked_against_their_revision': mp_checked, 'colliding': mp_colliding},
            'node_alive_at_end': alive,
        }
        errors = [line for line in open(node_log, errors='replace') if '[ERROR]' in line or 'Traceback' in line]
        figures['node_errors_logged'] = len(errors)
        log(json.dumps(figures, indent=1))
        return figures
    finally:
        executor.shutdown(timeout_sec=5.0)
        client_node.destroy_node()
        rclpy.try_shutdown()
        _stop(proc)
        log_file.close()


def _last_input_planned(diags, lock, discs_by_stamp) -> bool:
    with lock:
        last = next((d for d in reversed(diags) if d['source'] == 'obstacles'), None)
    return last is not None and discs_by_stamp and int(last.get('input_stamp', -1)) == max(discs_by_stamp)


# ------------------------------------------------------------------------------ report
def markdown(figs: dict, command: str, machine: dict) -> str:
    lat, mp, cpu, rss = figs['latency_ms'], figs['make_plan'], figs['cpu'], figs['rss_mib']
    pub = figs.get('publisher_stamp_to_sent_ms') or {'p50': None, 'p99': None, 'max': None}
    naive = figs.get('naive')
    ok = lambda b: 'met' if b else '**missed**'
    lines = [
        '## Moving obstacles at 20 Hz (issue 13)', '',
        f'`{command}` — {machine["date"]}, commit `{machine["commit"]}`, {machine["cpu"]} ({machine["cores"]} cores), '
        f'load average at start {machine["load_average_at_start"]}.', '',
        f'The node in its own process (3×3 map, grid {figs["grid_size"]}, `switch_margin` {figs["switch_margin"]}, '
        f'log level INFO to a file), {figs["discs"]} discs moving at 0.2–0.5 m/s published as one MarkerArray '
        f'(DELETEALL + discs) every {1000 / figs["rate_hz"]:.0f} ms for {figs["duration_s"]:g} s, and '
        f'`~/make_plan` every {1000 / figs["make_plan_rate_hz"]:.0f} ms (another start and goal each time), loopback '
        f'only. Every published plan is paired with its diagnostics (`plan_stamp`) and checked against the discs '
        f'of the message its `input_stamp` names.', '',
        '| | figure | target |', '|---|---|---|',
        f'| messages published / accepted by the node | {figs["messages_published"]} / '
        f'{figs["inputs_accepted_by_the_node"]} | |',
        f'| plans (skipped as superseded) | {figs["plans"]} ({figs["skipped_revisions"]}) | |',
        f'| latency input → plan, p50 / p90 / p99 / max | {lat["p50"]} / {lat["p90"]} / {lat["p99"]} / {lat["max"]} ms '
        f'| p99 ≤ 50 ms: {ok(lat["p99"] is not None and lat["p99"] <= 50)} |',
        f'| of it, this publisher: stamp → its `publish()` returned, p50 / p99 / max | '
        f'{pub["p50"]} / {pub["p99"]} / {pub["max"]} ms | |',
        f'| stale plans (`input_seq` ≠ `inputs_accepted`) | {figs["stale_plans"]} | 0: {ok(figs["stale_plans"] == 0)} |',
        f'| plans on an older input than an earlier plan | {figs["plans_on_an_older_input_than_a_previous_plan"]} | |',
        f'| plans colliding with the revision they name | {figs["colliding_plans"]} (min clearance '
        f'{figs["min_clearance_m"]} m) | 0: {ok(figs["colliding_plans"] == 0)} |',
        f'| failed plans | {sum(figs["plans_failed"].values())} {figs["plans_failed"] or ""} | |',
        f'| class changes between consecutive plans (`homotopy` counts) | {figs["class_changes"]} '
        f'({", ".join(f"{k} {v}" for k, v in sorted(figs["homotopy"].items()))}) | |',
    ]
    if naive:
        lines.append(f'| the same stream, naive replanner (`switch_margin` 0): class changes, p99 latency | '
                     f'{naive["class_changes"]}, {naive["latency_ms"]["p99"]} ms | |')
    lines += [
        f'| node CPU (process CPU time / wall) | {cpu["fraction_of_one_core"]:.2f} of one core | |',
        f'| node RSS start / end / max | {rss["start"]} / {rss["end"]} / {rss["max"]} MiB (growth {rss["growth"]}) | |',
        f'| `~/make_plan` round trip p50 / p99 / max | {mp["round_trip_ms"]["p50"]} / {mp["round_trip_ms"]["p99"]} / '
        f'{mp["round_trip_ms"]["max"]} ms ({mp["calls"]} calls) | |',
        f'| `~/make_plan` in the node (request received → answer), p50 / p99; of it planning p50 / p99 | '
        f'{mp["in_node_ms"]["p50"]} / {mp["in_node_ms"]["p99"]} ms; {mp["planning_ms"]["p50"]} / '
        f'{mp["planning_ms"]["p99"]} ms | |\n'
        f'| `~/make_plan` failures (no answer, empty plan), colliding | {mp["no_answer"]}, {mp["empty_plans"]} '
        f'{mp["empty_reasons"] or ""}, {mp["colliding"]} of {mp["checked_against_their_revision"]} | |',
        f'| errors in the node log | {figs["node_errors_logged"]} | |', '',
        'The crossing scenario (≤ 1 flip) is a test, `test/ros/test_ros_replanning.py`; see docs/RELIABILITY.md.', '']
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m bench.stream_load', description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0, help='seconds of stream (default 60)')
    ap.add_argument('--quick', action='store_true', help='10 s, nothing written')
    ap.add_argument('--switch-margin', type=float, default=0.05)
    ap.add_argument('--field-stride', type=int, default=5, help='the node\'s field_stride (default 5, its own)')
    ap.add_argument('--naive', action='store_true', help='also run the same stream with switch_margin 0')
    ap.add_argument('--discs', type=int, default=20, help='moving discs (default 20, the issue\'s)')
    ap.add_argument('--grid', type=int, default=101, help='the node\'s grid_size (default 101)')
    ap.add_argument('--no-write', action='store_true')
    opts = ap.parse_args(argv)
    duration = 10.0 if opts.quick else opts.duration
    from .machine import info
    machine = info()
    figs = run(duration, discs=opts.discs, grid=opts.grid, switch_margin=opts.switch_margin,
               field_stride=opts.field_stride)
    if opts.naive:
        naive = run(duration, discs=opts.discs, grid=opts.grid, switch_margin=0.0, field_stride=opts.field_stride)
        figs['naive'] = {k: naive[k] for k in ('class_changes', 'homotopy', 'latency_ms', 'stale_plans',
                                               'colliding_plans', 'plans')}
    if not (opts.quick or opts.no_write):
        command = 'python -m bench.stream_load' + ''.join(f' {a}' for a in (argv if argv is not None else sys.argv[1:]))
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / 'stream_load.json').write_text(json.dumps({'command': command, 'machine': machine, **figs},
                                                             indent=1) + '\n')
        (RESULTS / 'stream_load.md').write_text(markdown(figs, command, machine))
        print(f'-> {RESULTS / "stream_load.json"}, {RESULTS / "stream_load.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
