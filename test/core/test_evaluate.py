"""Evaluation definitions checked on hand-made metrics and paths."""
import json
import math

import numpy as np
import pytest
import torch

from core_fields import FieldModel, constant_h
from metric_planner_ros.core.cli import build_parser
from metric_planner_ros.core.research.evaluate import (evaluate_scene, evaluate_suite, negative_paths, straight_penetrates,
                                              summarize, through_gap)
from metric_planner_ros.core.world.exact import shortest_path
from metric_planner_ros.core.world.geometry import polyline_length
from metric_planner_ros.core.plan.planner import MetricPlanner, PlanResult
from metric_planner_ros.core.world.scene import Scene

B = (-1.5, 1.5, -1.5, 1.5)


def scene(obstacles, name="s"):
    return Scene(name=name, bounds=B, start=np.array([-1.0, -1.0]), goal=np.array([1.0, 1.0]),
                 obstacles=np.array(obstacles, float).reshape(-1, 3))


def aniso_planner(a=1.0, b=10.0, **kw):
    """G = diag(a^2, b^2) everywhere: a segment (dx, dy) costs sqrt(a^2 dx^2 + b^2 dy^2)."""
    return MetricPlanner(FieldModel(constant_h(2 * math.log(a), 0.0, 2 * math.log(b))), **kw)


def hand_cost(path, a=1.0, b=10.0):
    d = np.diff(np.asarray(path), axis=0)
    return float(np.sum(np.sqrt(a * a * d[:, 0] ** 2 + b * b * d[:, 1] ** 2)))


class ExactPlanner:
    """Stub planner that returns the exact shortest path (identity metric)."""

    guard = True

    def configure(self, **kw):
        pass

    def plan(self, s):
        length, wp = shortest_path(s.start, s.goal, s.obstacles, s.bounds)
        ok = math.isfinite(length)
        return PlanResult(ok, ok, "" if ok else "NO_VALID_PATH", "", wp if ok else np.zeros((0, 2)), s.start, s.goal,
                          cost=length if ok else math.inf, length=polyline_length(wp) if ok else math.inf,
                          timings={"total": 0.0})

    def path_cost(self, s, path):
        return polyline_length(path)


def test_negative_paths_definition():
    s = scene([[0.3, -0.3, 0.3]])            # off the diagonal: the straight segment is free
    assert not straight_penetrates(s)
    assert [k for k, _ in negative_paths(s)] == ["centre0"]
    s2 = scene([[0.3, -0.3, 0.3], [0.0, 0.0, 0.2]])
    assert straight_penetrates(s2)
    assert [k for k, _ in negative_paths(s2)] == ["straight", "centre0", "centre1"]
    assert negative_paths(scene([])) == []


def test_separation_by_hand_for_a_known_metric():
    s = scene([[0.3, -0.3, 0.3]])
    planner = aniso_planner(refine=False)
    r = evaluate_scene(planner, s, "guarded", with_path=True)
    neg = hand_cost([[-1, -1], [0.3, -0.3], [1, 1]])     # only the centre path penetrates
    assert r["neg_cost"] == pytest.approx(neg, rel=1e-9)
    assert r["pos_cost"] == pytest.approx(hand_cost(r["path"]), rel=1e-6)
    assert r["separation"] == pytest.approx(neg / hand_cost(r["path"]), rel=1e-6)
    assert r["success"] and r["feasible"] and r["clearance"] > 0
    ref = shortest_path(s.start, s.goal, s.obstacles, s.bounds)[0]
    assert r["length_ratio"] == pytest.approx(polyline_length(np.array(r["path"])) / ref, rel=1e-9)


def test_length_ratio_of_the_exact_path_is_one():
    for obs in ([], [[0.0, 0.0, 0.3]], [[0.0, 0.0, 0.3], [0.5, 0.5, 0.3]]):
        r = evaluate_scene(ExactPlanner(), scene(obs), "guarded")
        assert r["length_ratio"] == pytest.approx(1.0, abs=1e-6)   # arcs come as fine polylines
        if obs:  # the exact path touches the rims: clearance 0, which is not "> 0" (not a success)
            assert r["clearance"] == pytest.approx(0.0, abs=1e-6)
    r = evaluate_scene(ExactPlanner(), scene([]), "guarded")
    assert r["clearance"] == "inf" and r["neg_cost"] is None and r["separation"] is None


def test_infeasible_scene_is_reported_infeasible_not_failed():
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = [[-1 + 0.35 * math.cos(t), -1 + 0.35 * math.sin(t), 0.15] for t in ang]   # walls the start in
    s = scene(ring, "walled")
    planner = MetricPlanner(FieldModel(constant_h()), refine=False)
    for mode in ("guarded", "metric"):
        r = evaluate_scene(planner, s, mode)
        assert r["feasible"] is False and r["success"] is None and r["length_ratio"] is None
    res = evaluate_suite(planner, [s, scene([], "free")], "guarded")
    sm = res["summary"]
    assert (sm["scenes"], sm["feasible"], sm["infeasible"], sm["success"], sm["failed"]) == (2, 1, 1, 1, [])


def test_metric_mode_failure_counts_as_failure():
    # identity metric, guard off: the straight segment goes through the disc
    s = scene([[0.0, 0.0, 0.3]])
    planner = MetricPlanner(FieldModel(constant_h()), refine=False)
    r = evaluate_scene(planner, s, "metric")
    assert r["feasible"] and r["success"] is False and r["clearance"] < 0
    g = evaluate_scene(planner, s, "guarded")
    assert g["success"] is True and g["length_ratio"] < 1.1   # grid path (refine off)
    sm = summarize([r, g])
    assert sm["success"] == 1 and sm["failed"] == ["s"]


def test_through_gap():
    s = scene([[-0.35, 0.35, 0.3], [0.35, -0.35, 0.3]], "corridor_x")
    assert through_gap(np.array([[-1, -1], [1, 1]], float), s) is True
    assert through_gap(np.array([[-1, -1], [-1, 1], [1, 1]], float), s) is False


def test_cli_eval_json(tmp_path, capsys, monkeypatch):
    suite = tmp_path / "suite.yaml"
    suite.write_text("scenes:\n  - {name: a, bounds: [-1.5, 1.5, -1.5, 1.5], start: [-1, -1], goal: [1, 1], "
                     "obstacles: [[0, 0, 0.3]]}\n  - {name: b, bounds: [-1.5, 1.5, -1.5, 1.5], start: [-1, -1], "
                     "goal: [1, 1], obstacles: []}\n")
    args = build_parser().parse_args(["eval", str(suite), "--json", "--mode", "both"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["mode"] for r in out["results"]] == ["guarded", "metric"]
    for res in out["results"]:
        for row in res["scenes"]:
            for key in ("name", "obstacles", "feasible", "success", "pos_cost", "neg_cost", "separation", "length",
                        "length_ratio", "clearance", "time_ms"):
                assert key in row
    args = build_parser().parse_args(["eval", str(suite)])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "summary: success" in text and "length ratio median" in text
