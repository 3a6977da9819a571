"""Planning on a real map (an OccupancyMap): prepared once, then queried with many starts and goals.

Preparation (``prepare_map``), everything that does not depend on the goal, on the part of the map planning
needs (the free cells' bounding box grown by ``MAP_CROP_MARGIN``; a SLAM map's unknown border is not planned on):

  discs   the blocked cells as the paper's primitive (``world.decompose``, compiled, without its area bookkeeping;
          radii at most ``MAP_MAX_DISC_RADIUS``, reaching at most ``MAP_COVER_OVERSHOOT`` cells past the cells),
          plus extra discs (e.g. markers);
  guard   the exact distance of every lattice point to the blocked squares and extra discs, the usable nodes
          (farther than robot_radius: Nav2's inscribed-radius rule) and the kept edges (``plan.map_graph``);
          the lattice is the cell centres (spacing: the map's resolution, or ``resolution``), so the graph
          has every passage an 8-neighbour search at map resolution has;
  field   H of the obstacle keypoints on the lattice, compiled, with the Composer's spatial bins, at every second
          cell centre along each axis and interpolated between (log-Euclidean); a goal-free model
          (features="local", goal="local") has obstacle terms that do not depend on the goal; only usable
          points are evaluated;
  graph   the graph's connected components (edge costs are computed by the search from G: nothing to store).

A query (``plan_on_map``) adds the goal keypoint's windowed term where it reaches (its support is a
disc of ``GOAL_REACH`` median radii round the goal), recomputes G there, joins start and goal to nodes of one
component (none: ``NO_VALID_PATH`` at once), runs A* (``plan.map_graph.astar``), smooths (``plan.map_refine``),
restores the prepared arrays, and verifies the path against the blocked cells exactly
(``plan.map_collision.polyline_clearance``, compiled, the value of ``world.grid_geometry``) and against the extra
discs. A model whose obstacle terms see the goal is recomputed in full for every query
(correct, slower). ``python -m bench.maps`` measures all of it against a grid optimum and peers
(docs/PERFORMANCE.md, "Real maps").
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..metric.composer_kernel import SceneTables
from ..metric.field import TILE
from ..world.decompose import cover_with_discs
from ..world.geometry import inflate, polyline_length
from ..world.grid_geometry import GridGeometry
from ..world.occupancy import OccupancyMap
from ..blas import single_threaded_blas
from .lattice import OFFSETS_8, OFFSETS_16, Lattice
from .planner import _dedupe
from .map_collision import polyline_clearance as grid_polyline_clearance
from .map_costs import conformal, map_costs, rho_at
from .map_field import MAP_FIELD_CUTOFF, field_for, lattice_field, obstacle_field
from .heuristic import deficits, goal_bound
from .map_graph import EXACT, MapGraph, cell_distance2, graph_band, node_clearance, nodes_near
from .map_refine import inside_map, path_clearance as _clearance, refine_grid_path
from .result import PlanResult, failed
from .route import ROUTE_EPS, ROUTE_SLACK

# the search's block corridor (plan.route's shipped eps and slack), on maps without costs (with costs the search runs
# on the whole graph: the blocks know lengths only)
MAP_CORRIDOR = (ROUTE_EPS, ROUTE_SLACK)
# The choices below and the measurements behind them: docs/DESIGN.md, "Planning on maps".
MAP_MAX_DISC_RADIUS = 0.5    # m: larger discs than the training scenes' radii gave one trained model saturated fields
MAP_COVER_OVERSHOOT = 1.5    # cells a disc may reach past the blocked cells (the guard is the grid, not the discs)
MAP_CROP_MARGIN = 1.0        # m round the free cells' bounding box: the part of the map planned on


@dataclass
class PreparedMap:
    """A map made ready for queries (see the module docstring); not safe for concurrent queries."""

    map: OccupancyMap
    robot_radius: float
    discs: np.ndarray                 # (N, 3) the network's keypoints: the cover of the blocked cells + extra discs
    extra: np.ndarray                 # (M, 3) the extra discs alone (checked exactly like the cells)
    extra_inflated: np.ndarray        # (M, 3) the same grown by robot_radius (the guard and every clearance)
    grid: GridGeometry
    unsafe: np.ndarray                # (H, W) cells whose centre is within robot_radius of a blocked square
    lattice: Lattice                  # the field lattice: its half lattice (the cell centres) is the graph's nodes
    reusable: bool                    # the obstacle terms are goal-free (the field is reused across goals)
    clear: np.ndarray | None = None   # per node, distance to the blocked squares and extra discs (exact near r)
    usable: np.ndarray | None = None  # per node, farther than robot_radius from both (every node without the guard)
    graph: MapGraph | None = None     # the search graph on the nodes, and the search's arrays
    weight: np.ndarray | None = None  # per node, the conformal factor rho = 1 + cost_weight c / 252 (1: no costs)
    lnrho: np.ndarray | None = None   # per node, ln rho; None when every rho is 1
    obstacles: SceneTables | None = None
    tables: SceneTables | None = None  # every keypoint, the goal's at a placeholder (its row does not move with it)
    tile_box: tuple = ()              # per lattice tile, the bounding box of its points (lo, hi)
    tile_ranges: tuple = ()           # per lattice tile, (starts, ends) of its points in tile order (int arrays)
    hc: np.ndarray | None = None      # unbounded obstacle H, rows (3, P), tile order
    live: np.ndarray | None = None
    h: np.ndarray | None = None       # bounded H (P, 3), lattice order
    g: tuple = ()
    lambda_min: float = 1.0
    deficits: np.ndarray | None = None  # the field's deficits below each sqrt λ candidate (``heuristic.goal_bound``)
    timings: dict = field(default_factory=dict)
    crop: tuple = ()                  # cell rows [i0, i1) and columns [j0, j1) planned on (``_crop``)
    band: float = 0.0                 # the distance below which ``clear`` is exact (``map_graph.graph_band``)
    given_radius: float = 0.0         # the robot radius asked for (a costmap plans with 0; its costs with this)
    updates: int = 0                  # updates applied since the preparation (``plan.map_update``)

    @property
    def n_discs(self) -> int:
        return len(self.discs)


def _crop(m: OccupancyMap, margin: float) -> tuple[int, int, int, int]:
    """Cell rows [i0, i1) and columns [j0, j1) of the part of the map that planning needs: the free cells'
    bounding box grown by ``margin`` (clipped to the map; an odd number of cells where the map allows, so that
    the field lattice's half lattice is exactly the cell centres). Every usable start or goal lies in a free
    cell, hence inside; blocked cells outside are farther than ``margin`` from any free cell."""
    free = ~m.blocked
    rows, cols = np.flatnonzero(free.any(1)), np.flatnonzero(free.any(0))
    if not len(rows):
        return 0, m.height, 0, m.width
    pad = int(math.ceil(margin / m.resolution))
    out = []
    for lo, hi, n in ((rows[0], rows[-1] + 1, m.height), (cols[0], cols[-1] + 1, m.width)):
        lo, hi = max(0, lo - pad), min(n, hi + pad)
        if (hi - lo) % 2 == 0:
            hi, lo = (hi + 1, lo) if hi < n else (hi, max(0, lo - 1))
        out += [lo, hi]
    return tuple(int(v) for v in out)


def _lattice(planner, m: OccupancyMap, resolution: float | None, crop) -> Lattice:
    """The field lattice whose half lattice runs from the first to the last cell centre of the crop with spacing
    about ``resolution`` (the map's by default: then its points are exactly the cell centres)."""
    res = float(resolution or planner.resolution or m.resolution)
    i0, i1, j0, j1 = crop
    (ox, oy), r = m.origin[:2], m.resolution
    # an even number of cells (the crop met the map's edge): one more point, outside the map (never usable)
    bounds = (ox + (j0 + 0.5) * r, ox + (j1 - 0.5 + (j1 - j0 + 1) % 2) * r,
              oy + (i0 + 0.5) * r, oy + (i1 - 0.5 + (i1 - i0 + 1) % 2) * r)
    n = []
    for lo, hi in (bounds[:2], bounds[2:]):
        k = max(3, int(round((hi - lo) / res)) + 1)
        n.append(k + 1 - k % 2)                        # odd: the half lattice of (k + 1) / 2 nodes
    if n[0] * n[1] > planner.max_lattice_points:
        raise ValueError(f"resolution {res} m gives a lattice over max_lattice_points {planner.max_lattice_points} "
                         f"on a {m.width}x{m.height} map")
    if bounds[1] <= bounds[0] or bounds[3] <= bounds[2]:     # a single cell along an axis: widen by one spacing
        bounds = (bounds[0], max(bounds[1], bounds[0] + res), bounds[2], max(bounds[3], bounds[2] + res))
    offsets = OFFSETS_16 if planner.neighbourhood == 16 else OFFSETS_8
    return Lattice(bounds, (n[0] + 1) // 2, (n[1] + 1) // 2, offsets)


def prepare_map(planner, m: OccupancyMap, robot_radius: float | None = None, extra_discs=None,
                resolution: float | None = None) -> PreparedMap:
    """Everything of a map that does not depend on the goal (module docstring); timings in ``.timings`` (ms)."""
    with single_threaded_blas():
        return _prepare_map(planner, m, robot_radius, extra_discs, resolution)


def _prepare_map(planner, m: OccupancyMap, robot_radius, extra_discs, resolution) -> PreparedMap:
    t0 = time.perf_counter()
    r = given = planner.robot_radius if robot_radius is None else float(robot_radius)
    costs = map_costs(planner, m, r)
    extra = np.asarray(extra_discs if extra_discs is not None else np.zeros((0, 3)), float).reshape(-1, 3)
    if m.inflated:         # a Nav2 costmap: the robot's radius is in its blocked cells, the centre is a point
        extra, r = inflate(extra, r), 0.0            # (the extra discs are not in the costmap: grown here)
    blocked = m.blocked
    crop = i0, i1, j0, j1 = _crop(m, MAP_CROP_MARGIN)
    res, (ox, oy) = m.resolution, m.origin[:2]
    sub = blocked[i0:i1, j0:j1]
    cover = cover_with_discs(sub, res, (ox + j0 * res, oy + i0 * res), max_radius=max(MAP_MAX_DISC_RADIUS, res),
                             max_overshoot=MAP_COVER_OVERSHOOT * res, area=False) if sub.any() else None
    discs = np.concatenate([cover.discs if cover is not None else np.zeros((0, 3)), extra])
    t1 = time.perf_counter()
    grid = GridGeometry(blocked, res, (ox, oy))
    lat = _lattice(planner, m, resolution, crop)
    band = graph_band(lat, r)                        # exact distances out to what the graph's tests need
    K = int(math.ceil(band / res)) + 2
    e0, e1, f0, f1 = max(0, i0 - K), min(m.height, i1 + K), max(0, j0 - K), min(m.width, j1 + K)
    d2 = cell_distance2(blocked[e0:e1, f0:f1], K)
    unsafe = np.ones(blocked.shape, dtype=bool)      # outside the crop every cell is blocked or near one
    unsafe[i0:i1, j0:j1] = ~(np.sqrt(d2[i0 - e0:i1 - e0, j0 - f0:j1 - f0]) * res > r * EXACT)
    cfg = planner.model.cfg
    prep = PreparedMap(m, r, discs, extra, inflate(extra, r), grid, unsafe, lat,
                       planner.compiled and cfg.features == "local" and cfg.goal == "local")
    prep.crop, prep.band, prep.given_radius = crop, band, given
    prep.clear = node_clearance(lat, d2, e0, f0, grid, extra, band)
    prep.usable = prep.clear > r * EXACT if planner.guard else np.ones(len(prep.clear), dtype=bool)
    prep.weight, prep.lnrho = conformal(planner, m if costs is None else costs, lat, costs is not None)
    t2 = time.perf_counter()
    prep.graph = MapGraph(lat, prep.clear, r, grid, extra, planner.guard)   # metric only: every edge
    t_graph = time.perf_counter()
    prep.timings = {"decompose": (t1 - t0) * 1e3, "guard": (t2 - t1) * 1e3, "graph": (t_graph - t2) * 1e3}
    t2 = t_graph
    if prep.reusable:
        tab = prep.tables = planner.field.tables(discs, np.array(lat.bounds[::2]))   # obstacle rows ignore the goal
        K = tab.K - 1
        prep.obstacles = SceneTables(tab.wg[:K], tab.wo[:K], tab.hp[:K], tab.cg[:K], tab.co[:K], tab.blend[:K],
                                     tab.keypoints[:K], tab.goal)
        perm, ranges = lat.tile_order(True, TILE)
        starts, ends = (np.array(v, dtype=np.int64) for v in zip(*ranges))
        prep.tile_ranges = (starts, ends)
        # a tile is a rectangle of the lattice, a product of increasing axes: its first and last points are its box
        prep.tile_box = (lat.half_points[perm[starts]], lat.half_points[perm[ends - 1]])
        prep.hc, prep.live = obstacle_field(planner, prep)
        prep.h, prep.g, prep.lambda_min = lattice_field(planner, lat, prep.hc, prep.live)
        prep.deficits = deficits(prep.g, prep.usable)   # the search's bound
        prep.timings["field"] = (time.perf_counter() - t2) * 1e3
    prep.timings["total"] = (time.perf_counter() - t0) * 1e3
    return prep


def _point_problem(prep: PreparedMap, p: np.ndarray, which: str) -> tuple[str, str] | None:
    """(reason, message) when p cannot be a start / goal: outside the map, unknown, blocked (or in an extra disc)."""
    m, name = prep.map, which.upper()
    xmin, xmax, ymin, ymax = m.bounds
    if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
        return f"{name}_OUTSIDE_MAP", f"{which} {p.tolist()} outside the map {list(m.bounds)}"
    if not m.allow_unknown and m.cell_state(float(p[0]), float(p[1])) == "unknown":
        return f"{name}_IN_UNKNOWN", f"{which} {p.tolist()} is in an unknown cell (allow_unknown is off)"
    # within robot_radius of a blocked square: grid.point_blocked's test, compiled (distance - r <= 0 iff d <= r)
    if grid_polyline_clearance(prep.grid, p[None], prep.robot_radius) <= 0 or (
            len(prep.extra) and np.any(np.hypot(*(prep.extra[:, :2] - p).T) <= prep.extra[:, 2] + prep.robot_radius)):
        return f"{name}_OCCUPIED", (f"{which} {p.tolist()} is within robot_radius {prep.robot_radius} of a blocked "
                                    "cell or an obstacle")
    return None


def _relax_goal(prep: PreparedMap, goal: np.ndarray, tolerance: float) -> np.ndarray | None:
    """The nearest usable goal within ``tolerance`` (16 rings of 72 points), else None."""
    if tolerance <= 0:
        return None
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    for rad in np.linspace(tolerance / 16, tolerance, 16):
        for q in goal + rad * np.stack([np.cos(ang), np.sin(ang)], -1):
            if _point_problem(prep, q, "goal") is None:
                return q
    return None


ENTRY_SPACINGS = 3.0        # start and goal join a usable node within this many lattice spacings


def _entry_candidates(prep: PreparedMap, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(nodes, components) the point may join, nearest first: usable graph nodes (half-lattice points) within
    ``ENTRY_SPACINGS`` lattice spacings."""
    lat = prep.lattice
    xmin, _, ymin, _ = lat.bounds
    sx, sy = 0.5 * lat.hx, 0.5 * lat.hy
    nodes = nodes_near(float(p[0]), float(p[1]), float(xmin), float(ymin), sx, sy, ENTRY_SPACINGS * max(sx, sy),
                       lat.mx, lat.my, prep.usable, prep.graph.bits, lat.half_points)
    return nodes, prep.graph.components[nodes]


def _entry_nodes(prep: PreparedMap, start: np.ndarray, goal: np.ndarray, margins) -> tuple[int, int] | None:
    """The graph nodes start and goal join: nearest first, reached by a straight segment the exact geometry clears
    by the point's margin, and in one connected component of the graph (a node whose edges the guard all removed
    is a component of its own: joining it answered feasible queries with NO_VALID_PATH). None if no such pair."""
    ends = [_entry_candidates(prep, p) for p in (start, goal)]
    common = set(ends[0][1].tolist()) & set(ends[1][1].tolist())
    ok = [{}, {}]                                    # node -> segment clear, per end

    def clear(e, node):
        if node not in ok[e]:
            p = (start, goal)[e]
            ok[e][node] = _clearance(prep, np.stack([p, prep.lattice.half_points[node]])) > margins[e]
        return ok[e][node]

    for s_node, lab in zip(*ends[0]):
        if lab not in common or not clear(0, int(s_node)):
            continue
        for t_node, lab_t in zip(*ends[1]):
            if lab_t == lab and clear(1, int(t_node)):
                return int(s_node), int(t_node)
        common.discard(lab)                          # no goal node of this component is reachable
    return None


def _exact_cost(planner, prep: PreparedMap, tab, goal):
    """The path cost of the acceptance and the result: the exact metric with the map field's cut-off, times the
    conformal factor of the costs."""
    rho = None if prep.lnrho is None else (lambda q: rho_at(prep, q))
    return lambda p: planner.field.exact_cost(tab, prep.discs, goal, p, planner.cost_step, MAP_FIELD_CUTOFF, rho)


def refine_on_map(planner, prep: PreparedMap, path) -> PlanResult:
    """Refine a given polyline on a prepared map (a warm start; its ends are start and goal), as
    ``MetricPlanner.plan_from`` on discs: the cheaper of it and the smoother's result among those that stay in
    the map and clear the obstacles by more than the guard margin; NO_VALID_PATH when neither does,
    INVALID_INPUT on a path that is not (N >= 2, 2) finite."""
    t_start = time.perf_counter()
    path = np.asarray(path, float)
    if path.ndim != 2 or path.shape[1:] != (2,) or len(path) < 2 or not np.all(np.isfinite(path)):
        return failed("INVALID_INPUT", f"a warm start must be a finite (N >= 2, 2) polyline, got shape {path.shape}",
                      np.zeros(2), np.zeros(2))
    start, goal = path[0].copy(), path[-1].copy()
    with single_threaded_blas():
        tab, h, _, _, _, undo = field_for(planner, prep, goal)
        try:
            exact = _exact_cost(planner, prep, tab, goal)
            clear_0 = _clearance(prep, path)
            usable = inside_map(prep.map, path) and clear_0 > planner.guard_margin
            best = (path, exact(path), clear_0) if usable else None
            got = refine_grid_path(planner, prep, h, path, planner.guard_margin, exact)
            refined = got is not None and (best is None or got[1] < best[1])
            best = got if refined else best
        finally:
            undo()
    timings = {"total": (time.perf_counter() - t_start) * 1e3}
    if best is None:
        return failed("NO_VALID_PATH", f"the warm start (clearance {clear_0:.4f}) could not be made clear of the "
                      f"obstacles by more than {planner.guard_margin}", start, goal, timings)
    p, cost, clearance = best
    return PlanResult(True, True, "", "ok", p, start, goal, cost=cost, cost_grid=cost, length=polyline_length(p),
                      clearance=clearance, refined=refined, timings=timings)


def plan_on_map(planner, prep: PreparedMap, start, goal, goal_tolerance: float = 0.0) -> PlanResult:
    """Plan start -> goal on a prepared map (module docstring); never raises on bad points."""
    with single_threaded_blas():
        return _plan_on_map(planner, prep, start, goal, goal_tolerance)


def _plan_on_map(planner, prep: PreparedMap, start, goal, goal_tolerance: float) -> PlanResult:
    t_start = time.perf_counter()

    def fail(reason, message, s, g, timings=None, expanded=0):
        res = failed(reason, message, s, g, timings)
        res.timings["total"] = (time.perf_counter() - t_start) * 1e3
        res.expanded = expanded
        return res

    start = np.asarray(start, float).reshape(-1)
    goal = np.asarray(goal, float).reshape(-1)
    if start.shape != (2,) or goal.shape != (2,) or not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        return fail("INVALID_INPUT", f"start {start.tolist()} / goal {goal.tolist()} must be finite [x, y]",
                    np.zeros(2), np.zeros(2))
    if not (isinstance(goal_tolerance, (int, float)) and math.isfinite(goal_tolerance) and goal_tolerance >= 0):
        return fail("INVALID_INPUT", f"goal tolerance must be finite and >= 0, got {goal_tolerance!r}", start, goal)
    problem = _point_problem(prep, start, "start")
    if problem:
        return fail(*problem, start, goal)
    problem = _point_problem(prep, goal, "goal")
    if problem and problem[0] != "GOAL_OUTSIDE_MAP":
        relaxed = _relax_goal(prep, goal, goal_tolerance)
        if relaxed is None:
            return fail(problem[0], problem[1] + f" and no usable point within tolerance {goal_tolerance}", start, goal)
        goal = relaxed
    elif problem:
        return fail(*problem, start, goal)
    t0 = time.perf_counter()
    tab, h, g, lam, window, undo = field_for(planner, prep, goal)
    lat = prep.lattice
    try:
        t1 = time.perf_counter()
        timings = {"field": (t1 - t0) * 1e3}
        # a point closer to a wall than the margin is usable (its clearance is > 0): its segments need half of it
        margins = [min(planner.guard_margin, 0.5 * _clearance(prep, p[None])) for p in (start, goal)]
        entry = _entry_nodes(prep, start, goal, margins)
        grid_path, expanded = None, 0
        if entry is not None:
            s_node, t_node = entry
            bound = goal_bound(lat.half_points[s_node], lat.half_points[t_node], prep.graph, math.sqrt(max(lam, 0.0)),
                               prep.deficits, window)
            corridor = MAP_CORRIDOR if prep.lnrho is None else None
            _, expanded, chain = prep.graph.search(g, prep.weight, t_node, s_node, lam, bound, corridor)
            if len(chain):
                grid_path = _dedupe(np.vstack([start, lat.half_points[chain], goal]))
        t2 = time.perf_counter()
        timings["search"] = (t2 - t1) * 1e3
        if grid_path is None:
            return fail("NO_VALID_PATH", f"no path from start to goal on the {lat.mx}x{lat.my} map graph "
                        f"(robot_radius {prep.robot_radius}"
                        f"{'' if entry is not None else ': start and goal are not connected'})", start, goal, timings,
                        expanded)
        exact = _exact_cost(planner, prep, tab, goal)
        cost_grid = exact(grid_path)
        path, cost, refined, clearance = grid_path, cost_grid, False, None
        got = refine_grid_path(planner, prep, h, grid_path, min(margins), exact)
        if got is not None and got[1] < cost_grid:
            (path, cost, clearance), refined = got, True
        t3 = time.perf_counter()
        timings["refine"] = (t3 - t2) * 1e3
        if clearance is None:
            clearance = _clearance(prep, path)
        timings["verify"] = (time.perf_counter() - t3) * 1e3
    finally:
        undo()
    timings["total"] = (time.perf_counter() - t_start) * 1e3
    free = clearance > 0
    reason, message = ("", "ok") if free else (
        "PATH_IN_COLLISION", f"the path comes within the robot radius of a blocked cell (clearance {clearance:.4f})")
    return PlanResult(free, free, reason, message, path, start, goal, cost=cost, cost_grid=cost_grid,
                      length=polyline_length(path), clearance=clearance, refined=refined, timings=timings,
                      expanded=expanded)
