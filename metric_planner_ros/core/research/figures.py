"""Figures of docs/RESULTS.md (matplotlib, Agg backend, PNG): ``metric-planner figures --out DIR``.

* ``metric_ellipses.png``   G(s) as ellipses {v : v^T G v = const} for the 0/1/2/3-obstacle scenes:
  semi-axes proportional to 1/sqrt(eigenvalue), so the long axis is the cheapest direction;
  background = log10 of the largest eigenvalue.
* ``geodesics.png``         planner paths (guarded and metric-only) and the exact shortest path
  over the ellipses for the same scenes.
* ``training_loss.png``     training loss (log scale) with the stage boundaries marked.
* ``frame_params.png``      per-slot angular offsets and range modulators on the training scene.
* ``paper_costs.png``       pos / neg cost per paper scene (log scale).
* ``random_costs.png``      random suite: costs vs obstacle count and the pos-cost histogram.
* ``corridor.png``          the corridor test: paths through gaps 0.02 ... 0.6.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

ELLIPSE_SCENES = ("goal_only", "1obs_centre", "train", "3obs_spread")
ELLIPSE_TITLES = {"goal_only": "0 obstacles (goal only)", "1obs_centre": "1 obstacle (centre)",
                  "train": "2 obstacles (training scene)", "3obs_spread": "3 obstacles (spread)"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path, dpi: int = 110) -> Path:
    """Write one figure as PNG and free it."""
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return path


def _paper_scenes():
    from .evaluate import load_scenes
    return {s.name: s for s in load_scenes("paper")}


def _draw_discs(ax, scene, **kw):
    from matplotlib.patches import Circle
    for x, y, r in scene.obstacles:
        ax.add_patch(Circle((x, y), r, fill=True, facecolor=kw.get("face", "#f4cccc"), alpha=kw.get("alpha", 0.5),
                            edgecolor="#b00000", lw=1.2, zorder=3))


def _draw_ellipses(ax, planner, scene, n: int = 29, extent=(-1.5, 1.5)):
    """Metric ellipses on an n x n lattice; semi-axes ~ 1/sqrt(eigenvalue) (long axis = cheapest)."""
    from matplotlib.collections import EllipseCollection
    xs = np.linspace(extent[0], extent[1], n)
    ys = np.linspace(extent[0], extent[1], n)
    g = planner.metric_field(scene, xs, ys)                       # (ny, nx, 2, 2)
    lam, vec = np.linalg.eigh(g)                                  # ascending: lam[...,0] = cheapest
    spacing = xs[1] - xs[0]
    semi = 1.0 / np.sqrt(lam)                                     # (ny, nx, 2)
    scale = 0.45 * spacing                                        # identity metric -> radius 0.45 spacing
    major = np.clip(semi[..., 0] * scale, 0, 1.2 * spacing)       # cap: a very cheap direction would flood
    minor = np.clip(semi[..., 1] * scale, 0.004 * spacing, 1.2 * spacing)
    ang = np.degrees(np.arctan2(vec[..., 1, 0], vec[..., 0, 0]))  # direction of the cheapest eigenvector
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    ec = EllipseCollection(2 * major.ravel(), 2 * minor.ravel(), ang.ravel(), units="xy",
                           offsets=np.stack([gx.ravel(), gy.ravel()], -1), offset_transform=ax.transData,
                           facecolor="none", edgecolor="#1f4e9c", lw=0.7, zorder=4)
    ax.add_collection(ec)
    # background: log10 of the largest eigenvalue of G (how expensive the dearest direction is)
    fx = np.linspace(extent[0], extent[1], 121)
    gf = planner.metric_field(scene, fx, fx)
    lmax = np.linalg.eigvalsh(gf)[..., 1]
    im = ax.imshow(np.log10(lmax), origin="lower", extent=(extent[0], extent[1], extent[0], extent[1]),
                   cmap="Greys", vmin=-1, vmax=9, alpha=0.45, zorder=1)
    return im


def _frame(ax, scene, title):
    ax.set_xlim(scene.bounds[0], scene.bounds[1])
    ax.set_ylim(scene.bounds[2], scene.bounds[3])
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.plot(*scene.start, "o", color="#2a7f2a", ms=6, zorder=6)
    ax.plot(*scene.goal, "*", color="#d4a017", ms=12, mec="k", mew=0.5, zorder=6)
    ax.tick_params(labelsize=7)


def fig_metric_ellipses(planner, out: Path) -> Path:
    plt = _plt()
    scenes = _paper_scenes()
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.4), constrained_layout=True)
    im = None
    for ax, name in zip(axes, ELLIPSE_SCENES):
        s = scenes[name]
        im = _draw_ellipses(ax, planner, s)
        _draw_discs(ax, s, alpha=0.25)
        _frame(ax, s, ELLIPSE_TITLES[name])
    s = scenes["1obs_centre"]                                   # zoom on the rim of the 1-obstacle scene
    ax = axes[-1]
    _draw_ellipses(ax, planner, s, n=27, extent=(-0.5, 0.5))
    _draw_discs(ax, s, alpha=0.2)
    ax.set_xlim(-0.5, 0.5)
    ax.set_ylim(-0.5, 0.5)
    ax.set_aspect("equal")
    ax.set_title("1 obstacle, zoom on the rim", fontsize=10)
    ax.tick_params(labelsize=7)
    cb = fig.colorbar(im, ax=axes, shrink=0.85, pad=0.01)
    cb.set_label("log10 largest eigenvalue of G", fontsize=8)
    fig.suptitle("Learned metric G(s): ellipse semi-axes ∝ 1/sqrt(eigenvalue), long axis = cheapest direction",
                 fontsize=11)
    return _save(fig, out / "metric_ellipses.png")


def fig_geodesics(planner, out: Path) -> Path:
    from ..world.exact import shortest_path
    plt = _plt()
    scenes = _paper_scenes()
    names = ("1obs_centre", "2obs_diagonal", "3obs_cluster", "3obs_spread")
    titles = ("(a) 1 obstacle", "(b) 2 obstacles, diagonal", "(c) 3 obstacles, cluster", "(d) 3 obstacles, spread")
    fig, axes = plt.subplots(2, 4, figsize=(16, 8.4), constrained_layout=True)
    guard0 = planner.guard
    for col, (name, title) in enumerate(zip(names, titles)):
        s = scenes[name]
        ex = shortest_path(s.start, s.goal, s.obstacles, s.bounds)[1]
        planner.configure(guard=True)
        pg = planner.plan(s)
        planner.configure(guard=False)
        pm = planner.plan(s)
        for row in (0, 1):
            ax = axes[row, col]
            if row == 1:
                _draw_ellipses(ax, planner, s)
            _draw_discs(ax, s, alpha=0.6 if row == 0 else 0.25)
            if len(ex):
                ax.plot(ex[:, 0], ex[:, 1], ":", color="k", lw=1.2, label="exact shortest", zorder=5)
            if len(pm.path):
                ax.plot(pm.path[:, 0], pm.path[:, 1], "-", color="#e07b00", lw=2.0, label="metric only", zorder=5)
            if len(pg.path):
                ax.plot(pg.path[:, 0], pg.path[:, 1], "--", color="#1f4e9c", lw=1.4, label="guarded", zorder=5)
            _frame(ax, s, title if row == 0 else title + " over the metric ellipses")
            if row == 0 and col == 0:
                ax.legend(fontsize=8, loc="upper left")
    planner.configure(guard=guard0)
    fig.suptitle("Geodesics of the learned metric (top: paths; bottom: paths over the metric ellipses)", fontsize=11)
    return _save(fig, out / "geodesics.png")


def fig_training_loss(histories: dict[str, list[dict]], out: Path, epochs_per_stage: int | None = None) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for label, hist in histories.items():
        ep = np.array([h["epoch"] for h in hist])
        axes[0].semilogy(ep, [max(h["loss"], 1e-12) for h in hist], lw=1, label=label)
        axes[1].semilogy(ep, [h["L_pos"] for h in hist], lw=1, label=label)
        axes[2].semilogy(ep, [h["L_neg"] for h in hist], lw=1, label=label)
    any_hist = next(iter(histories.values()))
    stages = np.array([h["stage"] for h in any_hist])
    bounds = [int(any_hist[i]["epoch"]) for i in range(1, len(stages)) if stages[i] != stages[i - 1]]
    for ax, t in zip(axes, ("total loss", "mean L+ (positive path cost)", "mean L- (negative path cost)")):
        for b in bounds:
            ax.axvline(b + 0.5, color="k", ls=":", lw=1)
        ax.set_title(t, fontsize=10)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, loc="center right")
    for ax in axes:
        for i, (lo, hi) in enumerate(zip([0] + bounds, bounds + [int(any_hist[-1]["epoch"])])):
            ax.text(0.5 * (lo + hi), 0.985, f"stage {i + 1}", ha="center", va="top", fontsize=8,
                    transform=ax.get_xaxis_transform())
    fig.suptitle("Training: staircase curriculum (dotted lines = stage boundaries), log scale", fontsize=11)
    return _save(fig, out / "training_loss.png")


def fig_frame_params(model, out: Path) -> Path:
    import torch
    from ..world.scene import default_scene
    plt = _plt()
    s = default_scene()
    dt = next(model.parameters()).dtype
    with torch.no_grad():
        prm = model.slot_params(torch.tensor(s.obstacles, dtype=dt), torch.tensor(s.goal, dtype=dt))
    dth = prm["dtheta"].numpy()
    ds = prm["ds"].numpy()
    labels = [f"obstacle ({x:g}, {y:g})" for x, y, _ in s.obstacles] + ["goal"]
    n = dth.shape[1]
    x = np.arange(n)
    w = 0.8 / len(labels)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4), constrained_layout=True)
    for k, lab in enumerate(labels):
        axes[0].bar(x + (k - (len(labels) - 1) / 2) * w, dth[k], w, label=lab)
        axes[1].bar(x + (k - (len(labels) - 1) / 2) * w, ds[k] - 1.0, w, bottom=1.0, label=lab)
    gens = ("iso", "aniso", "shear")
    for ax, t in zip(axes, ("per-slot angular offset Δθ_i (rad; no effect on iso slots)",
                            "per-slot range modulator Δs_i (log scale)")):
        ax.set_xticks(x)
        ax.set_xticklabels([f"{i}\n{gens[i % 3]}" for i in range(n)], fontsize=8)
        ax.set_xlabel("slot (generator)")
        ax.set_title(t, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0].axhline(math.pi / 6, color="k", ls=":", lw=1)
    axes[0].axhline(-math.pi / 6, color="k", ls=":", lw=1)
    axes[0].set_ylim(-0.78, 0.62)
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[1].set_yscale("log", base=2)
    axes[1].set_ylim(0.45, 2.2)
    axes[0].legend(fontsize=8, loc="lower left", ncol=3)
    fig.suptitle("Frame parameters learned by the Router on the training scene (bounds dotted: ±π/6; Δs ∈ [0.5, 2])",
                 fontsize=11)
    return _save(fig, out / "frame_params.png")


def fig_paper_costs(rows: list[dict], out: Path, paper: dict | None = None) -> Path:
    plt = _plt()
    names = [r["name"] for r in rows]
    x = np.arange(len(rows))
    pos = [r["pos_cost"] or np.nan for r in rows]
    neg = [r["neg_cost"] or np.nan for r in rows]
    fig, ax = plt.subplots(figsize=(12, 4.5), constrained_layout=True)
    ax.bar(x - 0.2, pos, 0.4, color="#1a9850", label="pos (planner path)")
    ax.bar(x + 0.2, neg, 0.4, color="#d73027", label="neg (min over penetrating paths)")
    if paper:
        pp = [paper.get(n, (np.nan, np.nan)) for n in names]
        ax.plot(x - 0.2, [a for a, _ in pp], "k_", ms=14, mew=2, label="paper pos")
        ax.plot(x + 0.2, [b for _, b in pp], "kx", ms=7, label="paper neg")
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("metric path cost")
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Paper scenes (guarded mode): positive vs negative path cost (log scale); goal_only has no "
                 "penetrating path", fontsize=10)
    return _save(fig, out / "paper_costs.png")


def fig_random_costs(rows: list[dict], out: Path) -> Path:
    plt = _plt()
    rng = np.random.default_rng(0)
    k = np.array([r["obstacles"] for r in rows], float)
    pos = np.array([r["pos_cost"] or np.nan for r in rows])
    neg = np.array([r["neg_cost"] or np.nan for r in rows])
    jit = rng.uniform(-0.12, 0.12, len(rows))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.3), constrained_layout=True)
    axes[0].scatter(k + jit - 0.15, pos, s=14, color="#1a9850", label="pos")
    axes[0].scatter(k + jit + 0.15, neg, s=14, color="#d73027", label="neg")
    axes[0].set_yscale("log")
    axes[0].set_xlabel("number of obstacles")
    axes[0].set_ylabel("metric path cost")
    axes[0].set_title("Random suite: cost vs obstacle count (log)", fontsize=10)
    axes[0].grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    ok = np.isfinite(pos)
    axes[1].hist(pos[ok], bins=25, color="#1a9850", edgecolor="k", lw=0.5)
    med = float(np.median(pos[ok])) if ok.any() else float("nan")
    axes[1].axvline(med, color="k", ls="--", lw=1, label=f"median {med:.2f}")
    axes[1].set_xlabel("pos cost (planner path)")
    axes[1].set_ylabel("scenes")
    axes[1].set_title(f"Distribution of free-path costs ({int(ok.sum())} scenes)", fontsize=10)
    axes[1].legend(fontsize=8)
    return _save(fig, out / "random_costs.png")


def fig_corridor(planner, out: Path) -> Path:
    from .evaluate import load_scenes
    plt = _plt()
    scenes = load_scenes("corridor")
    fig, axes = plt.subplots(2, 4, figsize=(14, 7.2), constrained_layout=True)
    guard0 = planner.guard
    for ax, s in zip(axes.ravel(), scenes):
        _draw_discs(ax, s, alpha=0.6)
        tolls = []
        for guard, col, lw, ls in ((False, "#e07b00", 2.2, "-"), (True, "#1f4e9c", 1.4, "--")):
            planner.configure(guard=guard)
            r = planner.plan(s)
            if len(r.path):
                ax.plot(r.path[:, 0], r.path[:, 1], color=col, lw=lw, ls=ls,
                        label="metric only" if not guard else "guarded")
                tolls.append(r.cost / r.length)
        _frame(ax, s, s.name.replace("_", " gap ") + (f"  (cost/length {tolls[0]:.2f})" if tolls else ""))
        ax.set_xlim(-1.1, 1.1)
        ax.set_ylim(-1.1, 1.1)
    axes[0, 0].legend(fontsize=8)
    planner.configure(guard=guard0)
    fig.suptitle("Corridor test: two r = 0.3 discs, rim-to-rim gap 0.02 ... 0.6", fontsize=11)
    return _save(fig, out / "corridor.png", dpi=100)


def make_figures(out: str | Path, checkpoint: str | Path | None = None, history: str | Path | None = None,
                 evals: dict[str, Any] | None = None, paper_numbers: dict | None = None,
                 extra_histories: dict[str, str] | None = None) -> list[Path]:
    """Write every figure to ``out``; ``evals`` may carry precomputed guarded results per suite."""
    from ..metric.checkpoint import SHIPPED
    from .evaluate import evaluate_suite, load_scenes
    from ..plan.planner import MetricPlanner
    from .train import read_history
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    planner = MetricPlanner.load(checkpoint)
    paths = [fig_metric_ellipses(planner, out), fig_geodesics(planner, out), fig_frame_params(planner.model, out)]
    hist_path = Path(history) if history else (Path(checkpoint).with_suffix(".csv") if checkpoint
                                                else SHIPPED.with_suffix(".csv"))
    if hist_path.is_file():
        hists = {"shipped model (default recipe: log-ratio loss + supervision)": read_history(hist_path)}
        for label, p in (extra_histories or {}).items():
            if Path(p).is_file():
                hists[label] = read_history(p)
        paths.append(fig_training_loss(hists, out))
    evals = dict(evals or {})
    for suite in ("paper", "random"):
        if suite not in evals:
            evals[suite] = evaluate_suite(planner, load_scenes(suite), "guarded", suite=suite)
    paths.append(fig_paper_costs(evals["paper"]["scenes"], out, paper_numbers))
    paths.append(fig_random_costs(evals["random"]["scenes"], out))
    paths.append(fig_corridor(planner, out))
    return paths


def cmd_figures(args) -> int:
    paths = make_figures(args.out, args.checkpoint, args.history)
    for p in paths:
        print(p)
    return 0


def add_cli(subparsers) -> None:
    p = subparsers.add_parser("figures", help="write the PNG figures of docs/RESULTS.md")
    p.add_argument("--out", default="docs/figures", help="output directory")
    p.add_argument("--checkpoint", default=None, help="checkpoint (default: the shipped weights)")
    p.add_argument("--history", default=None, help="loss-history CSV (default: next to the checkpoint)")
    p.set_defaults(func=cmd_figures)
