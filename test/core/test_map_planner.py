"""Planning on real maps (issue 12): the Nav2 sandbox map and generated maps, reasons, reuse across goals, the CLI.

Every returned path is checked here against the blocked cells with an independent dense test (points every
1 mm against the squares grown by the robot radius), not only with the planner's own verification."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from metric_planner_ros.core import MetricPlanner
from metric_planner_ros.core.cli import load_queries
from metric_planner_ros.core.metric.field import TILE
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig
from metric_planner_ros.core.research import maps
from metric_planner_ros.core.world.occupancy import OccupancyMap, load_map

SANDBOX = Path(__file__).resolve().parents[2] / "config" / "maps" / "tb3_sandbox.yaml"   # shipped with the repository
ROBOT = 0.2


def invariant_planner(**opts):
    torch.manual_seed(0)
    cfg = ModelConfig(features="local", goal="local", amplitude="exp", h_max=40.0)
    return MetricPlanner(MetricNet(cfg), **opts)


@pytest.fixture(scope="module")
def sandbox():
    return load_map(SANDBOX)


@pytest.fixture(scope="module", params=["shipped", "invariant"])
def planner(request):
    return MetricPlanner.load() if request.param == "shipped" else invariant_planner()


@pytest.fixture(scope="module")
def prepared(planner, sandbox):
    return planner.prepare_map(sandbox, robot_radius=ROBOT)


def dense_clearance_ok(path, m: OccupancyMap, robot_radius: float) -> bool:
    """No point of the polyline (sampled every 1 mm) lies within robot_radius of a blocked cell's square."""
    pts = np.concatenate([np.linspace(a, b, max(2, int(math.ceil(np.hypot(*(b - a)) / 1e-3)) + 1))
                          for a, b in zip(path[:-1], path[1:])])
    ox, oy = m.origin[:2]
    res = m.resolution
    reach = int(math.ceil(robot_radius / res)) + 1
    ci = np.floor((pts[:, 1] - oy) / res).astype(int)
    cj = np.floor((pts[:, 0] - ox) / res).astype(int)
    blocked = np.pad(m.blocked, reach + 1, constant_values=False)
    for di in range(-reach, reach + 1):
        for dj in range(-reach, reach + 1):
            i, j = ci + di, cj + dj
            hit = blocked[i + reach + 1, j + reach + 1]
            if not hit.any():
                continue
            x0, y0 = ox + j[hit] * res, oy + i[hit] * res
            p = pts[hit]
            dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - (x0 + res)), 0.0)
            dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - (y0 + res)), 0.0)
            if np.any(np.hypot(dx, dy) <= robot_radius):
                return False
    return True


def free_points(prep, rng, n):
    """n usable points in the largest connected region of safe cells (so that paths between them exist)."""
    from scipy import ndimage
    from metric_planner_ros.core.plan.map_planner import _point_problem
    m = prep.map
    labels, count = ndimage.label(~prep.unsafe)
    biggest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:])) if count else 0
    free = np.argwhere(labels == biggest)
    out = []
    while len(out) < n:
        i, j = free[rng.integers(len(free))]
        p = np.array(m.map_to_world(j, i)) + rng.uniform(-0.4, 0.4, 2) * m.resolution
        if _point_problem(prep, p, "start") is None:
            out.append(p)
    return out


def test_sandbox_paths_are_collision_free_and_end_where_asked(prepared, sandbox, planner):
    rng = np.random.default_rng(1)
    pts = free_points(prepared, rng, 16)
    ok = 0
    for a, b in zip(pts[::2], pts[1::2]):
        r = planner.plan_map(prepared, a, b)
        if r.reason == "NO_VALID_PATH":           # a pocket the inflated walls cut off: then the goal is unreachable
            continue
        assert r.success, r.message
        ok += 1
        assert np.allclose(r.path[0], a) and np.allclose(r.path[-1], b)
        assert r.clearance > 0 and dense_clearance_ok(r.path, sandbox, ROBOT)
        assert r.length >= np.hypot(*(b - a)) - 1e-9
        assert r.cost > 0 and math.isfinite(r.cost)
    assert ok >= 5


