"""Training of the metric network (section Training): the loss, the loop, the loss history and ``metric-planner train``.

The recipes and every knob are in ``train_config``; the data (A* positives, negatives, noise,
supervision points) in ``train_data``. ``train(cfg)`` is deterministic for a given seed on CPU.
"""
from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..metric.checkpoint import save_checkpoint
from ..metric.cost import polyline_cost
from ..metric.lie import expsym
from ..metric.model import MetricNet, ModelConfig
from ..world.geometry import polyline_clearance
from ..world.scene import Scene, default_scene
from .train_config import RECIPES, TrainConfig, recipe_config
from .train_data import (negative_paths, perturb, positive_paths, project_out, supervision_points,
                         training_pool)

# ---------------------------------------------------------------------------- loss
def gate_balance(params: dict[str, torch.Tensor]) -> torch.Tensor:
    """sum_i (g_i - mean g)^2 over the 9 slots, g_i = the slot's gate averaged over keypoints."""
    g = params["gate"].mean(0)
    return ((g - g.mean()) ** 2).sum()


def _h_terms(h: torch.Tensor, nrm: torch.Tensor):
    """Rayleigh quotients n^T H n, t^T H t, lambda_min(H) and |H|_F for H as (P,3) components."""
    a, b, c = h.unbind(-1)
    nx, ny = nrm.unbind(-1)
    hnn = a * nx * nx + 2 * b * nx * ny + c * ny * ny
    htt = a * ny * ny - 2 * b * nx * ny + c * nx * nx
    m, dd = 0.5 * (a + c), 0.5 * (a - c)
    lmin = m - torch.sqrt(dd * dd + b * b + 1e-12)
    fro = torch.sqrt(a * a + 2 * b * b + c * c + 1e-12)
    return hnn, htt, lmin, fro


class Objective:
    """Evaluates the loss of one epoch in ONE batched model call (all path midpoints + supervision)."""

    def __init__(self, model: MetricNet, scene: Scene, cfg: TrainConfig):
        self.model, self.scene, self.cfg = model, scene, cfg
        self.obs = torch.tensor(np.asarray(scene.obstacles), dtype=torch.float64)
        self.goal = torch.tensor(np.asarray(scene.goal), dtype=torch.float64)

    def __call__(self, pos: np.ndarray, neg: np.ndarray, sup=None) -> tuple[torch.Tensor, dict[str, float]]:
        cfg = self.cfg
        paths = torch.tensor(np.concatenate([pos, neg]), dtype=torch.float64)
        params = self.model.slot_params(self.obs, self.goal)
        extra = None if sup is None else torch.tensor(sup[0], dtype=torch.float64)
        store = {}

        def metric_fn(q):
            pts = q if extra is None else torch.cat([q, extra])
            h = self.model.lie_field(self.obs, self.goal, pts, params)
            if extra is not None:
                store["h"] = h[len(q):]
                h = h[:len(q)]
            return expsym(h)

        cost = polyline_cost(metric_fn, paths)
        seglen = torch.sqrt(((paths[:, 1:] - paths[:, :-1]) ** 2).sum(-1) + 1e-12).sum(1)
        lp, ln = cost[:len(pos)], cost[len(pos):]
        ep, en = seglen[:len(pos)], seglen[len(pos):]
        bal = gate_balance(params)
        info = {"L_pos": float(lp.detach().mean()), "L_neg": float(ln.detach().mean())}
        if cfg.loss == "ratio":
            main = lp.mean() / (ln.mean() + cfg.eps)
        elif cfg.loss == "logratio":
            pos_term = (torch.log(lp / ep) ** 2).mean()
            sep = torch.log(ln.mean() / en.mean())
            neg_term = torch.relu(math.log(cfg.sep_target) - sep)
            main = cfg.pos_weight * pos_term + neg_term / math.log(cfg.sep_target)
            info.update(pos_term=float(pos_term.detach()), neg_term=float(neg_term.detach()))
        else:
            raise ValueError(f"loss must be 'ratio' or 'logratio', got {cfg.loss!r}")
        loss = main + cfg.gate_balance * bal
        info["gate_bal"] = float(bal.detach())
        if "h" in store:
            nrm = torch.tensor(sup[1], dtype=torch.float64)
            kind = torch.tensor(sup[2])
            hnn, htt, lmin, fro = _h_terms(store["h"], nrm)
            inner, rim, free = kind == 0, kind == 1, kind == 2
            hi_t = torch.where(inner, torch.full_like(hnn, cfg.inner_target), torch.full_like(hnn, cfg.rim_target))
            inside = inner | rim
            bar = (torch.relu(hi_t - hnn)[inside] / cfg.inner_target) ** 2
            bar = bar + (torch.relu(cfg.tangent_min - htt)[inside] / max(cfg.tangent_min, 1.0)) ** 2
            free_pen = (torch.relu(fro - cfg.free_tol)[free]) ** 2
            negeig = (torch.relu(-cfg.neg_eig_tol - lmin)) ** 2
            b_term = bar.mean() if bool(inside.any()) else torch.zeros(())
            f_term = free_pen.mean() if bool(free.any()) else torch.zeros(())
            loss = loss + cfg.barrier_weight * b_term + cfg.free_weight * (f_term + negeig.mean())
            info.update(barrier=float(b_term.detach()), free=float(f_term.detach()), negeig=float(negeig.detach().mean()))
        info["loss"] = float(loss.detach())
        return loss, info


