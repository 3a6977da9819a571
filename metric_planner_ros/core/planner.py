"""Geodesic planner that reads the metric field: grid Dijkstra, continuous refinement, exact verification.

Pipeline for one request (each stage timed):
  field   H(s) from the network on the half-spacing lattice of the grid (cached per scene);
  graph   edge costs by Simpson's rule on that lattice, geometric guard, CSR graph (cached per scene);
  search  scipy.sparse.csgraph Dijkstra from the start's node (compiled code);
  refine  L-BFGS on the discretised path cost under log-Euclidean-interpolated G, endpoints fixed;
  verify  exact clearance of the polyline against the (inflated) discs, exact-model cost in float64.
"""
from __future__ import annotations

import copy
import functools
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from . import jit
from .checkpoint import SHIPPED, load_checkpoint
from .cost import path_cost, polyline_cost
from .fastfield import (NumpyParams, SlotTables, bound_sym_np, compose_tables, expsym_np, is_plain_metricnet,
                        lattice_tiles)
from .fastrefine import PathObjective, refine_path
from .geometry import inflate, polyline_clearance, polyline_length, resample_polyline, segment_point_distance, segments_clearance
from .lie import expsym
from .model import MetricNet, ModelConfig
from .scene import Scene, inside_bounds, occupied_by

REASONS = ("START_OUTSIDE_MAP", "GOAL_OUTSIDE_MAP", "START_OCCUPIED", "GOAL_OCCUPIED", "NO_VALID_PATH",
           "PATH_IN_COLLISION", "INVALID_INPUT")

FIELD_CUTOFF = 1e-9   # lattice field: kernel terms provably below this on a whole tile are skipped (fastfield)
EXACT_CUTOFF = 1e-15  # exact (float64) path costs: the same, far below float64 rounding of H

OFFSETS_8 = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
OFFSETS_16 = OFFSETS_8 + [(1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)]


@dataclass
class PlanResult:
    """Outcome of one plan request. On failure ``path`` is empty and ``reason`` names the cause."""

    success: bool
    collision_free: bool
    reason: str
    message: str
    path: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    cost: float = math.inf          # metric cost of the returned path (exact model, float64)
    cost_grid: float = math.inf     # metric cost of the grid path before refinement
    length: float = math.inf        # Euclidean length
    clearance: float = -math.inf    # exact min distance to the (inflated) disc rims
    refined: bool = False
    timings: dict[str, float] = field(default_factory=dict)  # milliseconds per stage

    def to_dict(self, with_path: bool = True) -> dict[str, Any]:
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None
        d = {"success": self.success, "collision_free": self.collision_free, "reason": self.reason,
             "message": self.message, "start": self.start.tolist(), "goal": self.goal.tolist(),
             "cost": num(self.cost), "cost_grid": num(self.cost_grid), "length": num(self.length),
             "clearance": num(self.clearance), "refined": self.refined,
             "time_ms": self.timings.get("total", 0.0), "timings": dict(self.timings)}
        if with_path:
            d["path"] = self.path.tolist()
        return d


