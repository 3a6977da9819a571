"""The metric field G(s) = exp(H(s)) of one model, evaluated for scenes: compiled when it can be, else torch.

Two implementations of the metric exist, and only two:

* torch, the differentiable reference (``metric.model``, ``metric.lie``, ``metric.cost``): training
  and tests use it, and it is the fallback for any model the compiled kernels do not cover;
* compiled (numba): ``metric.router_kernel`` (Encoder + Router → per-scene tables),
  ``metric.composer_kernel`` (the Composer), ``metric.expsym_kernel`` (bound, ExpSym, exact costs).

``MetricField`` picks one per model: the compiled path when the model has the stock layout
(dense gating, 9 slots, the paper's MLP shapes) *and* its field agrees with the torch model's to
1e-9 on probe scenes when it is built; otherwise, or with ``backend="torch"``, the torch model.
"""
from __future__ import annotations

import copy
import math
import os

import numpy as np
import torch

from ..blas import single_threaded_blas
from .composer_kernel import SceneTables, compose_rows
from .cost import path_cost
from .expsym_kernel import lattice_metric, metric_length, path_samples
from .lie import bound_sym, expsym
from .model import MetricNet
from .router_kernel import CompiledRouter

FIELD_CUTOFF = 1e-9   # lattice field: kernel terms provably below this on a whole tile are skipped
EXACT_CUTOFF = 1e-15  # exact (float64) path costs: the same, far below float64 rounding of H
TILE = 16             # lattice tile side for the compiled Composer (finer cut-off, no per-call overhead)
BACKENDS = ("auto", "jit", "torch", "numpy")   # "numpy": the pre-0.2 name of the reference path = "torch"
# METRIC_PLANNER_JIT=0 in the environment: "auto" means the torch reference (the kernels of plan/ stay compiled)
AUTO_IS_TORCH = os.environ.get("METRIC_PLANNER_JIT", "1").strip().lower() in ("0", "false", "no", "off")


def is_stock_metricnet(model) -> bool:
    """True when the model computes H with the stock composer (the compiled path may apply)."""
    return (isinstance(model, MetricNet) and type(model).lie_field is MetricNet.lie_field
            and type(model).slot_params is MetricNet.slot_params and model.cfg.n_slots == 9)


