"""The README's Nav2-costmap table: preparing and updating a costmap the way a running node does.

    python -m bench.costmap_prep [--sizes 400,2000] [--reps 3] [--markdown FILE] [--json FILE]

Per generated map (``research.maps.generate(kind, 1, width=n, height=n)``, rooms and warehouse), its Nav2 costmap
(``core.world.costmap.with_inflation``, robot radius 0.22 m, Nav2's default inflation) is published as the
``nav_msgs/OccupancyGrid`` nav2_costmap_2d sends, and then:

* *converted*: ``ros.conversions.costmap_grid_to_map`` of that message (the node's subscription);
* *full preparation*: the node's ``MapPreparation.prepared`` on it from nothing (median of ``--reps``);
* *static*: the same map as a static map (``world: map``: the node inflates it itself), the same way;
* *update*: a 0.3 m obstacle in the open moves 0.1 m per costmap, 3 times; each new costmap is converted and given
  to the held preparation, which the core updates in place (``MetricPlanner.update_map``). The figure is the time
  of ``prepared`` for each move, and the column says whether each was an update or a full preparation.

The planner is the shipped model with the node's default options (``robot_radius`` 0.22 m), after one
preparation of a tiny map (the map kernels loaded, as a node has after its first map). Wall times.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from bench.machine import info
from bench.measure import median

KINDS = ("rooms", "warehouse")
ROBOT = 0.22
OBSTACLE, STEP, MOVES = 0.15, 0.1, 3     # m: the moving obstacle's radius and step, and how many moves


class _Quiet:
    def info(self, *_):
        pass

    warning = warn = error = info


def _costmap_msg(m):
    from metric_planner_ros.core.world.costmap import with_inflation
    from metric_planner_ros.ros.conversions import costmap_to_occupancy_grid
    return costmap_to_occupancy_grid(with_inflation(m, ROBOT), "map")


def _with_obstacle(m, centre):
    """``m`` with the cells whose centres lie within OBSTACLE of ``centre`` occupied (100)."""
    occ = np.array(m.occupancy, copy=True)
    ys = m.origin[1] + (np.arange(m.height) + 0.5) * m.resolution
    xs = m.origin[0] + (np.arange(m.width) + 0.5) * m.resolution
    occ[np.hypot(xs[None] - centre[0], ys[:, None] - centre[1]) <= OBSTACLE] = 100
    return m.with_(occupancy=occ)


def _open_spot(m):
    """The free cell farthest from every blocked cell (its centre), where the obstacle starts."""
    from scipy.ndimage import distance_transform_edt
    d = distance_transform_edt(~m.blocked)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return np.array(m.map_to_world(j, i), float), float(d[i, j] * m.resolution)


def run_map(kind: str, n: int, planner, cfg: dict, reps: int, log=print) -> dict:
    from metric_planner_ros.core.research import maps
    from metric_planner_ros.ros.conversions import costmap_grid_to_map, occupancy_grid_to_map
    from metric_planner_ros.ros.conversions import map_to_occupancy_grid
    from metric_planner_ros.ros.map_planning import MapPreparation
    m = maps.generate(kind, 1, width=n, height=n)
    cells = n * n
    msg = _costmap_msg(m)
    conv = []
    for _ in range(reps):
        t0 = time.perf_counter()
        cm = costmap_grid_to_map(msg, "map", cells)
        conv.append((time.perf_counter() - t0) * 1e3)

    def prepare(world):
        mp = MapPreparation()
        t0 = time.perf_counter()
        prep = mp.prepared(planner, 0, cfg, world, [], _Quiet())
        return (time.perf_counter() - t0) * 1e3, mp, prep

    full = []
    for _ in range(reps):
        ms, mp, prep = prepare(cm)
        full.append(ms)
        del mp, prep
    static_map = occupancy_grid_to_map(map_to_occupancy_grid(m, "map"), "map", cells)
    static = []
    for _ in range(reps):
        ms, mp, prep = prepare(static_map)
        static.append(ms)
        del mp, prep
    centre, room = _open_spot(m)
    ms, mp, prep = prepare(costmap_grid_to_map(_costmap_msg(_with_obstacle(m, centre)), "map", cells))
    moves = []
    for k in range(1, MOVES + 1):
        moved = costmap_grid_to_map(_costmap_msg(_with_obstacle(m, centre + [k * STEP, 0.0])), "map", cells)
        before = mp.updates
        t0 = time.perf_counter()
        mp.prepared(planner, 0, cfg, moved, [], _Quiet())
        moves.append({"ms": (time.perf_counter() - t0) * 1e3, "update": mp.updates > before})
    row = {"kind": kind, "cells": [n, n], "discs": int(len(prep.discs)), "converted_ms": median(conv),
           "full_ms": median(full), "full_all_ms": full, "static_ms": median(static), "static_all_ms": static,
           "obstacle_room_m": room, "moves": moves}
    log(f"  {kind} {n}x{n}: converted {row['converted_ms']:.0f} ms, full {row['full_ms'] / 1e3:.2f} s, "
        f"static {row['static_ms'] / 1e3:.2f} s, moves {[round(v['ms']) for v in moves]} ms "
        f"({sum(v['update'] for v in moves)}/{MOVES} updates)")
    return row


def markdown(res: dict) -> str:
    lines = [f"Generated by `{res['command']}` on {res['meta']['date']} (commit `{res['meta'].get('commit', '?')}`, "
             f"load average at start {res['meta'].get('load_average_at_start')}).", "",
             "| costmap | cells | converted | full preparation (median of {r}) | the same map static (`world: map`) "
             "| update ({m} moves) |".format(r=res["reps"], m=MOVES), "|---|---|---|---|---|---|"]
    for row in res["maps"]:
        mv = [v["ms"] for v in row["moves"]]
        kind = "updates" if all(v["update"] for v in row["moves"]) else \
            f"{sum(v['update'] for v in row['moves'])}/{MOVES} updates"
        lines.append(f"| {row['kind']} | {row['cells'][0]} × {row['cells'][1]} | {row['converted_ms']:.0f} ms | "
                     f"{row['full_ms'] / 1e3:.2f} s | {row['static_ms'] / 1e3:.2f} s | "
                     f"{min(mv):.0f}–{max(mv):.0f} ms ({kind}) |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="400,2000", help="map sides in cells, comma-separated (default 400,2000)")
    ap.add_argument("--reps", type=int, default=3, help="preparations per map for the medians (default 3)")
    ap.add_argument("--markdown", help="write the table here")
    ap.add_argument("--json", help="write every figure here")
    a = ap.parse_args(argv)
    try:
        import nav_msgs.msg  # noqa: F401 - the node's message; the ROS wheels (requirements-ros.txt) provide it
    except ImportError as e:
        print(f"bench.costmap_prep needs the ROS 2 Python messages (pip install -r requirements-ros.txt): {e}",
              file=sys.stderr)
        return 2
    sizes = [int(s) for s in a.sizes.split(",") if s.strip()]
    if a.reps < 1 or not sizes or min(sizes) < 16:
        ap.error("--reps must be >= 1 and every size >= 16")
    from metric_planner_ros.core.blas import single_threaded_blas
    from metric_planner_ros.ros.config import DEFAULTS, load_planner
    cfg = dict(DEFAULTS, robot_radius=ROBOT)     # the static map plans with it; a costmap has it in its cells
    planner = load_planner(cfg)
    res = {"meta": info(), "command": "python -m bench.costmap_prep " + " ".join(argv if argv is not None else
                                                                                 sys.argv[1:]),
           "reps": a.reps, "robot_radius": ROBOT, "maps": []}
    with single_threaded_blas():
        run_map("rooms", 48, planner, cfg, 1, log=lambda *_: None)      # loads the map kernels (a node's first map)
        for n in sizes:
            for kind in KINDS:
                res["maps"].append(run_map(kind, n, planner, cfg, a.reps))
    table = markdown(res)
    print(table)
    if a.markdown:
        Path(a.markdown).write_text(table)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
