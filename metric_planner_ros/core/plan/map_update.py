"""A prepared map brought up to date with a newer map on the same grid, recomputing only what the change touches.

Nav2 republishes its global costmap about once a second, and a moving obstacle changes a few cells of it. A fresh
``prepare_map`` of a 2000 x 2000 map takes seconds; ``update_map`` takes the cells that changed and recomputes:

* the exact distances (``map_graph.cell_distance2``) of the cells within the distance band of a changed cell,
  from a window grown by the band again (so every blocked cell that decides them is in it), and from them the
  usable nodes, the unsafe cells and the node clearances there;
* the graph's edges of those nodes (``MapGraph.update``: the fine edges two nodes round them, the search's edges
  six round them), then its components -- exactly what a fresh preparation gives;
* the costs (the new map's own, or Nav2's inflation of its cells from a window grown by the inflation radius)
  and the conformal factor of the nodes where they changed.

Scattered changes are handled as clusters (changed cells within a window's reach of each other), each in its own
window, so two moving obstacles far apart do not make one window of the whole map.

The learned field stays the last full preparation's (its disc cover is of the cells it had): the network's barrier
round an obstacle that appeared is missing until the next full preparation, and a barrier stays where one went.
Safety and completeness never rest on the field (the graph, the smoother's distance and the verification read the
new cells), and the costs already keep paths off the new obstacle. An update is refused (None: prepare afresh) when
the grid differs (size, resolution, origin, ``allow_unknown``, a costmap or not), when the part of the map planned
on (the free cells' bounding box) moves, or when more than ``UPDATE_MAX_FRACTION`` of its cells changed.
"""
from __future__ import annotations

import math
import time

import numpy as np

from scipy import ndimage

from ..world.costmap import inflation_costs, normalized_costs
from ..world.grid_geometry import GridGeometry
from ..world.occupancy import OccupancyMap
from .heuristic import deficits
from .map_graph import EXACT, cell_distance2, node_clearance
from .map_costs import conformal
from .map_planner import MAP_CROP_MARGIN, PreparedMap, _crop

UPDATE_MAX_FRACTION = 0.05      # of the planned cells: a larger change is prepared afresh


def update_map(planner, prep: PreparedMap, m: OccupancyMap) -> PreparedMap | None:
    """``prep`` updated in place to map ``m`` (module docstring), or None when it must be prepared afresh."""
    t0 = time.perf_counter()
    old = prep.map
    if (m.occupancy.shape != old.occupancy.shape or m.resolution != old.resolution or m.origin != old.origin
            or m.allow_unknown != old.allow_unknown or m.inflated != old.inflated or not prep.crop):
        return None
    if _crop(m, MAP_CROP_MARGIN) != prep.crop:
        return None
    changed = m.blocked != old.blocked
    i0, i1, j0, j1 = prep.crop
    n_changed = int(changed.sum())
    if n_changed > UPDATE_MAX_FRACTION * (i1 - i0) * (j1 - j0):
        return None
    res, r, lat = m.resolution, prep.robot_radius, prep.lattice
    K = int(math.ceil(prep.band / res)) + 2
    grid = GridGeometry(m.blocked, res, m.origin[:2]) if n_changed else prep.grid
    if n_changed:
        prep.grid = grid
        prep.graph.set_grid(grid)
    for w0, w1, v0, v1 in _clusters(changed, K):         # cells whose distance may change: within K of a change
        s0, s1 = max(w0 - K - 2, 0), min(w1 + K + 2, m.height)   # the window that decides them (+2: a node's
        t0_, t1 = max(v0 - K - 2, 0), min(v1 + K + 2, m.width)   # cell may lie one past w)
        d2 = cell_distance2(m.blocked[s0:s1, t0_:t1], K)
        a, b, c, d = max(w0, i0), min(w1, i1), max(v0, j0), min(v1, j1)
        if a < b and c < d:
            prep.unsafe[a:b, c:d] = ~(np.sqrt(d2[a - s0:b - s0, c - t0_:d - t0_]) * res > r * EXACT)
        window = _node_window(lat, m, (w0, w1, v0, v1))
        node_clearance(lat, d2, s0, t0_, grid, prep.extra, prep.band, out=prep.clear, window=window)
        if planner.guard:
            r0, r1, q0, q1 = window
            sub = prep.clear.reshape(lat.my, lat.mx)[r0:r1, q0:q1]
            prep.usable.reshape(lat.my, lat.mx)[r0:r1, q0:q1] = sub > r * EXACT
        prep.graph.update(prep.clear, window)
    if n_changed:
        prep.graph.relabel()
        if prep.deficits is not None:                # the search's bound counts the usable nodes' deficits
            prep.deficits = deficits(prep.g, prep.usable)
    if prep.lnrho is not None:
        _update_costs(planner, prep, m, changed)
    prep.map = m
    prep.updates += 1
    prep.timings = {**prep.timings, "update": (time.perf_counter() - t0) * 1e3, "update_cells": float(n_changed)}
    return prep


