"""The planners a ROS user would pick instead of ours, run on the same scene, start and goal.

Every peer returns a :class:`PeerRun` (path in world coordinates, wall time in ms, whether a
solution was reported). Verification against the exact discs happens in :mod:`bench.measure`,
the same way for every planner. Optional peers (pyastar2d, OMPL) are looked up with
:func:`available`; a missing one is reported, never silently skipped.
"""
from __future__ import annotations

import importlib
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from metric_planner_ros.core.world.geometry import segments_clearance

OFFSETS_8 = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass
class PeerRun:
    path: np.ndarray          # (N, 2) world coordinates; empty on failure
    ms: float                 # wall time of the whole call (grid/graph build included unless stated)
    solved: bool              # the planner itself reported a solution
    search_ms: float = math.nan   # search alone (grid peers), graph prebuilt


def available() -> dict[str, str]:
    """Peer name -> '' when importable, else the import error (the bench reports it)."""
    out = {"grid_dijkstra": ""}
    for name, module in (("pyastar2d", "pyastar2d"), ("ompl", "ompl.geometric")):
        try:
            importlib.import_module(module)
            out[name] = ""
        except Exception as e:  # noqa: BLE001 - any failure means "unavailable"
            out[name] = f"{type(e).__name__}: {e}"
    return out


# ---------------------------------------------------------------------------- occupancy grids
class OccupancyGrid:
    """n x n nodes over the bounds; a node is blocked when it lies within r + inflation of a disc.

    The inflation (half a cell diagonal, NavFn's 'inscribed radius' of the discretisation) makes
    every straight 8-neighbour move between two free nodes miss the true discs:
    a segment of length L whose ends are both at distance >= R from a centre passes no closer than
    sqrt(R^2 - L^2/4), which exceeds r for L <= h*sqrt(2) when R > sqrt(r^2 + h^2/2), and
    r + h/sqrt(2) >= sqrt(r^2 + h^2/2).
    """

    def __init__(self, bounds, n: int, discs: np.ndarray, margin: float = 1e-3):
        xmin, xmax, ymin, ymax = bounds
        self.bounds, self.n = bounds, n
        self.hx, self.hy = (xmax - xmin) / (n - 1), (ymax - ymin) / (n - 1)
        self.inflation = math.hypot(self.hx, self.hy) / 2 + margin
        xs, ys = np.linspace(xmin, xmax, n), np.linspace(ymin, ymax, n)
        gx, gy = np.meshgrid(xs, ys, indexing="xy")           # [i, j] = (y_i, x_j)
        self.xy = np.stack([gx.ravel(), gy.ravel()], -1)
        free = np.ones(n * n, dtype=bool)
        for x, y, r in np.asarray(discs, float).reshape(-1, 3):
            free &= (gx.ravel() - x) ** 2 + (gy.ravel() - y) ** 2 > (r + self.inflation) ** 2
        self.free = free
        self.discs = np.asarray(discs, float).reshape(-1, 3)

    def graph(self) -> csr_matrix:
        """Euclidean 8-connected graph over the free nodes (CSR, edge = metric length)."""
        n = self.n
        ii, jj = np.divmod(np.arange(n * n), n)
        rows, cols, w = [], [], []
        for dj, di in OFFSETS_8:
            ti, tj = ii + di, jj + dj
            ok = (ti >= 0) & (ti < n) & (tj >= 0) & (tj < n)
            src = np.nonzero(ok)[0]
            dst = ti[ok] * n + tj[ok]
            keep = self.free[src] & self.free[dst]
            rows.append(src[keep])
            cols.append(dst[keep])
            w.append(np.full(int(keep.sum()), math.hypot(dj * self.hx, di * self.hy)))
        return csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n,) * 2)

    def entry(self, p) -> int | None:
        """Nearest free node joined to p by a segment that clears the discs."""
        p = np.asarray(p, float)
        d = np.hypot(*(self.xy - p).T)
        cand = np.nonzero(self.free & (d <= 2.5 * max(self.hx, self.hy)))[0]
        if len(cand) == 0:
            return None
        cand = cand[np.argsort(d[cand])]
        if len(self.discs):
            ok = segments_clearance(np.repeat(p[None], len(cand), 0), self.xy[cand], self.discs) > 0
            cand = cand[ok]
        return int(cand[0]) if len(cand) else None


def _chain(pred: np.ndarray, s: int, t: int) -> list[int]:
    out = [t]
    while out[-1] != s:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def grid_dijkstra(scene, n: int = 101) -> PeerRun:
    """Nav2 NavFn's recipe: inflated occupancy grid, Euclidean 8-connected Dijkstra (scipy csgraph)."""
    t0 = time.perf_counter()
    grid = OccupancyGrid(scene.bounds, n, scene.obstacles)
    g = grid.graph()
    s, t = grid.entry(scene.start), grid.entry(scene.goal)
    path, solved, t_search = np.zeros((0, 2)), False, math.nan
    if s is not None and t is not None:
        t1 = time.perf_counter()
        dist, pred = dijkstra(g, directed=True, indices=s, return_predecessors=True)
        t_search = (time.perf_counter() - t1) * 1e3
        if math.isfinite(dist[t]):
            path = np.vstack([scene.start, grid.xy[_chain(pred, s, t)], scene.goal])
            solved = True
    return PeerRun(path, (time.perf_counter() - t0) * 1e3, solved, t_search)


