"""Smoke test of ``python -m bench.maps`` (issue 12): its quick mode on a tiny map, the JSON it writes, the
section it puts into a Markdown page, and its independent collision check. No timing assertions."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from bench.map_geometry import DenseChecker, centre_clearance, reference_graph  # noqa: E402
from bench.maps_report import SECTION  # noqa: E402


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("maps")
    doc = out / "PAGE.md"
    doc.write_text("# Page\n\n## Before\n\nkept\n\n" + SECTION + "\n\nold text\n\n## After\n\nalso kept\n")
    proc = subprocess.run([sys.executable, "-m", "bench.maps", "--quick", "--out", str(out), "--update-doc", str(doc)],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "maps.json").read_text()), (out / "maps.md").read_text(), doc.read_text(), proc.stderr


def test_json_has_every_figure(quick):
    res, _, _, log = quick
    for key in ("meta", "planner", "avail", "maps", "summary", "command", "wall_s"):
        assert key in res, key
    assert "[1/1]" in log                                  # per-map progress lines
    (mp,) = res["maps"]
    assert mp["width"] * mp["height"] == mp["cells"] and mp["origin"] == [512.3, -207.9]
    assert len(mp["queries"]) == 3 and len(mp["first"]) == 1
    for f in mp["first"]:
        assert f["ms"] >= f["prepare_ms"] > 0 and set(f["prepare_timings"]) >= {"decompose", "guard", "total"}
    peers = [k for k, why in res["avail"].items() if not why]
    for q in mp["queries"]:
        assert q["ref_length"] >= q["euclid"] - 1e-9 > 0     # the grid optimum is no shorter than the segment
        assert q["baseline"]["ms"] > 0 and q["baseline"]["length"] >= q["ref_length"] - 1e-9
        o = q["ours"]
        assert o["ms"] > 0 and o["check"]["returned"] == (o["success"] or o["reason"] == "PATH_IN_COLLISION")
        for p in peers:
            assert q[p]["check"]["returned"] == q[p]["success"]
    for kind in ("rooms", "all"):
        s = res["summary"][kind]["ours"]
        for key in ("length_ratio", "clearance", "first_ms", "later_ms", "first_over_baseline", "later_over_baseline"):
            assert set(s[key]) >= {"median", "p90", "max", "n"}, key


def test_safety_counts_are_sane(quick):
    res, _, _, _ = quick
    qs = res["maps"][0]["queries"]
    s = res["summary"]["all"]
    o = s["ours"]
    assert o["success"] + sum(o["reasons"].values()) == s["queries"] == len(qs)
    assert o["free"] + o["false_claims"] == o["success"]
    assert o["false_claims"] == 0                          # every path ours returns is collision-free
    assert o["success"] == len(qs)                         # every query of the quick map is feasible and answered
    for q in qs:
        if q["ours"]["success"]:
            c = q["ours"]["check"]
            assert c["free"] and c["status"] == "free" and c["inside"] and c["ends"] and c["clearance"] > 0
            rep = q["ours"]["clearance_reported"]
            if rep is not None and rep < 0.3:              # the dense check's exact window reaches 0.6 m - r
                assert c["clearance"] == pytest.approx(rep, abs=1e-3)     # two independent exact checks agree
            assert q["ours"]["length"] / q["ref_length"] < 1.2
    for peer in ("pyastar2d", "ompl"):
        if peer in s:
            p = s[peer]
            assert p["free"] + p["false_claims"] == p["success"] <= p["runs"] == len(qs)


def test_markdown_section_and_page(quick):
    _, md, page, _ = quick
    assert md.startswith(SECTION)
    for part in ("### Targets", "### Ours, per map kind", "### Peers on the same queries", "| rooms |", "| all |",
                 "python -m bench.maps --quick", "NavFn about 146 ms", "Smac 2D A* about 243 ms"):
        assert part in md, part
    assert "old text" not in page and "kept" in page and "also kept" in page
    assert page.index("## Before") < page.index(SECTION) < page.index("## After")


def test_dense_checker_certifies_and_flags():
    blocked = np.zeros((20, 30), bool)
    blocked[10, 10:20] = True                              # a wall: y in [1.0, 1.1], x in [1.0, 2.0] (res 0.1)
    chk = DenseChecker(blocked, 0.1, (0.0, 0.0), 0.2)
    through = chk.check([[1.5, 0.2], [1.5, 1.8]])
    assert through["returned"] and not through["free"] and through["status"] == "collision"
    graze = chk.check([[0.5, 0.8 + 1e-4], [2.5, 0.8 + 1e-4]])      # 0.1 mm inside the grown wall
    assert graze["status"] == "collision"
    clear = chk.check([[0.5, 0.8 - 1e-3], [2.5, 0.8 - 1e-3]])     # 1 mm outside
    assert clear["free"] and clear["clearance"] == pytest.approx(1e-3, abs=1e-9)
    corner = chk.check([[0.5, 1.25], [1.0 - 0.2 * math.sqrt(0.5) - 1e-3, 1.25]])
    assert corner["free"]
    assert not chk.check([[0.5, 0.5]])["returned"]
    assert not chk.check([[0.5, 0.5], [5.0, 0.5]])["inside"]


def test_reference_graph_moves_only_through_safe_cells():
    blocked = np.zeros((9, 9), bool)
    blocked[4, :8] = True                                  # a wall with one gap at the right end
    cc = centre_clearance(blocked, 1.0, 4.0)
    assert cc[3, 0] == pytest.approx(0.5) and cc[2, 2] == pytest.approx(1.5) and cc[4, 8] == pytest.approx(0.5)
    safe = cc > 0.0
    g = reference_graph(safe, 1.0)
    from scipy.sparse.csgraph import dijkstra
    d = dijkstra(g, indices=0)
    assert math.isfinite(d[8 * 9]) and d[8 * 9] > 8.0      # around through the gap
    open_ = np.ones((5, 5), bool)
    assert reference_graph(open_, 1.0)[0, 2 * 5 + 1] == pytest.approx(math.sqrt(5))   # a knight move
    open_[1, 0] = False                                    # one of the two cells that move crosses
    assert reference_graph(open_, 1.0)[0, 2 * 5 + 1] == 0
