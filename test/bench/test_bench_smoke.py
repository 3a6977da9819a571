"""Smoke test of the bench machinery (issue 5): a tiny run, the report it writes, every path verified.

Uses the tiny configuration (2 paper scenes, 2 random scenes, 51² grid, no ROS, no profile). The
scipy grid-Dijkstra peer must always run; pyastar2d and OMPL run when importable (they are in
requirements-bench.txt, not in requirements.txt), and when they are not the report must say so.
"""
import math
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from bench import peers, report  # noqa: E402
from bench.run import Config, run  # noqa: E402


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    cfg = Config.tiny()
    t0 = time.perf_counter()
    res = run(cfg, log=lambda m: None)
    wall = time.perf_counter() - t0
    out = tmp_path_factory.mktemp("bench") / "PERFORMANCE.md"
    report.write(res, out)
    return cfg, res, out, wall


def test_expected_rows_and_every_path_verified(tiny):
    cfg, res, out, _ = tiny
    avail = res["peers_available"]
    assert avail["grid_dijkstra"] == ""
    for suite in ("paper", "random"):
        methods = res[suite]["methods"]
        names = list(methods)
        assert names[0].startswith("ours (cold") and names[1].startswith("ours (warm")
        assert any(n.startswith("grid Dijkstra") for n in names), "the scipy peer must always run"
        assert any(n.startswith("pyastar2d") for n in names) == (avail["pyastar2d"] == "")
        assert any(n.startswith("OMPL RRTConnect") for n in names) == (avail["ompl"] == "")
        for name, s in methods.items():
            if "floor" in name:
                continue
            assert s["runs"] > 0 and s["verified"] == s["runs"], name
            if name.startswith("ours") or name.startswith("grid Dijkstra"):
                assert s["free"] == s["runs"], name          # deterministic planners: every path collision-free
                assert 1.0 - 1e-9 <= s["median_ratio"] < 1.2, name
                assert s["min_clearance"] > 0, name
            assert math.isfinite(s["median_ms"]) and s["median_ms"] > 0, name
        assert len(res[suite]["scenes"]) == 2
    assert "bare scipy Dijkstra 101² (search only, floor)" in res["paper"]["methods"]
    for series, key in (("grid", "sizes"), ("obstacles", "counts")):
        assert res[series][key] and "ours cold" in res[series]["methods"]


def test_report_has_the_tables(tiny):
    _, res, out, _ = tiny
    text = out.read_text()
    for heading in ("## Machine and libraries", "## Targets (issue 5)", "## Stages, paper scenes (ours, cold)",
                    "## Paper scenes: ours and peers", "## Random suite", "## Grid size", "## Obstacle count"):
        assert heading in text, heading
    table = text.split("## Paper scenes: ours and peers")[1].split("Per scene (ours, cold)")[0]
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("| planner")]
    assert len(rows) == len(res["paper"]["methods"])
    assert any(r.startswith("| grid Dijkstra 51²") for r in rows)
    for name, why in res["peers_available"].items():
        if why:   # an unavailable peer is reported, never silently left out
            assert f"{name}: NO (" in text
    assert (out.parent / "figures" / "performance_scaling.png").is_file()


def test_peers_verify_against_exact_discs():
    from bench.measure import verify
    from bench.workloads import paper
    scene = paper(2)[1]          # one disc at the centre
    r = peers.grid_dijkstra(scene, 51)
    c = verify(scene, r.path)
    assert r.solved and c.free and c.clearance > 0 and c.ratio >= 1.0
    bad = verify(scene, [[-1, -1], [1, 1]])   # straight through the disc
    assert bad.returned and not bad.free and bad.clearance < 0


def test_map_search_bench_reports_its_queries(capsys):
    from bench import map_search
    assert map_search.main(["--maps", "rooms:1:90:70:0.05,blobs:2:80:80:0.05"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| rooms") or ln.startswith("| blobs")]
    assert len(rows) == 2
    for ln in rows:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert int(cells[1]) == 12                                     # every query found and planned
        med, p90 = (float(v) for v in cells[4].split(" / "))
        assert 0 < med <= p90                                          # nodes were expanded


def test_map_corridor_bench_compares_the_corridor_with_the_whole_graph(capsys):
    from bench import map_corridor
    res = map_corridor.run([(0.02, 2.0), (0.0, 0.0)], 0.0, [3], 4, kinds=("doorways", "tb3_sandbox"),
                           resolutions=(0.05,))
    assert len(res.pop(None)) == 8
    for rows in res.values():
        assert len(rows) == 8 and all(r[0] >= 1 - 1e-9 for r in rows)   # never below the whole graph's shortest
    big = map_corridor.run([(0.0, 2.0)], 0.0, [], 3, large=[("rooms", 3, 120, 90, 0.05)])   # --large's path
    assert len(big.pop(None)) == 3 and all(r[1] == "rooms" and r[5] > 0 for r in big[(0.0, 2.0)])
    assert map_corridor.main(["--settings", "0.02:2", "--seeds", "3", "--queries", "2", "--kinds", "rooms"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| 0.02, 2 |")]
    assert len(line) == 1 and int(line[0].split("|")[2]) == 4           # 2 queries x 2 resolutions
