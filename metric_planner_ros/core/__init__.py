"""Pure-Python core (never imports rclpy): scene, metric network, path cost, geodesic planner.

The scene names import without torch (fast for small tools such as ``metric_planner_scene``);
the network and planner names load torch on first access.
"""
from importlib import import_module

from .scene import Problem, Scene, SceneError, default_scene, load_scene, load_suite, save_scene, save_suite

_LAZY = {"CheckpointError": "checkpoint", "load_checkpoint": "checkpoint", "save_checkpoint": "checkpoint",
         "MetricNet": "model", "ModelConfig": "model", "REASONS": "planner", "MetricPlanner": "planner",
         "PlanResult": "planner"}

__all__ = sorted(["Problem", "Scene", "SceneError", "default_scene", "load_scene", "load_suite", "save_scene",
                  "save_suite", *_LAZY])


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
