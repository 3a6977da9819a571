"""How much one 50,000-marker MarkerArray delays the node's next ``~/make_plan`` round trips.

    python -m bench.oversize [--tries 7] [--markers 50000] [--window 2.0] [--source DIR]

The node runs as its own process (``python -m metric_planner_ros.ros.node``, grid 41) on a DDS
domain of its own, discovery limited to this host; this process publishes the message (serialized
once beforehand, published as bytes, so our own serialisation is not timed) and calls
``~/make_plan`` on the node's own scene. Per try: the baseline is the median of 5 round trips;
then the message is published and ``~/make_plan`` is called back to back for ``--window``
seconds; the try's delay is the slowest round trip of the window minus the baseline. Printed: each
try, and the median over tries. ``--source DIR`` runs the node from another source tree (e.g. a
``git archive`` of an older commit) to compare. Also printed: what deserialising the message costs
in this process, the stall the node had when it deserialised oversized input before refusing it.
Timing only: nothing here is asserted.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from .measure import median
from .ros_bench import REPO, _Client, _isolate, _stop


def _node(source: str, grid: int):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([source] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    cmd = [sys.executable, "-m", "metric_planner_ros.ros.node", "--ros-args", "-p", f"grid_size:={grid}",
           "-p", "field_stride:=8", "--log-level", "warn"]
    return subprocess.Popen(cmd, env=env, cwd=source, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _big(n: int):
    from metric_planner_ros.ros import conversions as conv
    return conv.discs_to_marker_array(np.column_stack([np.linspace(-1.4, 1.4, n), np.zeros(n), np.full(n, 0.01)]),
                                      "map", ns="huge")


def run(tries: int, markers: int, window: float, source: str, grid: int = 41, log=print) -> dict:
    domain = _isolate()
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    data = serialize_message(_big(markers))
    t0 = time.perf_counter()
    deserialize_message(data, MarkerArray)
    deserialise_ms = (time.perf_counter() - t0) * 1e3
    log(f"domain {domain}; {markers} markers = {len(data)} bytes serialized; deserialising it here takes "
        f"{deserialise_ms:.0f} ms; node from {source}")
    proc = _node(source, grid)
    rclpy.init()
    client = None
    try:
        client = _Client(rclpy, "bench_oversize_client")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        pub = client.node.create_publisher(MarkerArray, "obstacles", qos)
        client.wait_ready(timeout=120.0)
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        req = client.request((-1.0, -1.0), (1.0, 1.0))
        for _ in range(10):
            client.call(req)
        delays, baselines, worst = [], [], []
        for i in range(tries):
            base = median([client.call(req)[1] for _ in range(5)])
            pub.publish(data)
            start, rts = time.perf_counter(), []
            while time.perf_counter() - start < window:
                rts.append(client.call(req)[1])
            baselines.append(base)
            worst.append(max(rts))
            delays.append(max(rts) - base)
            log(f"  try {i + 1}: baseline {base:.1f} ms, slowest of {len(rts)} round trips after the message "
                f"{max(rts):.1f} ms, delay {delays[-1]:.1f} ms")
            time.sleep(0.5)
        out = {"markers": markers, "bytes": len(data), "deserialise_ms": deserialise_ms, "tries": tries,
               "baseline_ms": median(baselines), "slowest_ms": median(worst), "delay_ms": median(delays)}
        log(f"median over {tries} tries: baseline {out['baseline_ms']:.1f} ms, slowest {out['slowest_ms']:.1f} ms, "
            f"delay {out['delay_ms']:.1f} ms")
        return out
    finally:
        if client is not None:
            client.close()
        _stop(proc)
        rclpy.try_shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.oversize", description=__doc__.splitlines()[0])
    ap.add_argument("--tries", type=int, default=7)
    ap.add_argument("--markers", type=int, default=50_000)
    ap.add_argument("--window", type=float, default=2.0, help="seconds of make_plan calls after each message")
    ap.add_argument("--source", default=str(REPO), help="source tree the node runs from (default: this one)")
    opts = ap.parse_args(argv)
    run(opts.tries, opts.markers, opts.window, os.path.abspath(opts.source))
    return 0


if __name__ == "__main__":
    sys.exit(main())
