"""Training: data generation, determinism, a short run lowers the loss, the shipped checkpoint."""
import json
import math

import numpy as np
import pytest
import torch

from metric_planner_ros.core import MetricPlanner, default_scene, load_checkpoint
from metric_planner_ros.core.metric.checkpoint import SHIPPED
from metric_planner_ros.core.cli import build_parser
from metric_planner_ros.core.world.geometry import polyline_clearance
from metric_planner_ros.core.research.train import read_history, run, train
from metric_planner_ros.core.research.train_config import TrainConfig, recipe_config
from metric_planner_ros.core.research.train_data import (negative_paths, perturb, positive_paths, project_out,
                                                         training_pool)

TINY = dict(n_pos=4, n_neg=8, waypoints=31, astar_grid=41, n_sup=256, threads=1)


def tiny(recipe="paper", **kw):
    return recipe_config(recipe, **{**TINY, **kw})


def test_recipes_are_the_paper_protocol():
    p, d = recipe_config("paper"), recipe_config("single")
    for c in (p, d):
        assert (c.n_pos, c.n_neg, c.waypoints, c.noise) == (24, 48, 101, 0.05)
        assert (c.lr, c.grad_clip, c.stages, c.epochs_per_stage, c.freeze_from_stage) == (3e-3, 10.0, 3, 200, 2)
        assert c.gate_balance == 0.01
    assert p.loss == "ratio" and p.eps == 0.1 and p.noise_kind == "white" and not p.project
    assert p.barrier_weight == 0 and p.free_weight == 0 and p.pos_margin == 0
    g = recipe_config("default")         # issue 10: the invariant model on a distribution of scenes
    assert g.pool > 0 and g.scenes_per_step > 1 and g.relative and g.stages == 1
    assert g.model["features"] == "local" and g.model["goal"] == "local" and g.model["amplitude"] == "exp"
    with pytest.raises(ValueError):
        recipe_config("nope")
    with pytest.raises(ValueError):
        TrainConfig.from_dict({"bogus": 1})


def test_data_positives_free_negatives_penetrate():
    s = default_scene()
    cfg = tiny("single")
    rng = np.random.default_rng(0)
    pos, neg = positive_paths(s, rng, cfg), negative_paths(s, rng, cfg)
    assert pos.shape == (4, 31, 2) and neg.shape == (8, 31, 2)
    for p in pos:
        assert polyline_clearance(p, s.obstacles) > 0.5 * cfg.pos_margin
        assert np.allclose(p[0], s.start) and np.allclose(p[-1], s.goal)
    for p in neg:
        assert polyline_clearance(p, s.obstacles) < -cfg.neg_min_depth


@pytest.mark.parametrize("kind", ["white", "smooth"])
def test_noise_keeps_endpoints_and_projection_clears_discs(kind):
    s = default_scene()
    cfg = tiny("single", noise_kind=kind)
    rng = np.random.default_rng(1)
    paths = np.repeat(np.linspace(s.start, s.goal, 31)[None], 16, 0)   # straight: through both discs
    noisy = perturb(paths, rng, cfg)
    assert np.allclose(noisy[:, 0], s.start) and np.allclose(noisy[:, -1], s.goal)
    rms = np.sqrt(np.mean((noisy - paths)[:, 1:-1] ** 2))
    assert 0.02 < rms < 0.09
    out = project_out(noisy, s.obstacles, 0.01)
    d = np.min(np.hypot(out[..., None, 0] - s.obstacles[:, 0], out[..., None, 1] - s.obstacles[:, 1])
               - s.obstacles[:, 2], -1)
    assert d.min() >= 0.01 - 1e-12


def test_short_training_lowers_the_loss():
    res = train(tiny("paper", epochs_per_stage=8), progress=False)
    loss = [h["loss"] for h in res.history]
    assert len(loss) == 24 and all(math.isfinite(v) for v in loss)
    assert np.mean(loss[-3:]) < 0.95 * np.mean(loss[:3])


def test_short_default_training_lowers_the_loss():
    res = train(tiny("single", epochs_per_stage=8), progress=False)
    loss = [h["loss"] for h in res.history]
    assert np.mean(loss[-3:]) < np.mean(loss[:3])


def test_same_seed_same_weights_other_seed_differs():
    a = train(tiny("single", epochs_per_stage=3), progress=False).model.state_dict()
    b = train(tiny("single", epochs_per_stage=3), progress=False).model.state_dict()
    c = train(tiny("single", epochs_per_stage=3, seed=1), progress=False).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], c[k]) for k in a if a[k].is_floating_point())


