"""The layout of docs/DESIGN.md holds: imports point one way (ros -> plan -> metric -> world, research above),
the core never imports rclpy, and no module is over 500 lines."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "metric_planner_ros"

# stage -> the stages it may import (its own included); "compile" is the leaves every stage may use: compile.py
# (numba) and blas.py (single-threaded BLAS scopes)
LEAVES = ("compile", "blas")
ALLOWED = {
    "compile": {"compile"},
    "world": {"world", "compile"},
    "metric": {"metric", "world", "compile"},
    "plan": {"plan", "metric", "world", "compile"},
    "research": {"research", "plan", "metric", "world", "compile", "core"},
    "core": {"core", "world", "metric", "plan", "research", "compile"},    # core/__init__, cli, the API aliases
    "ros": {"ros", "core", "world", "metric", "plan", "compile"},
}


def stage_of(path: Path) -> str:
    rel = path.relative_to(PKG).parts
    if rel[0] == "ros":
        return "ros"
    if rel[0] == "core":
        if len(rel) == 2:
            return "compile" if rel[1][:-3] in LEAVES else "core"
        return rel[1]
    return "package"


def imported_stages(path: Path) -> set:
    """The stages a module imports (absolute metric_planner_ros.* and relative imports, also inside functions)."""
    tree = ast.parse(path.read_text())
    pkg_parts = list(path.relative_to(PKG.parent).with_suffix("").parts)[:-1]
    out = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                names = [mod] if node.module else [f"{mod}.{a.name}" for a in node.names]
            else:
                names = [node.module or ""]
        for name in names:
            parts = name.split(".")
            if parts[0] == "rclpy":
                out.add("rclpy")
            if parts[0] != "metric_planner_ros" or len(parts) < 2:
                continue
            if parts[1] == "ros":
                out.add("ros")
            elif parts[1] == "core":
                if len(parts) == 2:
                    out.add("core")
                elif parts[2] in LEAVES:
                    out.add("compile")
                elif parts[2] in ALLOWED:
                    out.add(parts[2])
                else:
                    out.add("core")      # core.cli, core.scene, ... (top-level core modules)
    return out


MODULES = sorted(PKG.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_point_one_way(path):
    stage = stage_of(path)
    if stage == "package":
        return
    got = imported_stages(path)
    if stage != "ros":
        assert "rclpy" not in got, f"{path}: the core must not import rclpy"
    bad = got - ALLOWED[stage] - {"rclpy"}
    assert not bad, f"{path} ({stage}) imports {sorted(bad)}: an upward arrow"


def test_the_product_never_imports_research():
    for path in MODULES:
        if stage_of(path) in ("world", "metric", "plan", "ros", "compile"):
            assert "research" not in imported_stages(path), path


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_is_over_500_lines(path):
    n = len(path.read_text().splitlines())
    assert n <= 500, f"{path} has {n} lines"


def test_the_checker_sees_an_upward_arrow(tmp_path):
    # the test above can fail: a world module importing the planner is reported
    bad = PKG / "core" / "world" / "_probe_upward.py"
    try:
        bad.write_text("from ..plan.planner import MetricPlanner\n")
        assert "plan" in imported_stages(bad) and "plan" not in ALLOWED[stage_of(bad)]
    finally:
        bad.unlink()
