"""A prepared map brought up to date with a newer map (issue 17: Nav2's costmap changes a few cells a second):
the geometry and the graph equal a fresh preparation's, the costs follow, bigger changes are refused."""
import time

import numpy as np
import pytest

from metric_planner_ros.core import MetricPlanner
from metric_planner_ros.core.plan.heuristic import deficits
from metric_planner_ros.core.research import maps
from metric_planner_ros.core.world.costmap import costmap_from_grid, costmap_grid_data, with_inflation
from metric_planner_ros.core.world.occupancy import OccupancyMap


@pytest.fixture(scope="module")
def planner():
    return MetricPlanner.load()


def moved(m: OccupancyMap, seed: int, boxes: int = 2, size: int = 6) -> OccupancyMap:
    """m with a few small obstacles added and one block of cells freed, inside the free region."""
    rng = np.random.default_rng(seed)
    occ = m.occupancy.copy()
    free = np.argwhere(occ == 0)
    for _ in range(boxes):
        i, j = free[rng.integers(len(free))]
        occ[i:i + size, j:j + size] = 100
    i, j = np.argwhere(occ == 100)[rng.integers((occ == 100).sum())]
    occ[max(i - 2, 1):i + 3, max(j - 2, 1):j + 3] = 0
    return m.with_(occupancy=occ)


def same_partition(a, b, nodes):
    return len(set(zip(a[nodes].tolist(), b[nodes].tolist()))) == len(set(a[nodes].tolist())) == \
        len(set(b[nodes].tolist()))


@pytest.mark.parametrize("kind, seed, res", [("rooms", 1, 0.05), ("blobs", 2, 0.05), ("doorways", 3, 0.025)])
def test_an_update_gives_the_graph_of_a_fresh_preparation(planner, kind, seed, res):
    m = maps.generate(kind, seed, width=220, height=180, resolution=res)
    new = moved(m, seed)
    prep = planner.prepare_map(m, robot_radius=0.2)
    fresh = planner.prepare_map(new, robot_radius=0.2)
    up = planner.update_map(prep, new)
    if up is None:                                # the change moved the planned part: refused, not wrong
        pytest.skip("the free cells' bounding box moved")
    assert up is prep and up.map is new and up.updates == 1
    assert np.array_equal(up.unsafe, fresh.unsafe)
    assert np.array_equal(up.clear, fresh.clear) and np.array_equal(up.usable, fresh.usable)
    assert np.array_equal(up.graph.fine, fresh.graph.fine) and np.array_equal(up.graph.bits, fresh.graph.bits)
    for name in ("rbits", "moves"):                               # the search's block routes (plan.route)
        assert np.array_equal(getattr(up.graph.routes, name), getattr(fresh.graph.routes, name)), name
    nodes = np.flatnonzero(fresh.graph.bits != 0)
    assert same_partition(up.graph.components, fresh.graph.components, nodes)
    assert np.array_equal(up.weight, fresh.weight)                 # Nav2's inflation of the new cells
    # the field stays (a fresh preparation's comes from the new cover): the bound's deficits follow the new cells
    assert np.allclose(up.deficits, deficits(up.g, up.usable), rtol=1e-12, atol=0)
    rng = np.random.default_rng(seed)
    for _ in range(6):                                            # and it plans on the new cells
        a, b = up.lattice.half_points[rng.choice(nodes, 2)]
        r1, r2 = planner.plan_map(up, a, b), planner.plan_map(fresh, a, b)
        assert r1.success == r2.success and r1.reason == r2.reason
        if r1.success:
            assert r1.clearance > 0


def test_an_update_of_a_costmap_follows_its_costs_and_cells(planner):
    m = maps.generate("warehouse", 4, width=240, height=200, resolution=0.05)
    as_costmap = lambda mm: costmap_from_grid(costmap_grid_data(with_inflation(mm, 0.2)), mm.width, mm.height,
                                              mm.resolution, mm.origin)
    prep = planner.prepare_map(as_costmap(m), robot_radius=0.2)
    new = as_costmap(moved(m, 4))
    fresh = planner.prepare_map(new, robot_radius=0.2)
    assert planner.update_map(prep, new) is prep
    assert np.array_equal(prep.clear, fresh.clear) and np.array_equal(prep.graph.bits, fresh.graph.bits)
    assert np.array_equal(prep.weight, fresh.weight) and prep.robot_radius == 0.0
    assert np.array_equal(prep.graph.routes.moves, fresh.graph.routes.moves)


def test_a_large_change_or_another_grid_is_prepared_afresh(planner):
    m = maps.generate("rooms", 5, width=200, height=160, resolution=0.05)
    prep = planner.prepare_map(m, robot_radius=0.2)
    occ = m.occupancy.copy()
    occ[20:120, 20:120] = 100                                      # ~30% of the cells
    assert planner.update_map(prep, m.with_(occupancy=occ)) is None
    assert planner.update_map(prep, m.with_(resolution=0.04)) is None
    assert planner.update_map(prep, m.with_(allow_unknown=True)) is None
    assert prep.map is m and prep.updates == 0                     # a refusal changes nothing


def test_a_small_update_costs_a_fraction_of_a_preparation(planner):
    # a measurement, not a speed test: the update is asserted to do less work (a window), and the ratio printed
    m = maps.generate("blobs", 6, width=600, height=600, resolution=0.05)
    t = time.perf_counter()
    prep = planner.prepare_map(m, robot_radius=0.2)
    full = time.perf_counter() - t
    new = moved(m, 6, boxes=1, size=4)
    t = time.perf_counter()
    assert planner.update_map(prep, new) is prep
    part = time.perf_counter() - t
    print(f"update {part * 1e3:.0f} ms vs preparation {full * 1e3:.0f} ms ({part / full:.2f})")
    assert prep.timings["update_cells"] < 0.001 * m.width * m.height