def _clusters(changed: np.ndarray, reach: int):
    """Cell windows (rows w0..w1-1, columns v0..v1-1) of the changed cells grown by ``reach``, one per cluster of
    changes: the changed cells binned in tiles of ``reach`` cells, tiles 8-connected through a tile (so windows of
    one cluster would overlap), each cluster's changed cells' bounding box grown by ``reach``."""
    ii, jj = np.nonzero(changed)
    if not len(ii):
        return []
    H, W = changed.shape
    t = max(int(reach), 1)
    tiles = np.zeros((H // t + 1, W // t + 1), bool)
    tiles[ii // t, jj // t] = True
    grown = ndimage.binary_dilation(tiles, structure=np.ones((3, 3), bool))
    labels, n = ndimage.label(grown, structure=np.ones((3, 3), bool))
    lab = labels[ii // t, jj // t]
    out = []
    for k in range(1, n + 1):
        sel = lab == k
        if sel.any():
            out.append((max(int(ii[sel].min()) - reach, 0), min(int(ii[sel].max()) + 1 + reach, H),
                        max(int(jj[sel].min()) - reach, 0), min(int(jj[sel].max()) + 1 + reach, W)))
    return out


def _update_costs(planner, prep: PreparedMap, m: OccupancyMap, changed: np.ndarray) -> None:
    """The conformal factor where the costs changed: a costmap's own costs where they differ, or Nav2's inflation
    of the new cells within the inflation radius of a changed cell (from a window grown by that radius again)."""
    old, res = prep.map, m.resolution
    if m.costs is not None:
        moved = m.costs != old.costs if old.costs is not None else np.ones(m.costs.shape, bool)
        reach, source = 1, None
    else:
        moved = changed
        reach = int(math.ceil(planner.inflation_radius / res)) + 2
        source = m
    lat = prep.lattice
    for w0, w1, v0, v1 in _clusters(moved, reach):
        if source is None:
            nc, at = normalized_costs(m)[w0:w1, v0:v1], (w0, v0)
        else:                                        # the inflation of a window grown by the radius
            s0, s1 = max(w0 - reach, 0), min(w1 + reach, m.height)
            t0, t1 = max(v0 - reach, 0), min(v1 + reach, m.width)
            sub = OccupancyMap(m.occupancy[s0:s1, t0:t1], res, (m.origin[0] + t0 * res, m.origin[1] + s0 * res, 0.0),
                               occupied_threshold=m.occupied_threshold, allow_unknown=m.allow_unknown)
            costs = inflation_costs(sub, prep.given_radius, planner.inflation_radius, planner.cost_scaling_factor)
            nc = np.minimum(costs, 252).astype(np.float32) / np.float32(252)
            at = (s0, t0)
        conformal(planner, m, lat, True, window=_node_window(lat, m, (w0, w1, v0, v1)),
                   out=(prep.weight, prep.lnrho), cells=nc, cells_at=at)


def _node_window(lat, m: OccupancyMap, cells) -> tuple[int, int, int, int]:
    """Lattice rows and columns (half lattice) whose points lie in the cells (rows w0..w1-1, columns v0..v1-1),
    grown by one point."""
    w0, w1, v0, v1 = cells
    (ox, oy), res = m.origin[:2], m.resolution
    xmin, xmax, ymin, ymax = lat.bounds
    hx, hy = (xmax - xmin) / (lat.mx - 1), (ymax - ymin) / (lat.my - 1)
    a0 = max(int(math.floor((oy + w0 * res - ymin) / hy)) - 1, 0)
    a1 = min(int(math.ceil((oy + w1 * res - ymin) / hy)) + 2, lat.my)
    b0 = max(int(math.floor((ox + v0 * res - xmin) / hx)) - 1, 0)
    b1 = min(int(math.ceil((ox + v1 * res - xmin) / hx)) + 2, lat.mx)
    return a0, a1, b0, b1