class _Lattice:
    """Grid nodes, the half-spacing lattice that holds every edge midpoint, and the edge tables."""

    def __init__(self, bounds, n: int, offsets):
        xmin, xmax, ymin, ymax = bounds
        self.bounds, self.n = bounds, n
        self.hx, self.hy = (xmax - xmin) / (n - 1), (ymax - ymin) / (n - 1)
        self.m = 2 * n - 1                                       # half lattice side
        self.hxs = np.linspace(xmin, xmax, self.m)
        self.hys = np.linspace(ymin, ymax, self.m)
        hx, hy = np.meshgrid(self.hxs, self.hys, indexing="xy")
        self.half_points = np.stack([hx.ravel(), hy.ravel()], -1)   # row-major in (y, x)
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")  # i: row (y), j: col (x)
        ii, jj = ii.ravel(), jj.ravel()
        self.nodes = np.stack([xmin + jj * self.hx, ymin + ii * self.hy], -1)
        off = np.array(offsets)                                  # (D,2) as (dj, di)
        ti, tj = ii[:, None] + off[None, :, 1], jj[:, None] + off[None, :, 0]
        valid = (ti >= 0) & (ti < n) & (tj >= 0) & (tj < n)
        self.src = np.repeat(np.arange(n * n), len(off)).reshape(n * n, -1)[valid]
        self.dst = (ti * n + tj)[valid]
        half = lambda i, j: i * self.m + j
        self.h_src = half(2 * ii, 2 * jj)[:, None].repeat(len(off), 1)[valid]
        self.h_dst = half(2 * ti, 2 * tj)[valid]
        self.h_mid = half(2 * ii[:, None] + off[None, :, 1], 2 * jj[:, None] + off[None, :, 0])[valid]
        self.delta = np.stack([off[:, 0] * self.hx, off[:, 1] * self.hy], -1)[None].repeat(n * n, 0)[valid]
        self.indptr = np.concatenate([[0], np.cumsum(valid.sum(1))])
        self.max_edge = float(np.max(np.hypot(self.delta[:, 0], self.delta[:, 1])))
        # dense (node, offset) layout of the edges: CSR data = dense.ravel()[valid_flat]
        self.offsets = [tuple(int(v) for v in o) for o in off]
        self.valid_flat = np.flatnonzero(valid.ravel())
        self.mirror = [self.offsets.index((-dj, -di)) for dj, di in self.offsets]
        self.positive = [k for k, (dj, di) in enumerate(self.offsets) if (di, dj) > (0, 0)]
        self.dj, self.di = off[:, 0].astype(np.int64), off[:, 1].astype(np.int64)
        self.mirror_arr = np.array(self.mirror, dtype=np.int64)
        self.positive_arr = np.array(self.positive, dtype=np.int64)
        self._tiles: dict = {}

    def tiles(self, half: bool, side: int):
        """Tile order of the half lattice (half=True) or of the nodes: (permutation, ranges, the points
        in that order), cached."""
        key = (half, side)
        if key not in self._tiles:
            perm, ranges = lattice_tiles(self.m if half else self.n, side)
            pts = (self.half_points if half else self.nodes)[perm]
            self._tiles[key] = (perm, ranges, pts)
        return self._tiles[key]

    def node_to_half(self, h: torch.Tensor) -> torch.Tensor:
        """Node-lattice field (n*n, C) -> half lattice (m*m, C): midpoints get the mean of their nodes."""
        n, m = self.n, self.m
        hn = h.reshape(n, n, -1)
        out = torch.empty(m, m, hn.shape[-1], dtype=h.dtype)
        out[0::2, 0::2] = hn
        out[0::2, 1::2] = 0.5 * (hn[:, :-1] + hn[:, 1:])
        out[1::2, 0::2] = 0.5 * (hn[:-1] + hn[1:])
        out[1::2, 1::2] = 0.25 * (hn[:-1, :-1] + hn[:-1, 1:] + hn[1:, :-1] + hn[1:, 1:])
        return out.reshape(m * m, -1)

    def node_of(self, p) -> int:
        xmin, _, ymin, _ = self.bounds
        j = int(np.clip(round((p[0] - xmin) / self.hx), 0, self.n - 1))
        i = int(np.clip(round((p[1] - ymin) / self.hy), 0, self.n - 1))
        return i * self.n + j

    def nodes_near(self, p, radius: float) -> np.ndarray:
        xmin, _, ymin, _ = self.bounds
        j0 = max(0, int(math.floor((p[0] - radius - xmin) / self.hx)))
        j1 = min(self.n - 1, int(math.ceil((p[0] + radius - xmin) / self.hx)))
        i0 = max(0, int(math.floor((p[1] - radius - ymin) / self.hy)))
        i1 = min(self.n - 1, int(math.ceil((p[1] + radius - ymin) / self.hy)))
        if j0 > j1 or i0 > i1:
            return np.zeros(0, dtype=int)
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        return (ii * self.n + jj).ravel()

    def interpolate(self, field: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """Bilinear interpolation of a half-lattice field (m*m, C) at points q (P,2); differentiable in q."""
        xmin, xmax, ymin, ymax = self.bounds
        fx = ((q[:, 0] - xmin) / (xmax - xmin) * (self.m - 1)).clamp(0, self.m - 1 - 1e-9)
        fy = ((q[:, 1] - ymin) / (ymax - ymin) * (self.m - 1)).clamp(0, self.m - 1 - 1e-9)
        j0, i0 = fx.floor().long(), fy.floor().long()
        tx, ty = (fx - j0)[:, None], (fy - i0)[:, None]
        f = lambda i, j: field[i * self.m + j]
        return ((1 - ty) * ((1 - tx) * f(i0, j0) + tx * f(i0, j0 + 1))
                + ty * ((1 - tx) * f(i0 + 1, j0) + tx * f(i0 + 1, j0 + 1)))


class _Prepared:
    """Per-scene cache: H on the half lattice and the guarded search graph: a dense (nodes, offsets) cost
    array (+inf: no edge) for the compiled search, or CSR arrays (indptr, indices, data) for scipy's."""

    def __init__(self, h_half, graph, t_field: float, t_graph: float, tables=None):
        self.h_half, self.graph, self.t_field, self.t_graph = h_half, graph, t_field, t_graph
        self.tables = tables          # fastfield.SlotTables of the scene (stock MetricNet), else None
        self.trees: dict[int, tuple] = {}   # goal node -> (dist, pred) of Dijkstra from the goal
        self.goal_node = None         # (entry node of the goal,) once computed

    def csr(self, lat: "_Lattice") -> tuple:
        """The graph as CSR arrays, edges in (node, offset) order, whichever form it is kept in."""
        if isinstance(self.graph, tuple):
            return self.graph
        return jit.dense_to_csr(self.graph, lat.n, lat.dj, lat.di)


class MetricPlanner:
    """Plans geodesics of the learned metric G(s) = exp(H(s)) on a grid, then refines and verifies them."""

    OPTIONS = ("grid_size", "neighbourhood", "guard", "guard_margin", "robot_radius", "refine", "refine_iters",
               "cost_step", "cache_size", "field_resolution", "search_stride", "backend")

    def __init__(self, model: MetricNet, meta: dict | None = None, **options):
        self.model = model.double().eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        # float32 twin for the lattice field (memory-bound elementwise work: ~2x faster); exact path
        # costs and verification use the float64 model.
        self._model32 = copy.deepcopy(self.model).float()
        self.meta = dict(meta or {})
        self.grid_size, self.neighbourhood, self.guard, self.guard_margin = 101, 16, True, 0.002
        self.robot_radius, self.refine, self.refine_iters, self.cost_step, self.cache_size = 0.0, True, 10, 0.01, 8
        self.field_resolution = "node"
        self.search_stride = 2        # search graph on every 2nd lattice node; edge midpoints on the lattice
        self.backend = "auto"         # compiled kernels (core.jit) when numba is there, else numpy; same results
        self._fast = is_plain_metricnet(self.model)   # numpy composer applies (else the model's lie_field)
        self._np_params = None                        # numpy Encoder+Router, used when it matches torch
        if self._fast:
            try:
                npp = NumpyParams(self.model)
                self._np_params = npp if npp.check(self.model) else None
            except (TypeError, AttributeError, KeyError, ValueError):
                self._np_params = None
        self._compiled_params = None                  # Encoder+Router+tables in one compiled call (core.jit)
        if self._np_params is not None and jit.AVAILABLE:
            cp = jit.CompiledParams(self._np_params)
            self._compiled_params = cp if cp.usable else None
        self._lattices: dict[tuple, _Lattice] = {}
        self._cache: OrderedDict[tuple, _Prepared] = OrderedDict()
        self.configure(**options)
        if self.compiled:
            self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load from numba's on-disk cache) every kernel a plan runs, on a tiny scene, so that
        the first real request is not the one that pays for it. Changes no state of this planner."""
        tmp = copy.copy(self)
        tmp._lattices, tmp._cache = {}, OrderedDict()
        tmp.grid_size, tmp.refine, tmp.refine_iters = 21, True, 2
        scene = Scene(name="warm-up", bounds=(-1.0, 1.0, -1.0, 1.0), start=np.array([-0.8, -0.8]),
                      goal=np.array([0.8, 0.8]), obstacles=np.array([[0.0, 0.05, 0.2]]))
        tmp.plan(scene)
        tmp.metric_field(scene, np.linspace(-1, 1, 3), np.linspace(-1, 1, 3))

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(cls, path: str | Path | None = None, **options) -> "MetricPlanner":
        """Load a checkpoint (None = the shipped weights; an untrained seed-0 model if none ship)."""
        if path is None and not SHIPPED.is_file():
            torch.manual_seed(0)
            return cls(MetricNet(ModelConfig()), meta={"untrained": True, "source": "seed 0, no shipped weights"},
                       **options)
        model, meta = load_checkpoint(SHIPPED if path is None else path)
        meta = dict(meta, source=str(SHIPPED if path is None else path))
        return cls(model, meta=meta, **options)

    def configure(self, **options) -> None:
        """Change options; a bad value raises ValueError naming it and changes nothing."""
        unknown = set(options) - set(self.OPTIONS)
        if unknown:
            raise ValueError(f"unknown planner option(s): {sorted(unknown)}")
        checks = {
            "grid_size": lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 11 <= v <= 1001,
            "neighbourhood": lambda v: v in (8, 16) and not isinstance(v, bool),
            "guard": lambda v: isinstance(v, bool),
            "refine": lambda v: isinstance(v, bool),
            "guard_margin": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 1,
            "robot_radius": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 10,
            "refine_iters": lambda v: isinstance(v, int) and 0 <= v <= 1000,
            "cost_step": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and 1e-4 <= v <= 1,
            "cache_size": lambda v: isinstance(v, int) and 1 <= v <= 1024,
            "field_resolution": lambda v: v in ("node", "half"),
            "search_stride": lambda v: v in (1, 2) and not isinstance(v, bool),
            "backend": lambda v: v in ("auto", "numpy") or (v == "jit" and jit.AVAILABLE),
        }
        limits = {"grid_size": "an int in [11, 1001]", "neighbourhood": "8 or 16", "guard": "a bool",
                  "refine": "a bool", "guard_margin": "a number in [0, 1)", "robot_radius": "a number in [0, 10)",
                  "refine_iters": "an int in [0, 1000]", "cost_step": "a number in [1e-4, 1]",
                  "cache_size": "an int in [1, 1024]", "field_resolution": "'node' or 'half'",
                  "search_stride": "1 or 2",
                  "backend": "'auto', 'numpy' or 'jit' (" + ("available" if jit.AVAILABLE else
                                                           f"not available here: {jit.WHY_NOT}") + ")"}
        for k, v in options.items():
            if not checks[k](v):
                raise ValueError(f"planner option {k}={v!r} rejected: must be {limits[k]}")
        for k, v in options.items():
            setattr(self, k, int(v) if k in ("grid_size", "neighbourhood", "search_stride") else v)
        if options:
            self._cache.clear()

    @property
    def compiled(self) -> bool:
        """True when this planner runs the compiled kernels of core.jit (option ``backend``)."""
        return self.backend == "jit" or (self.backend == "auto" and jit.AVAILABLE)

    @property
    def _kernels(self) -> str:
        return "jit" if self.compiled else "numpy"

    def clear_cache(self) -> None:
        """Forget every cached per-scene field and graph (the next plan on any scene starts cold)."""
        self._cache.clear()

    # ------------------------------------------------------------------ metric
    def _tensors(self, scene: Scene, goal=None):
        obs = torch.tensor(np.array(scene.obstacles), dtype=torch.float64)
        g = torch.tensor(np.array(scene.goal if goal is None else goal), dtype=torch.float64)
        return obs, g

    def metric_fn(self, scene: Scene, goal=None):
        """points (P,2) tensor -> G (P,2,2) float64 for this scene (exact network evaluation)."""
        obs, g = self._tensors(scene, goal)
        params = self.model.slot_params(obs, g)
        return lambda pts: self.model.metric(obs, g, pts, params)

    def metric_field(self, scene: Scene, xs, ys) -> np.ndarray:
        """G at the lattice xs × ys: array (len(ys), len(xs), 2, 2), float64."""
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        gx, gy = np.meshgrid(xs, ys, indexing="xy")
        pts = np.stack([gx.ravel(), gy.ravel()], -1)
        if self._fast:
            h = bound_sym_np(compose_tables(self._tables(scene, scene.goal), pts, np.float64, backend=self._kernels),
                             self.model.cfg.h_max)
            gxx, gxy, gyy = expsym_np(h)
            return np.stack([gxx, gxy, gxy, gyy], -1).reshape(len(ys), len(xs), 2, 2)
        with torch.no_grad():
            g = self.metric_fn(scene)(torch.as_tensor(pts))
        return g.numpy().reshape(len(ys), len(xs), 2, 2)

    def _tables(self, scene: Scene, goal) -> SlotTables:
        """Per-(keypoint, slot) constants of the stock composer for this scene (float64 model)."""
        obstacles = np.asarray(scene.obstacles, float).reshape(-1, 3)
        goal = np.asarray(scene.goal if goal is None else goal, float).reshape(2)
        if self.compiled and self._compiled_params is not None:
            return self._compiled_params(obstacles, goal)
        if self._np_params is not None:
            params, mask = self._np_params(obstacles, goal)
        else:
            obs, g = self._tensors(scene, goal)
            with torch.no_grad():
                params = self.model.slot_params(obs, g)
                mask = self.model.gate_mask(params)
        keypoints = np.concatenate([obstacles[:, :2], goal[None]], 0)
        radii = np.concatenate([obstacles[:, 2], [1.0]])
        return SlotTables(params, keypoints, radii, goal, mask)

    def _exact_cost(self, prep: "_Prepared", metric, path: np.ndarray) -> float:
        """Eq. (path_cost) of a polyline under the exact (float64) network metric, sub-steps <= cost_step."""
        if prep.tables is None:
            with torch.no_grad():
                return float(path_cost(metric(), torch.as_tensor(path), step=self.cost_step))
        if self.compiled:
            q, d = jit.path_samples(np.ascontiguousarray(path, dtype=np.float64), float(self.cost_step))
        else:
            seg = path[1:] - path[:-1]
            lens = np.hypot(seg[:, 0], seg[:, 1])
            k = np.maximum(np.ceil(lens / self.cost_step), 1).astype(np.intp)     # sub-steps per segment
            idx = np.repeat(np.arange(len(seg)), k)
            starts = np.cumsum(k) - k
            frac = ((np.arange(int(k.sum())) - np.repeat(starts, k)) + 0.5) / k[idx]
            q = path[:-1][idx] + frac[:, None] * seg[idx]
            d = seg[idx] / k[idx][:, None]
        # consecutive samples along the path form compact blocks; terms below 1e-15 on a whole block are
        # skipped (H changes by < 2e-14 per keypoint: exact in float64 for every practical purpose)
        many = prep.tables.K > 8
        step = 64 if many else len(q)
        ranges = [(i, min(i + step, len(q))) for i in range(0, len(q), step)]
        if self.compiled:
            h = jit.compose_rows(prep.tables, q, np.float64, ranges=ranges, cutoff=EXACT_CUTOFF if many else 0.0)
            return float(jit.metric_length(h, d, float(self.model.cfg.h_max)))
        h = bound_sym_np(compose_tables(prep.tables, q, np.float64, ranges=ranges, backend=self._kernels,
                                        cutoff=EXACT_CUTOFF if many else 0.0, threads=1), self.model.cfg.h_max)
        gxx, gxy, gyy = expsym_np(h)
        return float(np.sqrt(gxx * d[:, 0] ** 2 + 2.0 * gxy * d[:, 0] * d[:, 1] + gyy * d[:, 1] ** 2 + 1e-300).sum())

    def path_cost(self, scene: Scene, path: np.ndarray, goal=None) -> float:
        """Eq. (path_cost) of a polyline under this scene's metric, float64, sub-steps ≤ cost_step."""
        if len(path) < 2:
            return 0.0
        with torch.no_grad():
            return float(path_cost(self.metric_fn(scene, goal), torch.as_tensor(np.asarray(path, float)),
                                   step=self.cost_step))

    # ------------------------------------------------------------------ preparation (cached)
    def graph_size(self) -> int:
        """Nodes per side of the search graph: grid_size, or every 2nd node of it with search_stride=2."""
        return self.grid_size if self.search_stride == 1 else (self.grid_size + 2) // 2

    def _lattice(self, bounds) -> _Lattice:
        key = (tuple(bounds), self.graph_size(), self.neighbourhood)
        if key not in self._lattices:
            if len(self._lattices) >= 4:
                self._lattices.pop(next(iter(self._lattices)))
            offsets = OFFSETS_16 if self.neighbourhood == 16 else OFFSETS_8
            self._lattices[key] = _Lattice(tuple(bounds), self.graph_size(), offsets)
        return self._lattices[key]

    def _prepare(self, scene: Scene, goal: np.ndarray, lat: _Lattice) -> _Prepared:
        key = (scene.key(), goal.tobytes(), self.grid_size, self.neighbourhood, self.guard, self.guard_margin,
               self.robot_radius, self.field_resolution, self.search_stride)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        t0 = time.perf_counter()
        # network at every node and edge midpoint (search_stride=2: that is the grid_size lattice), or at
        # the nodes only with log-Euclidean midpoints (search_stride=1, field_resolution="node")
        half = self.search_stride == 2 or self.field_resolution == "half"
        pts = lat.half_points if half else lat.nodes
        tables = None
        h_half = None
        if self._fast:
            tables = self._tables(scene, goal)
            # tiles of 16x16 points for the compiled Composer (finer cut-off, no per-call overhead: ~10%
            # faster than 32x32 on the paper scenes); numpy pays per call, so 32x32 up to 8 keypoints
            perm, ranges, tile_pts = lat.tiles(half, 16 if self.compiled or tables.K > 8 else 32)
            if half and self.compiled:          # compiled: bound, expsym and the scatter to row-major in one pass
                hc = jit.compose_rows(tables, tile_pts, np.float32, ranges=ranges, cutoff=FIELD_CUTOFF)
                h_half = np.empty((len(pts), 3))
                gxx, gxy, gyy = np.empty(len(pts)), np.empty(len(pts)), np.empty(len(pts))
                jit.lattice_metric(hc, perm, float(self.model.cfg.h_max), h_half, gxx, gxy, gyy)
            else:
                h = np.empty((len(pts), 3))
                h[perm] = compose_tables(tables, tile_pts, np.float32, ranges=ranges, cutoff=FIELD_CUTOFF,
                                         backend=self._kernels)
                h = bound_sym_np(h, self.model.cfg.h_max)
        else:
            obs, g = self._tensors(scene, goal)
            with torch.no_grad():
                h = self._model32.lie_field(obs.float(), g.float(), torch.as_tensor(pts).float()).double().numpy()
        if h_half is None:
            h_half = h if half else _node_to_half(h, lat.n)
            gxx, gxy, gyy = expsym_np(h_half)
        t1 = time.perf_counter()
        discs = inflate(scene.obstacles, self.robot_radius)
        if self.compiled:
            if self.guard and len(discs):
                xmin, _, ymin, _ = lat.bounds
                bad = jit.guard_mask(lat.n, float(xmin), float(ymin), lat.hx, lat.hy, lat.max_edge, lat.dj, lat.di,
                                     lat.mirror_arr, lat.positive_arr, np.ascontiguousarray(discs, dtype=np.float64),
                                     float(self.guard_margin))
            else:
                bad = np.zeros((lat.n * lat.n, len(lat.offsets)), dtype=bool)
            graph = jit.edge_costs(gxx, gxy, gyy, lat.m, lat.n, lat.hx, lat.hy, lat.dj, lat.di, lat.mirror_arr,
                                   lat.positive_arr, bad)
        else:
            cost = _edge_costs(lat, gxx, gxy, gyy)
            if self.guard:
                keep = ~self._guarded(lat, discs).ravel()[lat.valid_flat]
                c = np.concatenate([[0], np.cumsum(keep)])
                graph = (c[lat.indptr], lat.dst[keep], cost[keep])
            else:
                graph = (lat.indptr, lat.dst, cost)
        t2 = time.perf_counter()
        prep = _Prepared(h_half, graph, (t1 - t0) * 1e3, (t2 - t1) * 1e3, tables)
        self._cache[key] = prep
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return prep

    def _guarded(self, lat: _Lattice, discs: np.ndarray) -> np.ndarray:
        """Edges whose exact segment-to-disc clearance is <= guard_margin, as a dense (n, n, D) mask.

        Only edges from nodes near a disc are tested; each undirected edge is tested once (from the
        end with the positive offset) and both directions are removed, so the graph stays symmetric.
        """
        n, margin = lat.n, self.guard_margin
        bad = np.zeros((n, n, len(lat.offsets)), dtype=bool)
        pos = lat.positive
        di = np.array([lat.offsets[k][1] for k in pos])
        dj = np.array([lat.offsets[k][0] for k in pos])
        neg = np.array([lat.mirror[k] for k in pos])
        xmin, _, ymin, _ = lat.bounds
        for x, y, r in discs:
            reach = r + lat.max_edge + margin
            j0 = max(0, int(math.floor((x - reach - xmin) / lat.hx)))
            j1 = min(n - 1, int(math.ceil((x + reach - xmin) / lat.hx)))
            i0 = max(0, int(math.floor((y - reach - ymin) / lat.hy)))
            i1 = min(n - 1, int(math.ceil((y + reach - ymin) / lat.hy)))
            if j0 > j1 or i0 > i1:
                continue
            ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
            ii, jj = ii.ravel()[:, None], jj.ravel()[:, None]
            ti, tj = ii + di[None], jj + dj[None]                               # (B, D/2) edge ends
            ok = (ti >= 0) & (ti < n) & (tj >= 0) & (tj < n)
            ax, ay = xmin + jj * lat.hx, ymin + ii * lat.hy
            ex, ey = dj[None] * lat.hx, di[None] * lat.hy
            t = np.clip(((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
            d = np.hypot(x - (ax + t * ex), y - (ay + t * ey)) - r
            hit = ok & (d <= margin)
            rows, cols = np.nonzero(hit)
            bad[ii[rows, 0], jj[rows, 0], np.array(pos)[cols]] = True
            bad[ti[rows, cols], tj[rows, cols], neg[cols]] = True
        return bad

    # ------------------------------------------------------------------ planning
    def _fail(self, reason, message, start, goal, t_start, timings=None) -> PlanResult:
        timings = dict(timings or {})
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        return PlanResult(False, False, reason, message, np.zeros((0, 2)), np.asarray(start, float),
                          np.asarray(goal, float), timings=timings)

    def relax_goal(self, goal: np.ndarray, discs: np.ndarray, bounds, tolerance: float) -> np.ndarray | None:
        """Nearest free point within ``tolerance`` of an obstructed goal (GetPlan semantics), else None."""
        if tolerance <= 0:
            return None
        cands = []
        for x, y, r in discs:
            v = goal - np.array([x, y])
            n = np.hypot(*v)
            u = v / n if n > 1e-12 else np.array([1.0, 0.0])
            cands.append(np.array([x, y]) + u * (r + 1e-6 + self.guard_margin))
        ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        for rad in np.linspace(tolerance / 16, tolerance, 16):
            cands.extend(goal + rad * np.stack([np.cos(ang), np.sin(ang)], -1))
        cands = np.array(cands)
        d = np.hypot(*(cands - goal).T)
        for i in np.argsort(d):
            p = cands[i]
            if d[i] <= tolerance and inside_bounds(p, bounds) and len(occupied_by(p, discs, self.guard_margin)) == 0:
                return p
        return None

    def plan(self, scene: Scene, start=None, goal=None, goal_tolerance: float = 0.0) -> PlanResult:
        """Plan from start to goal (default: the scene's) on the scene's discs; never raises on bad points."""
        t_start = time.perf_counter()
        start = np.asarray(scene.start if start is None else start, float).reshape(-1)
        goal = np.asarray(scene.goal if goal is None else goal, float).reshape(-1)
        if start.shape != (2,) or goal.shape != (2,) or not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            return self._fail("INVALID_INPUT", f"start {start.tolist()} / goal {goal.tolist()} must be finite [x, y]",
                              start[:2] if start.size >= 2 else np.zeros(2), goal[:2] if goal.size >= 2 else np.zeros(2), t_start)
        if not (isinstance(goal_tolerance, (int, float)) and math.isfinite(goal_tolerance) and goal_tolerance >= 0):
            return self._fail("INVALID_INPUT", f"goal tolerance must be finite and >= 0, got {goal_tolerance!r}",
                              start, goal, t_start)
        bounds = scene.bounds
        discs = inflate(scene.obstacles, self.robot_radius)
        if not inside_bounds(start, bounds):
            return self._fail("START_OUTSIDE_MAP", f"start {start.tolist()} outside bounds {list(bounds)}", start, goal, t_start)
        if not inside_bounds(goal, bounds):
            return self._fail("GOAL_OUTSIDE_MAP", f"goal {goal.tolist()} outside bounds {list(bounds)}", start, goal, t_start)
        if len(occupied_by(start, discs)):
            return self._fail("START_OCCUPIED", f"start {start.tolist()} inside obstacle(s) "
                              f"{occupied_by(start, discs).tolist()} (robot_radius {self.robot_radius})", start, goal, t_start)
        if len(occupied_by(goal, discs)):
            relaxed = self.relax_goal(goal, discs, bounds, goal_tolerance)
            if relaxed is None:
                return self._fail("GOAL_OCCUPIED", f"goal {goal.tolist()} inside obstacle(s) "
                                  f"{occupied_by(goal, discs).tolist()} and no free point within tolerance "
                                  f"{goal_tolerance}", start, goal, t_start)
            goal = relaxed

        lat = self._lattice(bounds)
        prep = self._prepare(scene, goal, lat)
        timings = {"field": prep.t_field, "graph": prep.t_graph}
        t0 = time.perf_counter()
        s_node = self._entry_node(lat, start, discs)
        if prep.goal_node is None:          # the goal is part of the cache key: its entry node is too
            prep.goal_node = (self._entry_node(lat, goal, discs),)
        t_node = prep.goal_node[0]
        grid_path = None
        if s_node is not None and t_node is not None:
            # edge costs and the guard are symmetric, so one Dijkstra tree from the goal answers every
            # start on this scene: it is cached with the scene's graph
            tree = prep.trees.get(t_node)
            if tree is None:
                if isinstance(prep.graph, tuple):
                    tree = _shortest_tree(prep.graph, t_node)
                else:
                    tree = jit.dijkstra_grid(prep.graph, lat.n, lat.dj, lat.di, t_node)
                prep.trees[t_node] = tree
            dist, pred = tree
            if math.isfinite(dist[s_node]):
                if self.compiled:
                    chain = jit.chain(pred, s_node, t_node)
                else:
                    chain = [s_node]
                    while chain[-1] != t_node:
                        chain.append(int(pred[chain[-1]]))
                grid_path = np.vstack([start, lat.nodes[chain], goal])
        timings["search"] = (time.perf_counter() - t0) * 1e3
        if grid_path is None:
            return self._fail("NO_VALID_PATH", "no path from start to goal on the "
                              f"{lat.n}x{lat.n} grid{' with the geometric guard' if self.guard else ''}",
                              start, goal, t_start, timings)
        grid_path = _dedupe(grid_path)

        t0 = time.perf_counter()
        metric = functools.lru_cache(maxsize=1)(lambda: self.metric_fn(scene, goal))   # torch fallback only
        cost_grid = self._exact_cost(prep, metric, grid_path)
        path, cost, refined = grid_path, cost_grid, False
        clear_grid = math.inf if self.guard else polyline_clearance(grid_path, discs)   # used without the guard
        verified = None if self.guard else clear_grid   # exact clearance of `path`, when already computed
        t_clear = 0.0                                     # time of exact clearance checks (reported as verify)
        if self.refine and self.refine_iters > 0 and len(grid_path) > 2:
            cand = self._refine(lat, prep, grid_path, discs if self.guard else np.zeros((0, 3)))
            if cand is not None:
                t_c = time.perf_counter()
                clear_c = polyline_clearance(cand, discs)
                t_clear = time.perf_counter() - t_c
                ok_geom = clear_c > self.guard_margin if (self.guard or clear_grid > 0) else True
                inside = np.all((cand[:, 0] >= bounds[0]) & (cand[:, 0] <= bounds[1]) &
                                (cand[:, 1] >= bounds[2]) & (cand[:, 1] <= bounds[3]))
                if ok_geom and inside:
                    c_cost = self._exact_cost(prep, metric, cand)
                    if c_cost < cost_grid:
                        path, cost, refined, verified = cand, c_cost, True, clear_c
        timings["refine"] = (time.perf_counter() - t0 - t_clear) * 1e3

        t0 = time.perf_counter()
        # exact clearance of the returned polyline (the refined one's was computed above, on this very array)
        clearance = polyline_clearance(path, discs) if verified is None else verified
        free = clearance > 0
        timings["verify"] = (time.perf_counter() - t0 + t_clear) * 1e3
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        reason, message = ("", "ok") if free else (
            "PATH_IN_COLLISION", f"the metric geodesic penetrates an obstacle (clearance {clearance:.4f}); "
                                 "enable the geometric guard to exclude such paths")
        return PlanResult(free, free, reason, message, path, start, goal, cost=cost, cost_grid=cost_grid,
                          length=polyline_length(path), clearance=clearance, refined=refined, timings=timings)

    def _entry_node(self, lat: _Lattice, p: np.ndarray, discs: np.ndarray) -> int | None:
        """The grid node a point joins: nearest node reachable by a straight segment that passes the guard."""
        if self.compiled:
            xmin, _, ymin, _ = lat.bounds
            node = jit.entry_node(float(p[0]), float(p[1]), float(xmin), float(ymin), lat.hx, lat.hy, lat.n,
                                  2.5 * max(lat.hx, lat.hy), np.ascontiguousarray(discs, dtype=np.float64).reshape(-1, 3),
                                  float(self.guard_margin), bool(self.guard))
            return None if node < 0 else int(node)
        near = lat.nodes_near(p, 2.5 * max(lat.hx, lat.hy))
        if len(near) == 0:
            return None
        pts = lat.nodes[near]
        d = np.hypot(*(pts - p).T)
        if self.guard and len(discs):
            ok = segments_clearance(np.repeat(p[None], len(pts), 0), pts, discs) > self.guard_margin
            near, d = near[ok], d[ok]
        return int(near[np.argmin(d)]) if len(near) else None

    def _refine(self, lat: _Lattice, prep: _Prepared, path: np.ndarray, discs: np.ndarray) -> np.ndarray | None:
        """Minimise the discretised path cost under interpolated G over the interior waypoints (L-BFGS).

        The grid path is resampled to 8-64 points (about one per lattice spacing); the objective and its
        analytic gradient are in core.fastrefine. With the guard on, a quadratic penalty keeps waypoints
        and segment midpoints outside the discs grown by twice the guard margin plus the sag a
        half-segment can have inside that circle; the caller verifies the result with exact geometry.
        """
        n = min(max(len(path) * self.search_stride, 8), 64)
        init = resample_polyline(path, n)
        spacing = polyline_length(init) / (n - 1)
        r = discs[:, 2]
        radii = r + 2 * self.guard_margin + spacing * spacing / (32.0 * np.maximum(r, 1e-6))
        obj = PathObjective(prep.h_half, lat.bounds, lat.m, init[0], init[-1], discs[:, :2], radii)
        return refine_path(obj, init, self.refine_iters, backend=self._kernels)


def _shortest_tree(csr: tuple, source: int):
    """(dist, pred) of scipy's csgraph Dijkstra from ``source`` on CSR arrays (the numpy backend's search)."""
    indptr, indices, data = csr
    graph = csr_matrix((data, indices, indptr), shape=(len(indptr) - 1,) * 2)
    return dijkstra(graph, directed=True, indices=source, return_predecessors=True)


def _node_to_half(h: np.ndarray, n: int) -> np.ndarray:
    """Node-lattice field (n*n, C) -> half lattice (m*m, C): midpoints get the mean of their nodes."""
    m = 2 * n - 1
    hn = h.reshape(n, n, -1)
    out = np.empty((m, m, hn.shape[-1]), dtype=h.dtype)
    out[0::2, 0::2] = hn
    out[0::2, 1::2] = 0.5 * (hn[:, :-1] + hn[:, 1:])
    out[1::2, 0::2] = 0.5 * (hn[:-1] + hn[1:])
    out[1::2, 1::2] = 0.25 * (hn[:-1, :-1] + hn[:-1, 1:] + hn[1:, :-1] + hn[1:, 1:])
    return out.reshape(m * m, -1)


def _edge_costs(lat: _Lattice, gxx: np.ndarray, gxy: np.ndarray, gyy: np.ndarray) -> np.ndarray:
    """Simpson's rule per edge, (f(a) + 4 f(mid) + f(b)) / 6 with f = sqrt(delta^T G delta), in CSR order.

    G lives on the half lattice (nodes at even indices, midpoints between). Each undirected edge is
    computed once, on strided views of the lattice, and written to both directions.
    """
    n, m = lat.n, lat.m
    G = [a.reshape(m, m) for a in (gxx, gxy, gyy)]
    dense = np.zeros((n, n, len(lat.offsets)))
    for k in lat.positive:
        dj, di = lat.offsets[k]
        dx, dy = dj * lat.hx, di * lat.hy
        cxx, cxy, cyy = dx * dx, 2.0 * dx * dy, dy * dy

        def f(rows, cols):
            return np.sqrt(G[0][rows, cols] * cxx + G[1][rows, cols] * cxy + G[2][rows, cols] * cyy)
        i0, i1 = max(0, -di), n - max(0, di)
        j0, j1 = max(0, -dj), n - max(0, dj)
        fn = f(slice(0, m, 2), slice(0, m, 2))
        mid = f(slice(2 * i0 + di, 2 * (i1 - 1) + di + 1, 2), slice(2 * j0 + dj, 2 * (j1 - 1) + dj + 1, 2))
        c = (fn[i0:i1, j0:j1] + 4.0 * mid + fn[i0 + di:i1 + di, j0 + dj:j1 + dj]) / 6.0
        dense[i0:i1, j0:j1, k] = c
        dense[i0 + di:i1 + di, j0 + dj:j1 + dj, lat.mirror[k]] = c
    return dense.reshape(-1)[lat.valid_flat]


def _edge_range(indptr: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Concatenated CSR edge ranges of the given nodes, vectorised."""
    starts, ends = indptr[nodes], indptr[nodes + 1]
    lens = ends - starts
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return np.arange(lens.sum()) + offs


def _dedupe(path: np.ndarray) -> np.ndarray:
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(path, axis=0)) > 1e-12, axis=1)
    return path[keep]