class MetricField:
    """Evaluates one model's metric: per-scene tables, the lattice field, G at points, exact path costs."""

    def __init__(self, model: MetricNet, backend: str = "auto"):
        self.model = model
        # float32 twin for the torch lattice field (memory-bound elementwise work); exact costs use float64
        self._model32 = copy.deepcopy(model).float()
        self._router = None
        self._boxes = None            # (tile points, their bounding boxes) of the last lattice updated
        self.max_share = 0.4          # lattice_update: beyond this share of tiles to recompute, compute them all
        if is_stock_metricnet(model):
            router = CompiledRouter(model)
            if router.usable and self._agrees(router):
                self._router = router
        self.backend = "auto"
        self.set_backend(backend)

    def set_backend(self, backend: str) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "jit" and self._router is None:
            raise ValueError("backend 'jit': this model has no compiled field (not the stock layout, or its compiled "
                             "field disagrees with torch)")
        self.backend = backend

    @property
    def compiled(self) -> bool:
        """True when the compiled kernels compute this model's field (else the torch reference does)."""
        return self._router is not None and (self.backend == "jit" or (self.backend == "auto" and not AUTO_IS_TORCH))

    @property
    def h_max(self) -> float:
        return float(self.model.cfg.h_max)

    def _agrees(self, router: CompiledRouter, tol: float = 1e-9) -> bool:
        """The compiled field equals the torch model's (bounded H, relative ``tol``) on probe scenes."""
        rng = np.random.default_rng(0)
        with torch.no_grad():
            for k in (0, 1, 3):
                obs = np.column_stack([rng.uniform(-1, 1, (k, 2)), rng.uniform(0.1, 0.4, k)])
                goal = rng.uniform(-1, 1, 2)
                pts = rng.uniform(-1.5, 1.5, (64, 2))
                h_c = bound_sym(torch.as_tensor(compose_rows(router(obs, goal), pts).T), self.h_max).numpy()
                h_t = self.model.lie_field(torch.as_tensor(obs), torch.as_tensor(goal), torch.as_tensor(pts)).numpy()
                if not np.allclose(h_c, h_t, rtol=tol, atol=tol):
                    return False
        return True

    # ------------------------------------------------------------------ per scene
    def tables(self, obstacles, goal) -> SceneTables | None:
        """The scene's compiled Composer tables, or None on the torch path."""
        if not self.compiled:
            return None
        with single_threaded_blas():    # the Router's small products: OpenBLAS threads only cost here
            return self._router(obstacles, goal)

    def lattice(self, tables: SceneTables | None, obstacles, goal, points: np.ndarray, tiles) -> "LatticeField":
        """Bounded H (P,3), G = (gxx, gxy, gyy) at lattice points (P,2), float64, and a lower bound of G's
        eigenvalues over them (``LatticeField``).

        ``tiles`` = (perm, ranges, points[perm]) of ``composer_kernel.lattice_tiles`` (compiled path:
        the Composer runs in float32 tile by tile with the cut-off ``FIELD_CUTOFF``)."""
        P = len(points)
        if tables is not None:
            perm, ranges, tile_pts = tiles
            hc, live = compose_rows(tables, tile_pts, np.float32, ranges=ranges, cutoff=FIELD_CUTOFF, return_live=True)
            h = np.empty((P, 3))
            gxx, gxy, gyy = np.empty(P), np.empty(P), np.empty(P)
            starts, ends = _range_arrays(ranges)
            tile_lo = np.empty(len(ranges))
            lattice_metric(hc, perm, self.h_max, h, gxx, gxy, gyy, starts, ends, live, tile_lo)
            return LatticeField(h, gxx, gxy, gyy, tables, live, tile_lo)
        with torch.no_grad():
            h = self._model32.lie_field(torch.tensor(obstacles).float(), torch.tensor(goal).float(),
                                        torch.as_tensor(points).float()).double()
            return LatticeField(h.numpy(), *self.metric_components(h), None, None, None, self.eigen_floor(h))

    def lattice_update(self, prev: "LatticeField", tables: SceneTables | None, tiles):
        """The lattice field of a scene that differs from ``prev``'s in a few keypoints (discs moved, resized):
        only the tiles that a changed keypoint's kernels reach, before or after the change (``supports``), are
        composed again; every other tile keeps its values, which are bit-identical to a full ``lattice``
        (a tile's sum runs over its live keypoints in index order, and no changed one is live there).
        Returns (LatticeField, changed keypoints, recomputed tiles), or None when it does not apply (torch
        path, another goal or keypoint count) or does not pay: more than ``max_share`` of the tiles to
        recompute (``self.max_share``, 0.4: copying the rest then costs about as much as composing them;
        measured by bench/incremental.py)."""
        if tables is None or prev.tables is None:
            return None
        changed = tables.changed_keypoints(prev.tables)
        if changed is None:
            return None
        perm, ranges, tile_pts = tiles
        starts, ends = _range_arrays(ranges)
        dirty = np.zeros(len(ranges), dtype=bool)
        if len(changed):
            if self._boxes is None or self._boxes[0] is not tile_pts:
                self._boxes = (tile_pts, _tile_boxes(tile_pts, starts))
            boxes = self._boxes[1]
            cut = math.log(FIELD_CUTOFF)
            for tab in (prev.tables, tables):
                r2, g2 = tab.supports(cut)
                dirty |= _boxes_within(boxes, tab.keypoints[changed], r2[changed])
                g_changed = g2[changed]
                if np.any(g_changed > 0):
                    dirty |= _boxes_within(boxes, tab.goal.reshape(1, 2), g_changed.max(keepdims=True))
        if dirty.sum() > self.max_share * len(dirty):
            return None
        out = LatticeField(prev.h.copy(), prev.gxx.copy(), prev.gxy.copy(), prev.gyy.copy(), tables,
                           prev.live.copy(), prev.tile_lo.copy())
        idx = np.flatnonzero(dirty)
        if len(idx):
            hc, live = compose_rows(tables, tile_pts, np.float32, ranges=[ranges[i] for i in idx],
                                    cutoff=FIELD_CUTOFF, return_live=True)
            lo = np.empty(len(idx))
            lattice_metric(hc, perm, self.h_max, out.h, out.gxx, out.gxy, out.gyy, starts[idx], ends[idx], live, lo)
            out.live[idx], out.tile_lo[idx] = live, lo
        out.lambda_min = _eigen_bound(out.tile_lo)
        return out, len(changed), len(idx)

    @staticmethod
    def eigen_floor(h: torch.Tensor) -> float:
        """A lower bound of the eigenvalues of G = ExpSym(H) for bounded H components (P,3)."""
        a, b, c = h.unbind(-1)
        lo = 0.5 * (a + c) - torch.sqrt(0.25 * (a - c) ** 2 + b * b)
        return math.exp(min(float(lo.min()), 0.0)) * (1.0 - 1e-9) if len(lo) else 1.0

    @staticmethod
    def metric_components(h: torch.Tensor):
        """(gxx, gxy, gyy) numpy arrays of ExpSym(H) for bounded H components (P,3) (torch reference)."""
        g = expsym(h)
        return g[:, 0, 0].numpy(), g[:, 0, 1].numpy(), g[:, 1, 1].numpy()

    def at(self, obstacles, goal, points: np.ndarray) -> np.ndarray:
        """G (P,2,2) float64 at points: the compiled Composer without cut-off, or the float64 torch model."""
        tables = self.tables(obstacles, goal)
        if tables is None:
            with torch.no_grad():
                return self.torch_metric(obstacles, goal)(torch.as_tensor(points, dtype=torch.float64)).numpy()
        P = len(points)
        h = np.empty((P, 3))
        gxx, gxy, gyy = np.empty(P), np.empty(P), np.empty(P)
        one = (np.zeros(1, dtype=np.int64), np.full(1, P, dtype=np.int64), np.ones(1, dtype=bool))
        lattice_metric(compose_rows(tables, points, np.float64), np.arange(P), self.h_max, h, gxx, gxy, gyy, *one)
        return np.stack([gxx, gxy, gxy, gyy], -1).reshape(P, 2, 2)

    def torch_metric(self, obstacles, goal):
        """points (P,2) tensor -> G (P,2,2) float64 for this scene (the torch reference)."""
        obs = torch.as_tensor(np.array(obstacles, float).reshape(-1, 3), dtype=torch.float64)
        g = torch.as_tensor(np.array(goal, float).reshape(2), dtype=torch.float64)
        params = self.model.slot_params(obs, g)
        return lambda pts: self.model.metric(obs, g, pts, params)

    def exact_cost(self, tables: SceneTables | None, obstacles, goal, path: np.ndarray, step: float,
                   cutoff: float = EXACT_CUTOFF, rho=None) -> float:
        """Eq. (path_cost) of a polyline under the exact float64 metric, every sub-step <= ``step``; ``rho``, a
        function of sample points (Q, 2) -> (Q,), multiplies each sub-step (a conformal factor: a map's costs).

        Compiled: consecutive samples form blocks of 64 when there are more than 8 keypoints, and kernel
        terms below ``cutoff`` on a whole block are skipped (H changes by < 18 x cutoff per keypoint; the
        default ``EXACT_CUTOFF``: < 2e-14)."""
        if tables is None:
            metric = self.torch_metric(obstacles, goal)
            if rho is not None:
                base, metric = metric, lambda q: base(q) * torch.as_tensor(rho(q.numpy()))[:, None, None] ** 2
            with torch.no_grad():
                return float(path_cost(metric, torch.as_tensor(path), step=step))
        q, d = path_samples(np.ascontiguousarray(path, dtype=np.float64), float(step))
        many = tables.K > 8
        block = 64 if many else len(q)
        h = compose_rows(tables, q, np.float64, cutoff=cutoff if many else 0.0, block=max(block, 1))
        w = np.zeros(0) if rho is None else np.ascontiguousarray(rho(q), dtype=np.float64)
        return float(metric_length(h, d, self.h_max, w))