# ---------------------------------------------------------------------------- diagnostics
def penetrating_fraction(paths: np.ndarray, discs: np.ndarray) -> float:
    """Fraction of paths (B,N,2) whose polyline enters a disc."""
    return float(np.mean([polyline_clearance(p, discs) < 0 for p in paths])) if len(discs) else 0.0


def barrier_diagnostics(model: MetricNet, scene: Scene, n_angles: int = 72, threshold: float = 1.0) -> dict:
    """Where the learned barrier sits: per disc and ray, the rho/r where n^T H n drops to threshold above its far level.

    Also the metric away from obstacles (median |H|_F beyond r + 0.1 of every disc) and the
    largest |H|_F reached (the bound is h_max).
    """
    obs = torch.tensor(np.asarray(scene.obstacles), dtype=torch.float64)
    goal = torch.tensor(np.asarray(scene.goal), dtype=torch.float64)
    model = model.double()
    rho = np.linspace(0.0, 2.0, 401)
    ang = np.linspace(0, 2 * math.pi, n_angles, endpoint=False)
    out = {"threshold": threshold, "discs": []}
    with torch.no_grad():
        params = model.slot_params(obs, goal)
        for x, y, r in scene.obstacles:
            u = np.stack([np.cos(ang), np.sin(ang)], -1)                      # (A,2)
            pts = np.array([x, y])[None, None] + r * rho[None, :, None] * u[:, None]  # (A,R,2)
            h = model.lie_field(obs, goal, torch.as_tensor(pts.reshape(-1, 2)), params)
            nrm = torch.as_tensor(np.repeat(u[:, None], len(rho), 1).reshape(-1, 2))
            hnn = _h_terms(h, nrm)[0].numpy().reshape(len(ang), len(rho))
            edge = []
            start = int(np.searchsorted(rho, 0.5))
            far = rho >= 1.5
            for row in hnn:
                # first rho >= 0.5 r (outwards) where n^T H n falls below (its level at 1.5-2 r) + threshold:
                # relative, because a metric may be shifted as a whole (the ratio loss is scale-free)
                below = np.flatnonzero(row[start:] < np.median(row[far]) + threshold)
                edge.append(float(rho[start + below[0]]) if len(below) else float(rho[-1]))
            out["discs"].append({"centre": [float(x), float(y)], "r": float(r),
                                 "edge_mean": float(np.mean(edge)), "edge_median": float(np.median(edge)), "edge_min": float(np.min(edge)),
                                 "edge_max": float(np.max(edge)),
                                 "hnn_at_rim": float(np.median(hnn[:, 200])),
                                 "hnn_at_0.9r": float(np.median(hnn[:, 180]))})
        xmin, xmax, ymin, ymax = scene.bounds
        g = np.stack(np.meshgrid(np.linspace(xmin, xmax, 61), np.linspace(ymin, ymax, 61)), -1).reshape(-1, 2)
        if len(scene.obstacles):
            d = np.min(np.hypot(g[:, None, 0] - scene.obstacles[None, :, 0], g[:, None, 1] - scene.obstacles[None, :, 1])
                       - scene.obstacles[None, :, 2], 1)
        else:
            d = np.full(len(g), np.inf)
        h = model.lie_field(obs, goal, torch.as_tensor(g), params)
        fro = _h_terms(h, torch.zeros_like(h[:, :2]))[3].numpy()
        out["free_median_H"] = float(np.median(fro[d > 0.1]))
        out["free_max_H"] = float(np.max(fro[d > 0.1]))
        out["max_H"] = float(np.max(fro))
        eff = (params["gate"] * params["amplitude"] * params["sign"].abs()).numpy()
        out["max_effective_amplitude"] = float(eff.max())
    return out


# ---------------------------------------------------------------------------- training loop
def _progress_enabled(flag: bool | None) -> bool:
    if flag is not None:
        return flag
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        return False
    return sys.stderr.isatty()


