"""The smoother on a prepared map: a grid path refined under the map's metric and kept clear of the cells.

``refine_grid_path`` runs ``plan.smoother`` on the map's field from the search's path (endpoints fixed) and keeps
the result only when the exact check (``path_clearance``: the blocked squares and the extra discs) clears it by
more than the margin. The smoother keeps its points off the walls by the lattice's bilinear distance, which can
overstate the exact one by a fraction of a cell at a corner, and a long path's points are up to a few lattice
spacings apart (``MAP_REFINE_POINTS``), so a smoothed path can fall a few mm short at a few corners. Such a path
is repaired where it falls short (``repair_close_runs``): each run of close segments, with ``MAP_REPAIR_REACH``
points either side, is smoothed again alone (a point every ``MAP_REPAIR_SPACING`` cells) with a guard grown by its
shortfall; the rest of the path is kept. Only when that fails is the whole path smoothed again with a grown
guard (docs/DESIGN.md, "Planning on maps").
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..world.geometry import polyline_clearance, resample_polyline, polyline_length, segments_clearance
from ..world.occupancy import OccupancyMap
from .lattice import Lattice
from .map_collision import polyline_clearance as grid_polyline_clearance, segments_within
from .smoother import iso_median, smooth

if TYPE_CHECKING:                     # the prepared map is map_planner's, which imports this module
    from .map_planner import PreparedMap

MAP_REFINE_NUDGE = 5e-4      # m: a retry's guard margin grows by twice the shortfall plus this
MAP_REFINE_RETRY = 0.25      # cells: the last retry's guard margin grows by this
MAP_REFINE_POINTS = 2048     # the smoother's point budget on maps: about one point per graph node of the path
MAP_REPAIR_REACH = 4         # smoother points either side of a run of close segments that its repair moves
MAP_REPAIR_SPACING = 2.0     # cells: the point spacing of a repaired run
MAP_BEND = 1.0               # the smoother's bending weight (x 1/spacing) on a map with costs (plan.smoother)


def path_clearance(prep: PreparedMap, path: np.ndarray) -> float:
    """Exact clearance of a polyline: to the blocked cells (``plan.map_collision.polyline_clearance``, compiled;
    the value of ``world.grid_geometry``) and to the extra discs, minus the robot radius."""
    c = grid_polyline_clearance(prep.grid, path, prep.robot_radius)
    if len(prep.extra):
        c = min(c, polyline_clearance(path, prep.extra_inflated))
    return c


def close_segments(prep: PreparedMap, path: np.ndarray, margin: float) -> np.ndarray:
    """(N - 1,) bool: the segments of ``path`` whose exact clearance (``path_clearance``) is <= ``margin``."""
    close = segments_within(prep.grid, path, prep.robot_radius + margin)
    if len(prep.extra):
        close |= segments_clearance(path[:-1], path[1:], prep.extra_inflated) <= margin
    return close


def inside_map(m: OccupancyMap, path: np.ndarray) -> bool:
    """Every point of ``path`` lies within the map's bounds."""
    xmin, xmax, ymin, ymax = m.bounds
    return bool(np.all((path[:, 0] >= xmin) & (path[:, 0] <= xmax) & (path[:, 1] >= ymin) & (path[:, 1] <= ymax)))


def smoother_field(prep: PreparedMap, h: np.ndarray, grid_path: np.ndarray, reach: float):
    """(lattice, H, distance, ln rho) the smoother reads: the field, the obstacles' distance (``prep.clear``) and the
    log conformal factor on the lattice. The geodesics of c·G are those of G, but its spring and penalty weights are
    fixed: when G along the grid path is far from 1 (median isotropic part of H beyond +-1, e.g. a saturated
    field), the smoother gets a window round the path with that median subtracted."""
    lat = prep.lattice
    xmin, _, ymin, _ = lat.bounds
    c = iso_median(h, grid_path, float(xmin), float(ymin), 0.5 * lat.hx, 0.5 * lat.hy, lat.mx, lat.my)
    if abs(c) <= 1.0:
        return lat, h, prep.clear, prep.lnrho
    cj = np.clip(np.rint((grid_path[:, 0] - xmin) / lat.hx).astype(np.intp), 0, lat.nx - 1)
    ci = np.clip(np.rint((grid_path[:, 1] - ymin) / lat.hy).astype(np.intp), 0, lat.ny - 1)
    pad = int(math.ceil(reach / min(lat.hx, lat.hy))) + 2
    c0, c1 = max(0, int(cj.min()) - pad), min(lat.nx - 1, int(cj.max()) + pad)
    r0, r1 = max(0, int(ci.min()) - pad), min(lat.ny - 1, int(ci.max()) + pad)
    win = Lattice((xmin + c0 * lat.hx, xmin + c1 * lat.hx, ymin + r0 * lat.hy, ymin + r1 * lat.hy),
                  c1 - c0 + 1, r1 - r0 + 1, lat.offsets)
    hw = h.reshape(lat.my, lat.mx, 3)[2 * r0:2 * r1 + 1, 2 * c0:2 * c1 + 1].reshape(-1, 3).copy()
    hw[:, 0] -= c
    hw[:, 2] -= c
    cut = lambda a: None if a is None else a.reshape(lat.my, lat.mx)[2 * r0:2 * r1 + 1, 2 * c0:2 * c1 + 1].ravel()
    return win, hw, cut(prep.clear), cut(prep.lnrho)