def test_reasons_on_a_map(prepared, planner, sandbox):
    xmin, xmax, ymin, ymax = sandbox.bounds
    inside = free_points(prepared, np.random.default_rng(2), 1)[0]
    assert planner.plan_map(prepared, [xmax + 1, 0.0], inside).reason == "START_OUTSIDE_MAP"
    assert planner.plan_map(prepared, inside, [xmin - 1, 0.0]).reason == "GOAL_OUTSIDE_MAP"
    unknown = np.argwhere(sandbox.occupancy == -1)[0]
    u = np.array(sandbox.map_to_world(unknown[1], unknown[0]))
    assert planner.plan_map(prepared, u, inside).reason == "START_IN_UNKNOWN"
    assert planner.plan_map(prepared, inside, u).reason == "GOAL_IN_UNKNOWN"
    occ = np.argwhere(sandbox.occupancy == 100)
    wall = np.array(sandbox.map_to_world(occ[len(occ) // 2][1], occ[len(occ) // 2][0]))
    assert planner.plan_map(prepared, wall, inside).reason == "START_OCCUPIED"
    assert planner.plan_map(prepared, inside, wall).reason == "GOAL_OCCUPIED"
    assert planner.plan_map(prepared, [math.nan, 0.0], inside).reason == "INVALID_INPUT"
    for r in (planner.plan_map(prepared, wall, inside),):
        assert not r.success and len(r.path) == 0


def test_a_goal_near_a_wall_is_relaxed_within_the_tolerance(prepared, planner, sandbox):
    from metric_planner_ros.core.plan.map_planner import _point_problem
    rng = np.random.default_rng(3)
    start = free_points(prepared, rng, 1)[0]
    occ = np.argwhere(sandbox.occupancy == 100)
    for k in rng.permutation(len(occ))[:50]:
        g = np.array(sandbox.map_to_world(occ[k][1], occ[k][0]))
        r = planner.plan_map(prepared, start, g, goal_tolerance=0.6)
        if r.success:
            assert np.hypot(*(r.goal - g)) <= 0.6 + 1e-9 and _point_problem(prepared, r.goal, "goal") is None
            assert dense_clearance_ok(r.path, sandbox, ROBOT)
            return
    pytest.fail("no wall cell had a free point within 0.6 m")


def test_a_prepared_map_answers_a_goal_as_a_fresh_preparation_does():
    # the goal's windowed term is added in place and undone: after other queries, the same query gives the
    # same path as on a fresh preparation
    planner = invariant_planner()
    m = maps.generate("rooms", 3, width=160, height=120, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=0.1)
    assert prep.reusable
    pts = free_points(prep, np.random.default_rng(4), 8)
    first = [planner.plan_map(prep, pts[0], g) for g in pts[1:]]
    again = planner.plan_map(planner.prepare_map(m, robot_radius=0.1), pts[0], pts[3])
    assert first[2].success == again.success and np.array_equal(first[2].path, again.path)
    fresh = planner.prepare_map(m, robot_radius=0.1)
    for a, b in zip((prep.h, *prep.g), (fresh.h, *fresh.g)):     # the goal's term restored exactly
        assert np.array_equal(a, b)


def test_the_tiles_boxes_bound_their_points():
    # the goal term's tiles are found by their boxes (GoalTerm): each is its points' least and largest x and y
    planner = invariant_planner()
    m = maps.generate("blobs", 5, width=210, height=130, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=0.1)
    perm, _ = prep.lattice.tile_order(True, TILE)
    starts, ends = prep.tile_ranges
    pts = prep.lattice.half_points[perm]
    lo, hi = prep.tile_box
    assert len(starts) > 50
    assert np.array_equal(lo, np.minimum.reduceat(pts, starts, axis=0))
    assert np.array_equal(hi, np.maximum.reduceat(pts, starts, axis=0))


def test_extra_discs_are_obstacles_on_top_of_the_map(planner):
    m = OccupancyMap(np.zeros((60, 100), dtype=np.int8), 0.05, (0.0, 0.0, 0.0))
    plain = planner.prepare_map(m, robot_radius=0.1)
    r0 = planner.plan_map(plain, [0.5, 1.5], [4.5, 1.5])
    assert r0.success and r0.length < 4.0 * 1.01
    disc = np.array([[2.5, 1.5, 0.5]])
    with_disc = planner.prepare_map(m, robot_radius=0.1, extra_discs=disc)
    r1 = planner.plan_map(with_disc, [0.5, 1.5], [4.5, 1.5])
    assert r1.success and r1.length > 4.05
    d = np.hypot(*(np.linspace(r1.path[:-1], r1.path[1:], 50).reshape(-1, 2) - disc[0, :2]).T)
    assert d.min() > 0.6 - 1e-9                                  # disc radius + robot radius
    assert planner.plan_map(with_disc, [2.5, 1.5], [4.5, 1.5]).reason == "START_OCCUPIED"


@pytest.mark.parametrize("kind", ["rooms", "corridors", "warehouse", "blobs"])
def test_generated_maps(kind):
    planner = invariant_planner()
    m = maps.generate(kind, 1, width=200, height=140, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=0.15)
    pts = free_points(prep, np.random.default_rng(5), 8)
    done = 0
    for a, b in zip(pts[::2], pts[1::2]):
        r = planner.plan_map(prep, a, b)
        assert r.success or r.reason == "NO_VALID_PATH", r.message
        if r.success:
            done += 1
            assert dense_clearance_ok(r.path, m, 0.15)
    assert done >= 2


def test_queries_file_is_validated(tmp_path):
    f = tmp_path / "q.yaml"
    f.write_text("queries:\n  - {start: [0, 1], goal: [2.5, 3], id: 7}\n  - {start: [1, 1], goal: [2, 2]}\n")
    assert load_queries(str(f)) == [([0.0, 1.0], [2.5, 3.0]), ([1.0, 1.0], [2.0, 2.0])]
    for text, fld in (("queries: []\n", "non-empty"), ("queries:\n  - {start: [0, 1]}\n", "queries[0].goal"),
                      ("queries:\n  - {start: [0, .nan], goal: [1, 1]}\n", "queries[0].start"),
                      ("queries:\n  - 3\n", "queries[0]"), ("nope: 1\n", "expected")):
        f.write_text(text)
        with pytest.raises(ValueError, match=fld.replace("[", r"\[").replace("]", r"\]")):
            load_queries(str(f))


def test_cli_plans_on_a_map(tmp_path):
    q = tmp_path / "q.yaml"
    q.write_text("queries:\n  - {start: [-1.8, -0.5], goal: [1.8, 0.5]}\n  - {start: [-1.8, -0.5], goal: [50, 0]}\n")
    cmd = [sys.executable, "-m", "metric_planner_ros.core.cli", "plan", "--map", str(SANDBOX), "--robot-radius", "0.2"]
    out = subprocess.run(cmd + ["--queries", str(q), "--json"], capture_output=True, text=True, timeout=300)
    res = json.loads(out.stdout)["results"]
    assert [r["reason"] for r in res] == ["", "GOAL_OUTSIDE_MAP"] and out.returncode == 1
    for key in ("success", "collision_free", "reason", "cost", "length", "clearance", "time_ms", "path"):
        assert key in res[0]
    assert res[0]["time_ms"] >= res[0]["prepare_ms"] > 0 and res[1]["prepare_ms"] == 0.0
    one = subprocess.run(cmd + ["--start", "-1.8", "-0.5", "--goal", "1.8", "0.5", "--json"], capture_output=True,
                         text=True, timeout=300)
    single = json.loads(one.stdout)
    assert one.returncode == 0 and single["success"] and single["path"] == res[0]["path"]
    bad = subprocess.run(cmd + ["--queries", str(tmp_path / "missing.yaml")], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 2 and "not found" in bad.stderr


def _recording_smooth(monkeypatch):
    """The smoother calls of plan_map, as (the path it starts from, its guard margin, its result)."""
    from metric_planner_ros.core.plan import map_refine
    calls, real = [], map_refine.smooth

    def smooth(*a, **k):
        out = real(*a, **k)
        calls.append((a[2], a[6], out))
        return out
    monkeypatch.setattr(map_refine, "smooth", smooth)
    return calls


def test_repair_windows_grow_each_run_of_close_segments_and_merge_overlaps():
    from metric_planner_ros.core.plan.map_refine import _windows
    close = np.zeros(20, bool)
    close[[1, 9, 10, 14, 19]] = True                  # segment k joins points k and k + 1 (21 points)
    assert _windows(close, 2) == [[0, 4], [7, 20]]    # 9-10, 14 and 19 overlap once grown; 20 is the last point
    assert _windows(close, 0) == [[1, 2], [9, 11], [14, 15], [19, 20]]
    assert _windows(np.zeros(5, bool), 3) == []


def test_a_smoothed_path_that_falls_short_of_the_margin_is_repaired_where_it_does(sandbox, monkeypatch):
    # python -m bench.maps, sandbox query 5: the first smoothing came 0.0017 m from a corner (margin 0.002), and
    # the 3 % longer grid path used to be returned. The run of segments round the corner is smoothed again alone,
    # with a wider guard; the rest of the first smoothing is kept point for point. 2.4919 m: the bench's
    # 16-neighbour map-resolution optimum between these two cell centres (scipy Dijkstra, bench.map_geometry).
    from metric_planner_ros.core.plan import map_refine
    pl = MetricPlanner.load(cost_weight=0.0)
    prep = pl.prepare_map(sandbox, robot_radius=ROBOT)
    calls = _recording_smooth(monkeypatch)
    a, b = (np.array(sandbox.map_to_world(*divmod(c, sandbox.width)[::-1])) for c in (73927, 90069))
    r = pl.plan_map(prep, a, b)                                 # cell centres, as the bench computes them
    assert r.success and r.refined and r.clearance > pl.guard_margin
    assert r.length <= 1.02 * 2.4919 and dense_clearance_ok(r.path, sandbox, ROBOT)
    (_, g0, first), repairs = calls[0], calls[1:]
    assert map_refine.path_clearance(prep, first) <= pl.guard_margin            # the first fell short
    assert len(repairs) >= 1 and all(g > g0 and len(p) < len(first) for p, g, _ in repairs)
    kept = np.isin(r.path.view("f8,f8"), first.view("f8,f8")).ravel()
    assert kept.sum() >= len(first) - 2 * (map_refine.MAP_REPAIR_REACH + 2) * len(repairs)
    assert r.cost < r.cost_grid


def test_a_repair_grows_the_guard_by_the_shortfall_only(monkeypatch):
    # corridors s1 333x517: four queries whose first smoothing came 0.2-1.9 mm short of the 2 mm margin at a corner.
    # A guard grown by a quarter cell (12.5 mm) kept every one 2-3 cm off the walls, 0.4-1.8 % dearer than the grid
    # path, which was returned; grown by twice the shortfall (+ 0.5 mm), the repaired path is kept.
    from metric_planner_ros.core.plan import map_refine
    pl = MetricPlanner.load(cost_weight=0.0)
    m = maps.generate("corridors", 1, width=333, height=517, resolution=0.05)
    prep = pl.prepare_map(m, robot_radius=ROBOT)
    last = pl.guard_margin + map_refine.MAP_REFINE_RETRY * m.resolution
    calls = _recording_smooth(monkeypatch)
    repaired = 0
    for a, b in (((-5.5, -6.4), (-6.15, 11.45)), ((6.45, -7.9), (4.4, -4.6)), ((-7.6, -2.9), (0.4, -3.2)),
                 ((-2.45, 8.2), (4.4, -6.05))):
        calls.clear()
        r = pl.plan_map(prep, np.array(a), np.array(b))
        assert r.success and r.clearance > pl.guard_margin and dense_clearance_ok(r.path, m, ROBOT)
        if len(calls) > 1:
            repaired += 1
            assert all(pl.guard_margin < g < last for _, g, _ in calls[1:])      # the nudge, not the quarter cell
            assert r.refined and r.cost < r.cost_grid
    assert repaired >= 3


def test_when_a_repair_fails_the_whole_path_is_smoothed_again(sandbox, monkeypatch):
    # the sandbox query of the repair test with the repair made to fail: the old whole-path retry, with the guard
    # grown by twice the shortfall, still finds a refined path
    from metric_planner_ros.core.plan import map_refine
    pl = MetricPlanner.load(cost_weight=0.0)
    prep = pl.prepare_map(sandbox, robot_radius=ROBOT)
    monkeypatch.setattr(map_refine, "repair_close_runs", lambda *a, **k: None)
    calls = _recording_smooth(monkeypatch)
    a, b = (np.array(sandbox.map_to_world(*divmod(c, sandbox.width)[::-1])) for c in (73927, 90069))
    r = pl.plan_map(prep, a, b)
    assert r.success and r.refined and r.clearance > pl.guard_margin and dense_clearance_ok(r.path, sandbox, ROBOT)
    assert len(calls) == 2 and calls[1][1] > calls[0][1] and len(calls[1][0]) == len(calls[0][0])