def test_encoder_and_router_body_frozen_from_stage_two():
    cfg = tiny("paper", epochs_per_stage=2, stages=1)
    m1 = train(cfg, progress=False).model.state_dict()
    m2 = train(tiny("paper", epochs_per_stage=2), progress=False).model.state_dict()  # + stages 2, 3
    # the stage-1 trajectory is identical, and stages 2-3 never touch the encoder / router body
    for k in m1:
        if k.startswith("encoder.") or k.startswith("router.body."):
            assert torch.equal(m1[k], m2[k]), k


def test_run_writes_checkpoint_history_and_meta(tmp_path):
    out = tmp_path / "m.pt"
    run(tiny("single", epochs_per_stage=2), out, progress=False)
    model, meta = load_checkpoint(out)
    for key in ("recipe", "seed", "epochs", "final", "wall_time_s", "torch_version", "train_config"):
        assert key in meta
    assert meta["recipe"] == "single" and meta["epochs"] == 6
    hist = read_history(out.with_suffix(".csv"))
    assert len(hist) == 6 and {"epoch", "stage", "loss", "L_pos", "L_neg"} <= set(hist[0])
    assert [h["stage"] for h in hist] == [1, 1, 2, 2, 3, 3]


def test_cli_train_parses_overrides(tmp_path):
    cfgfile = tmp_path / "c.yaml"
    cfgfile.write_text("n_pos: 4\nn_neg: 8\nwaypoints: 31\nastar_grid: 41\nn_sup: 128\n")
    out = tmp_path / "cli.pt"
    args = build_parser().parse_args(["train", "--out", str(out), "--seed", "3", "--recipe", "paper",
                                      "--config", str(cfgfile), "--epochs-per-stage", "1", "--no-progress",
                                      "--ablation", "no_frame"])
    assert args.func(args) == 0
    model, meta = load_checkpoint(out)
    assert meta["seed"] == 3 and meta["recipe"] == "paper" and model.cfg.frame_heads is False
    assert meta["train_config"]["n_pos"] == 4
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["sha256"] == meta["sha256"] and sidecar["seed"] == 3


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped weights")
def test_shipped_checkpoint_plans_training_scene_collision_free():
    planner = MetricPlanner.load()
    assert not planner.meta.get("untrained")
    s = default_scene()
    for guard in (True, False):
        planner.configure(guard=guard)
        res = planner.plan(s)
        assert res.success and res.collision_free, (guard, res.message)
        assert polyline_clearance(res.path, s.obstacles) > 0
        assert res.length < 1.05 * 2.925  # exact shortest length of the training scene is 2.925
    meta_json = SHIPPED.with_suffix(".json")
    if meta_json.is_file():
        assert json.loads(meta_json.read_text())["sha256"] == planner.meta["sha256"]


def test_distribution_training_pool_and_relative_data():
    cfg = tiny("default", pool=5, scenes_per_step=3, epochs_per_stage=4)
    rng = np.random.default_rng(2)
    pool = training_pool(cfg, rng)
    assert len(pool) == 6 and pool[0].name == "train" and len({s.key() for s in pool}) == 6
    for s in pool[1:]:
        assert 1 <= len(s.obstacles) and s.obstacles[:, 2].min() >= 0.08 - 1e-9
        assert np.hypot(*(s.start - s.goal)) >= 0.8
        pos, neg = positive_paths(s, rng, cfg), negative_paths(s, rng, cfg)
        r = s.obstacles[:, 2]
        for p in pos:                        # margins in units of each disc's radius
            d = np.hypot(p[:, None, 0] - s.obstacles[None, :, 0], p[:, None, 1] - s.obstacles[None, :, 1])
            assert np.all(d > r * (1 + 0.5 * cfg.pos_margin))
        for p in neg:                        # each negative enters some disc deeper than neg_min_depth r
            d = np.hypot(p[:, None, 0] - s.obstacles[None, :, 0], p[:, None, 1] - s.obstacles[None, :, 1])
            assert np.any(d < r * (1 - cfg.neg_min_depth))
    res = train(cfg, progress=False)
    assert res.meta["training_scenes"] == 6 and len(res.history) == 4
    assert res.model.cfg.features == "local" and res.model.cfg.goal == "local"
    assert all(math.isfinite(h["loss"]) for h in res.history)
