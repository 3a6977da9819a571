"""Pure-Python core (never imports rclpy), by stage: ``world`` -> ``metric`` -> ``plan``, and ``research`` above.

``docs/DESIGN.md`` maps every stage, module and function to the paper's equations. The scene names
import without torch (fast for small tools such as ``metric_planner_scene``); the network and
planner names load torch and numba on first access. ``core.scene``, ``core.geometry``,
``core.exact`` and ``core.planner`` are the module paths docs/API.md names; they re-export the
stage modules.
"""
from importlib import import_module

from .world.scene import (Problem, Scene, SceneError, default_scene, load_scene, load_suite, save_scene,
                          save_suite)

_LAZY = {"CheckpointError": "metric.checkpoint", "load_checkpoint": "metric.checkpoint",
         "save_checkpoint": "metric.checkpoint", "MetricNet": "metric.model", "ModelConfig": "metric.model",
         "REASONS": "plan.result", "MetricPlanner": "plan.planner", "PlanResult": "plan.result",
         "ConsistentPlanner": "plan.consistency", "OccupancyMap": "world.occupancy", "load_map": "world.occupancy",
         "MapError": "world.occupancy"}

__all__ = sorted(["Problem", "Scene", "SceneError", "default_scene", "load_scene", "load_suite", "save_scene",
                  "save_suite", *_LAZY])


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