@dataclass
class TrainResult:
    model: MetricNet
    history: list[dict[str, Any]]
    meta: dict[str, Any]


def _pool_data(cfg: TrainConfig, scenes: list[Scene], rng: np.random.Generator, bar) -> list[tuple]:
    """(scene, positives, negatives) for every training scene (A* positives are the slow part)."""
    data = []
    for sc in scenes:
        data.append((sc, positive_paths(sc, rng, cfg), negative_paths(sc, rng, cfg)))
        if bar is not None:
            bar.update(1)
    return data


def _step(objectives, data, picks, rng, cfg, use_sup):
    """The loss of one optimiser step: the mean over the picked scenes of their losses, fresh noise and
    supervision points for each; with the per-scene terms averaged for the history."""
    losses, infos, pen_raw, pen_used = [], [], [], []
    for i in picks:
        sc, pos, neg = data[i]
        p_noisy = perturb(pos, rng, cfg)
        pen_raw.append(penetrating_fraction(p_noisy, sc.obstacles))
        if cfg.project:
            p_noisy = project_out(p_noisy, sc.obstacles, cfg.project_margin, cfg.relative)
        pen_used.append(penetrating_fraction(p_noisy, sc.obstacles) if cfg.project else pen_raw[-1])
        n_noisy = perturb(neg, rng, cfg) if cfg.noise_negatives else neg
        sup = supervision_points(sc, rng, cfg) if use_sup else None
        loss, info = objectives[i](p_noisy, n_noisy, sup)
        losses.append(loss)
        infos.append(info)
    info = {k: float(np.mean([d[k] for d in infos])) for k in infos[0]}
    info["loss"] = float(np.mean([d["loss"] for d in infos]))
    return torch.stack(losses).mean(), info, float(np.mean(pen_raw)), float(np.mean(pen_used))


def train(cfg: TrainConfig, scene: Scene | None = None, progress: bool | None = None) -> TrainResult:
    """Train a fresh model under ``cfg``: on ``scene`` (default: the paper's training scene) when
    ``cfg.pool`` is 0, else on the paper's scene plus ``cfg.pool`` random ones (``training_pool``)."""
    t0 = time.perf_counter()
    scene = scene or default_scene()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    prev_det = torch.are_deterministic_algorithms_enabled()
    if cfg.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
    bar = None
    try:
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        # float64: with |eigenvalues of H| up to h_max, G's condition number reaches e^(2 h_max) and
        # the quadratic form d^T G d loses all precision (even its sign) in float32.
        model = MetricNet(ModelConfig.from_dict({**ModelConfig().to_dict(), **cfg.model})).double()
        model.train()
        show = _progress_enabled(progress)
        scenes = training_pool(cfg, rng) if cfg.pool else [scene]
        if show and cfg.pool:
            from tqdm import tqdm
            bar = tqdm(total=len(scenes), desc=f"data[{cfg.recipe} s{cfg.seed}]", unit="scene", dynamic_ncols=True)
        data = _pool_data(cfg, scenes, rng, bar)
        if bar is not None:
            bar.close()
            bar = None
        t_data = time.perf_counter() - t0
        objectives = [Objective(model, sc, cfg) for sc in scenes]
        use_sup = cfg.barrier_weight > 0 or cfg.free_weight > 0
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        history: list[dict[str, Any]] = []
        total = cfg.total_epochs()
        if cfg.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {cfg.lr_schedule!r}")
        if show:
            from tqdm import tqdm
            bar = tqdm(total=total, desc=f"train[{cfg.recipe} s{cfg.seed}]", unit="ep", dynamic_ncols=True)
        epoch = 0
        for stage in range(1, cfg.stages + 1):
            model.set_stage(stage)
            if cfg.freeze_from_stage and stage >= cfg.freeze_from_stage:
                for p in list(model.encoder.parameters()) + list(model.router.body.parameters()):
                    p.requires_grad_(False)
            for _ in range(cfg.epochs_per_stage):
                epoch += 1
                if cfg.lr_schedule == "cosine":
                    for group in opt.param_groups:
                        group["lr"] = cfg.lr * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / total))
                picks = (rng.choice(len(data), size=min(cfg.scenes_per_step, len(data)), replace=False)
                         if cfg.pool else [0])
                loss, info, pen_raw, pen_used = _step(objectives, data, picks, rng, cfg, use_sup)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                gnorm = torch.nn.utils.clip_grad_norm_([p for p in model.parameters() if p.requires_grad],
                                                       cfg.grad_clip)
                opt.step()
                history.append({"epoch": epoch, "stage": stage, **info, "grad_norm": float(gnorm),
                                "pos_penetrating": pen_raw, "pos_penetrating_used": pen_used})
                if bar is not None:
                    bar.set_postfix_str(f"stage {stage} ep {epoch} loss {info['loss']:.4g} "
                                        f"L+ {info['L_pos']:.3g} L- {info['L_neg']:.3g}", refresh=False)
                    bar.update(1)
        for p in model.parameters():
            p.requires_grad_(True)
        model.eval()
        wall = time.perf_counter() - t0
        last = history[-1] if history else {}
        diag = barrier_diagnostics(model, scene)
        meta = {
            "diagnostics": diag,
            "recipe": cfg.recipe, "seed": cfg.seed, "epochs": total, "epochs_per_stage": cfg.epochs_per_stage,
            "final": {k: last[k] for k in last if k not in ("epoch", "stage")},
            "wall_time_s": round(wall, 2), "data_time_s": round(t_data, 2),
            "torch_version": torch.__version__, "threads": torch.get_num_threads(),
            "train_config": cfg.to_dict(), "scene": scene.to_dict(), "training_scenes": len(scenes),
        }
        return TrainResult(model, history, meta)
    finally:
        if bar is not None:
            bar.close()
        if cfg.deterministic:
            torch.use_deterministic_algorithms(prev_det)