def _smooth(planner, prep: PreparedMap, field: tuple, path: np.ndarray, guard: float, points: int):
    """``plan.smoother.smooth`` of ``path`` on the map's smoother field (``smoother_field``), at most ``points``."""
    s_lat, s_h, s_d, s_l = field
    return smooth(s_lat, s_h, path, np.zeros((0, 3)), planner.refine_iters, 1, guard, points,
                  s_d if planner.guard else None, prep.robot_radius, s_l, 0.0 if s_l is None else MAP_BEND)


def _grown(guard: float, margin: float, clearance: float, last: float) -> float:
    """A retry's guard margin: ``guard`` grown by twice the shortfall of ``clearance`` below ``margin`` plus
    ``MAP_REFINE_NUDGE``, at most ``last``."""
    return min(guard + 2.0 * (margin - clearance) + MAP_REFINE_NUDGE, last)


def _windows(close: np.ndarray, reach: int) -> list:
    """[first, last] point indices of each run of close segments grown by ``reach`` points, merged where they
    overlap or touch."""
    last = len(close)
    out = []
    for k in np.flatnonzero(close):
        a, b = max(int(k) - reach, 0), min(int(k) + 1 + reach, last)
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


def repair_close_runs(planner, prep: PreparedMap, field: tuple, path: np.ndarray, margin: float):
    """``path`` (a smoothed path whose exact clearance is <= ``margin`` somewhere) with each run of close segments
    and ``MAP_REPAIR_REACH`` points either side smoothed again alone (its ends fixed): at the map's resolution,
    the guard margin grown by twice the run's shortfall plus ``MAP_REFINE_NUDGE``, then by ``MAP_REFINE_RETRY``
    cells. (path, clearance) when every run is cleared by more than ``margin``, else None."""
    res = prep.map.resolution
    last = planner.guard_margin + MAP_REFINE_RETRY * res
    pieces, done = [], 0
    for a, b in _windows(close_segments(prep, path, margin), MAP_REPAIR_REACH):
        run = path[a:b + 1]
        n = max(len(run), int(math.ceil(polyline_length(run) / (MAP_REPAIR_SPACING * res))) + 1)
        grown = _grown(planner.guard_margin, margin, path_clearance(prep, run), last)
        for guard in (grown, last) if grown < last else (last,):
            got = _smooth(planner, prep, field, resample_polyline(run, n), guard, n)
            if got is not None and inside_map(prep.map, got) and path_clearance(prep, got) > margin:
                break
        else:
            return None
        pieces += [path[done:a], got]
        done = b + 1
    out = np.concatenate(pieces + [path[done:]])
    c = path_clearance(prep, out)
    return (out, c) if c > margin else None


def refine_grid_path(planner, prep: PreparedMap, h: np.ndarray, path: np.ndarray, margin: float, exact):
    """The smoother from ``path`` (endpoints fixed) on the map's field: (path, exact cost, clearance) when it stays
    in the map and clears the obstacles by more than ``margin``, else None. A result that falls short of
    ``margin`` is repaired where it does (``repair_close_runs``); when that fails, it is smoothed again whole from
    the same path with the guard margin grown by twice the shortfall plus ``MAP_REFINE_NUDGE``, and if that falls
    short too, by ``MAP_REFINE_RETRY`` cells (which keeps the whole path a few cm off the walls: often dearer than
    the grid path, which is then returned)."""
    if not (planner.refine and planner.refine_iters > 0 and len(path) > 2):
        return None
    points = max(planner.refine_points, min(MAP_REFINE_POINTS, len(path)))
    field = smoother_field(prep, h, path, 2 * prep.lattice.max_edge)
    guard = planner.guard_margin
    last = planner.guard_margin + MAP_REFINE_RETRY * prep.map.resolution
    for attempt in range(3 if planner.guard else 1):      # without the guard no margin is kept
        cand = _smooth(planner, prep, field, path, guard, points)
        if cand is None or not inside_map(prep.map, cand):
            return None
        c = path_clearance(prep, cand)
        if c > margin:
            return cand, exact(cand), c
        if attempt == 0 and planner.guard:
            got = repair_close_runs(planner, prep, field, cand, margin)
            if got is not None:
                return got[0], exact(got[0]), got[1]
        grown = _grown(guard, margin, c, last) if attempt == 0 else last
        if grown <= guard:
            break
        guard = grown
    return None