class BareDijkstra:
    """The floor: scipy's Dijkstra over a prebuilt Euclidean 8-connected grid graph (search only)."""

    def __init__(self, scene, n: int = 101):
        self.grid = OccupancyGrid(scene.bounds, n, scene.obstacles)
        self.g = self.grid.graph()
        self.s, self.t = self.grid.entry(scene.start), self.grid.entry(scene.goal)

    def __call__(self) -> float:
        t0 = time.perf_counter()
        dijkstra(self.g, directed=True, indices=self.s, return_predecessors=True)
        return (time.perf_counter() - t0) * 1e3


def pyastar(scene, n: int = 101) -> PeerRun:
    """pyastar2d on the same inflated occupancy grid (8-connected; its moves cost the cell weight)."""
    import pyastar2d
    t0 = time.perf_counter()
    grid = OccupancyGrid(scene.bounds, n, scene.obstacles)
    weights = np.where(grid.free, 1.0, np.inf).astype(np.float32).reshape(n, n)
    s, t = grid.entry(scene.start), grid.entry(scene.goal)
    path, solved = np.zeros((0, 2)), False
    if s is not None and t is not None:
        ij = pyastar2d.astar_path(weights, divmod(s, n), divmod(t, n), allow_diagonal=True)
        if ij is not None and len(ij):
            path = np.vstack([scene.start, grid.xy[ij[:, 0] * n + ij[:, 1]], scene.goal])
            solved = True
    return PeerRun(path, (time.perf_counter() - t0) * 1e3, solved)


# ---------------------------------------------------------------------------- OMPL 2.x (nanobind)
_OMPL_QUIET = False


def _ompl(seed: int = 1):
    global _OMPL_QUIET
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou
    if not _OMPL_QUIET:
        try:
            ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        except Exception:  # noqa: BLE001 - older/newer bindings: logging stays as it is
            pass
        ou.RNG.setSeed(seed)   # once, before any sampling: reproducible across runs of the bench
        _OMPL_QUIET = True
    return ob, og, ou


def ompl_problem(bounds, valid, resolution: float, start, goal):
    """An OMPL SimpleSetup on the rectangle ``bounds`` (xmin, xmax, ymin, ymax) with the Python validity checker
    ``valid``, motions checked every ``resolution`` (a fraction of the extent), and the start and goal set:
    (setup, space information, start state, goal state)."""
    ob, og, _ = _ompl()
    xmin, xmax, ymin, ymax = bounds
    space = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, float(xmin))
    b.setHigh(0, float(xmax))
    b.setLow(1, float(ymin))
    b.setHigh(1, float(ymax))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution)
    st, gl = space.allocState(), space.allocState()
    st[0], st[1] = float(start[0]), float(start[1])
    gl[0], gl[1] = float(goal[0]), float(goal[1])
    ss.setStartAndGoalStates(st, gl)
    return ss, si, st, gl


def ompl_solution(ss, simplify: bool) -> np.ndarray:
    """The solved setup's path (N, 2), shortcut and smoothed first with ``simplify``."""
    if simplify:
        ss.simplifySolution()
    p = ss.getSolutionPath()
    return np.array([[p.getState(i)[0], p.getState(i)[1]] for i in range(p.getStateCount())])


def ompl_plan(scene, planner: str, budget_s: float, simplify: bool = False,
              resolution: float = 0.001) -> PeerRun:
    """OMPL on R^2 with a plain-Python validity checker against the exact discs.

    ``planner`` is "RRTstar" (runs for the whole budget, then returns its best path) or
    "RRTConnect" (returns the first path; with ``simplify`` the path is shortcut and smoothed).
    Validity checking resolution ``resolution`` (fraction of the space's extent) along motions.
    """
    _, og, _ = _ompl()
    discs = [tuple(map(float, row)) for row in np.asarray(scene.obstacles, float).reshape(-1, 3)]
    sq = [(x, y, r * r) for x, y, r in discs]

    def valid(state) -> bool:
        x, y = state[0], state[1]
        for cx, cy, r2 in sq:
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy <= r2:
                return False
        return True

    t0 = time.perf_counter()
    ss, si, _, _ = ompl_problem(scene.bounds, valid, resolution, scene.start, scene.goal)
    ss.setPlanner(og.RRTstar(si) if planner == "RRTstar" else og.RRTConnect(si))
    ss.solve(budget_s)
    solved = bool(ss.haveExactSolutionPath())
    path = ompl_solution(ss, simplify) if solved else np.zeros((0, 2))
    return PeerRun(path, (time.perf_counter() - t0) * 1e3, solved)