def write_history(history: list[dict[str, Any]], path: str | Path) -> Path:
    """Loss history as CSV (one row per epoch; columns = union of the logged keys)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for row in history:
        for k in row:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for row in history:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return path


def read_history(path: str | Path) -> list[dict[str, float]]:
    with Path(path).open() as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def plain(obj):
    """``obj`` as plain JSON types (numpy scalars/arrays converted), as the weights-only loader requires."""
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"not JSON-able: {type(o).__name__}")
    return json.loads(json.dumps(obj, default=conv))


def run(cfg: TrainConfig, out: str | Path, progress: bool | None = None) -> TrainResult:
    """Train and write ``out`` (checkpoint), ``.csv`` (loss history) and ``.json`` (readable metadata)."""
    res = train(cfg, progress=progress)
    res.meta = plain(res.meta)
    out = Path(out)
    save_checkpoint(res.model, out, res.meta)
    write_history(res.history, out.with_suffix(".csv"))
    from ..metric.checkpoint import load_checkpoint
    meta = {k: v for k, v in load_checkpoint(out)[1].items() if k != "sha256_parts"}
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    return res


# ---------------------------------------------------------------------------- CLI
ABLATIONS = {"none": {}, "no_frame": {"frame_heads": False}, "topk6": {"gating": "topk", "top_k": 6}}


def config_from_args(args) -> TrainConfig:
    overrides: dict[str, Any] = {}
    if args.config:
        import yaml
        data = yaml.safe_load(Path(args.config).read_text()) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{args.config}: expected a mapping of TrainConfig fields")
        overrides.update(data)
    recipe = overrides.pop("recipe", None) or args.recipe
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.epochs_per_stage is not None:
        overrides["epochs_per_stage"] = args.epochs_per_stage
    if args.ablation and args.ablation != "none":
        overrides["model"] = {**overrides.get("model", {}), **ABLATIONS[args.ablation]}
    known = {f.name for f in fields(TrainConfig)}
    bad = set(overrides) - known
    if bad:
        raise ValueError(f"unknown training config keys: {sorted(bad)}")
    return recipe_config(recipe, **overrides)


def cmd_train(args) -> int:
    try:
        cfg = config_from_args(args)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    progress = False if args.no_progress else None
    res = run(cfg, out, progress=progress)
    f = res.meta["final"]
    print(f"{cfg.recipe} seed {cfg.seed}: {res.meta['epochs']} epochs in {res.meta['wall_time_s']:.1f} s "
          f"(data {res.meta['data_time_s']:.1f} s, {res.meta['threads']} threads); final loss {f.get('loss'):.4g} "
          f"L+ {f.get('L_pos'):.4g} L- {f.get('L_neg'):.4g}")
    print(f"wrote {out}, {out.with_suffix('.csv')} and {out.with_suffix('.json')}")
    return 0


def add_cli(subparsers) -> None:
    p = subparsers.add_parser("train", help="train the metric network on the training scene")
    p.add_argument("--out", default="metric_planner.pt", help="checkpoint path (loss history: same name, .csv)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--recipe", choices=RECIPES, default="default")
    p.add_argument("--config", default=None, help="YAML mapping of TrainConfig fields overriding the recipe")
    p.add_argument("--epochs-per-stage", type=int, default=None)
    p.add_argument("--ablation", choices=sorted(ABLATIONS), default="none",
                   help="no_frame: frame heads frozen at identity; topk6: sparse top-6 gating")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)
