"""The incremental field (``MetricField.lattice_update``): when a few discs of a scene change, only the tiles
their kernels reach are composed again, and the result is bit-identical to composing the whole lattice.

Scenes vary the disc count (a few and more than the Composer's binning threshold), the bounds, the goal,
which discs move and by how much, and radius changes (which move the scene's median radius ℓ and so every
keypoint's tables); both the stock untrained model (the paper's absolute features) and the invariant
(local) layout are used.
"""
import numpy as np
import pytest
import torch

from metric_planner_ros.core import MetricPlanner, Scene
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig


def _planner(kind: str, **options) -> MetricPlanner:
    torch.manual_seed(3)
    cfg = ModelConfig() if kind == "absolute" else ModelConfig(features="local", goal="local", amplitude="exp")
    return MetricPlanner(MetricNet(cfg), **options)


@pytest.fixture(scope="module", params=["absolute", "local"])
def planners(request):
    inc = _planner(request.param)
    inc.field.max_share = 1.0       # always update incrementally (by default a large update computes everything)
    return inc, _planner(request.param, incremental=False)


def _scene(rng, n: int) -> Scene:
    w, h = rng.uniform(2.0, 8.0, 2)
    x0, y0 = rng.uniform(-20, 20, 2)
    bounds = (x0, x0 + w, y0, y0 + h)
    obs = np.column_stack([rng.uniform(x0 + 0.3, x0 + w - 0.3, n), rng.uniform(y0 + 0.3, y0 + h - 0.3, n),
                           rng.uniform(0.08, 0.3, n)])
    start, goal = np.array([x0 + 0.05, y0 + 0.05]), np.array([x0 + w - 0.05, y0 + h - 0.05])
    keep = (np.hypot(*(obs[:, :2] - start).T) > obs[:, 2] + 0.1) & (np.hypot(*(obs[:, :2] - goal).T) > obs[:, 2] + 0.1)
    return Scene(name="inc", bounds=bounds, start=start, goal=goal, obstacles=obs[keep])


def _moved(rng, scene: Scene, k: int, resize: bool) -> Scene:
    obs = scene.obstacles.copy()
    idx = rng.choice(len(obs), min(k, len(obs)), replace=False)
    obs[idx, :2] += rng.normal(0.0, 0.05, (len(idx), 2))
    if resize:
        obs[idx, 2] *= rng.uniform(0.8, 1.2, len(idx))
    lo, hi = np.array(scene.bounds[0::2]) + 0.3, np.array(scene.bounds[1::2]) - 0.3
    obs[:, :2] = np.clip(obs[:, :2], lo, hi)
    return Scene(name="inc", bounds=scene.bounds, start=scene.start, goal=scene.goal, obstacles=obs)


def _prepared(planner: MetricPlanner, scene: Scene):
    planner.plan(scene)
    return planner._cache[next(reversed(planner._cache))]


@pytest.mark.parametrize("seed", range(6))
def test_incremental_field_is_bit_identical_to_a_full_one(planners, seed):
    inc, full = planners
    rng = np.random.default_rng(seed)
    scene = _scene(rng, int(rng.choice([3, 12, 30])))
    inc.clear_cache()
    inc.plan(scene)
    assert inc.last_field_update.mode == "full"
    for step in range(4):
        before = inc.lattice_shape(scene.bounds, scene.obstacles)
        scene = _moved(rng, scene, int(rng.integers(1, 4)), resize=step == 2)
        a = _prepared(inc, scene)
        update = inc.last_field_update
        # a smaller disc can refine the lattice (disc_resolution): a new lattice is computed whole
        same_lattice = inc.lattice_shape(scene.bounds, scene.obstacles) == before
        assert update.mode == ("incremental" if same_lattice else "full"), update
        full.clear_cache()
        b = _prepared(full, scene)
        assert np.array_equal(a.h_half, b.h_half)
        assert np.array_equal(a.graph, b.graph)
        assert a.lambda_min == b.lambda_min
        ra, rb = inc.plan(scene), full.plan(scene)
        assert ra.reason == rb.reason and np.array_equal(ra.path, rb.path)


def test_moving_one_disc_of_a_spread_scene_recomputes_only_tiles_near_it():
    planner = _planner("local")
    rng = np.random.default_rng(7)
    xs, ys = np.meshgrid(np.linspace(-8, 8, 6), np.linspace(-8, 8, 6))
    obs = np.column_stack([xs.ravel(), ys.ravel(), np.full(36, 0.3)])
    scene = Scene(name="spread", bounds=(-9.0, 9.0, -9.0, 9.0), start=np.array([-8.9, -8.9]),
                  goal=np.array([8.9, 8.9]), obstacles=obs)
    planner.plan(scene)
    moved = obs.copy()
    moved[14, :2] += 0.1
    planner.plan(Scene(name="spread", bounds=scene.bounds, start=scene.start, goal=scene.goal, obstacles=moved))
    update = planner.last_field_update
    assert update.mode == "incremental" and update.changed >= 1
    assert 0 < update.tiles < update.of / 4, update


def test_a_new_goal_or_disc_count_or_the_torch_path_computes_the_whole_field():
    planner = _planner("local")
    rng = np.random.default_rng(11)
    scene = _scene(rng, 5)
    planner.plan(scene)
    planner.plan(scene, goal=scene.goal - 0.01)
    assert planner.last_field_update.mode == "full"
    fewer = Scene(name="inc", bounds=scene.bounds, start=scene.start, goal=scene.goal, obstacles=scene.obstacles[:-1])
    planner.plan(fewer)
    assert planner.last_field_update.mode == "full"
    planner.plan(scene)
    planner.configure(backend="torch")
    planner.plan(_moved(rng, scene, 1, False))
    assert planner.last_field_update.mode == "full"


def test_an_unchanged_scene_is_served_from_the_cache():
    planner = _planner("local")
    scene = _scene(np.random.default_rng(2), 4)
    planner.plan(scene)
    planner.plan(scene, start=scene.start + 0.01)
    assert planner.last_field_update.mode == "cached"


def test_an_update_that_reaches_most_tiles_computes_the_whole_field_instead():
    planner = _planner("local")
    rng = np.random.default_rng(5)
    obs = np.column_stack([rng.uniform(-0.8, 0.8, (30, 2)), np.full(30, 0.12)])
    obs = obs[np.hypot(obs[:, 0] + 0.95, obs[:, 1] + 0.95) > 0.3]
    obs = obs[np.hypot(obs[:, 0] - 0.95, obs[:, 1] - 0.95) > 0.3]
    scene = Scene(name="dense", bounds=(-1.0, 1.0, -1.0, 1.0), start=np.array([-0.95, -0.95]),
                  goal=np.array([0.95, 0.95]), obstacles=obs)
    planner.plan(scene)
    everything = _moved(np.random.default_rng(6), scene, len(scene.obstacles), resize=False)
    planner.plan(everything)
    assert planner.last_field_update.mode == "full"
    planner.field.max_share = 1.0
    planner.plan(_moved(np.random.default_rng(7), everything, len(scene.obstacles), resize=False))
    assert planner.last_field_update.mode == "incremental"
    assert planner.last_field_update.tiles > 0.4 * planner.last_field_update.of