class LatticeField:
    """The field on the planner's lattice: bounded H (P,3), G = (gxx, gxy, gyy) (P,), float64, and
    ``lambda_min``, a lower bound of G's eigenvalues over the lattice. Compiled path: also the scene's
    tables and, per tile, whether any term was live and min(0, smallest eigenvalue of H) (what
    ``MetricField.lattice_update`` needs)."""

    def __init__(self, h, gxx, gxy, gyy, tables, live, tile_lo, lambda_min: float | None = None):
        self.h, self.gxx, self.gxy, self.gyy = h, gxx, gxy, gyy
        self.tables, self.live, self.tile_lo = tables, live, tile_lo
        self.lambda_min = _eigen_bound(tile_lo) if lambda_min is None else lambda_min


def _eigen_bound(tile_lo: np.ndarray) -> float:
    """exp of the smallest per-tile eigenvalue bound of H (each <= 0), shrunk by 1e-9 (rounding)."""
    return math.exp(float(tile_lo.min()) if len(tile_lo) else 0.0) * (1.0 - 1e-9)


def _range_arrays(ranges):
    return tuple(np.array(v, dtype=np.int64) for v in zip(*ranges)) if ranges else (np.zeros(0, np.int64),) * 2


def _tile_boxes(tile_pts: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(T, 4) xlo, xhi, ylo, yhi of each tile (tiles are consecutive runs of tile_pts from ``starts``)."""
    lo = np.minimum.reduceat(tile_pts, starts, axis=0)
    hi = np.maximum.reduceat(tile_pts, starts, axis=0)
    return np.column_stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]])


def _boxes_within(boxes: np.ndarray, centres: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Per box: whether any centre c_k lies within squared distance r2[k] of it (the kernel's block test)."""
    dx = np.maximum(np.maximum(boxes[:, None, 0] - centres[None, :, 0], centres[None, :, 0] - boxes[:, None, 1]), 0.0)
    dy = np.maximum(np.maximum(boxes[:, None, 2] - centres[None, :, 1], centres[None, :, 1] - boxes[:, None, 3]), 0.0)
    return np.any(dx * dx + dy * dy <= r2[None, :], axis=1)
