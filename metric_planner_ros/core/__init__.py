"""Pure-Python core (never imports rclpy): scene, metric network, path cost, geodesic planner."""
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .model import MetricNet, ModelConfig
from .planner import REASONS, MetricPlanner, PlanResult
from .scene import Problem, Scene, SceneError, default_scene, load_scene, load_suite, save_scene, save_suite

__all__ = ["CheckpointError", "MetricNet", "MetricPlanner", "ModelConfig", "PlanResult", "Problem", "REASONS",
           "Scene", "SceneError", "default_scene", "load_checkpoint", "load_scene", "load_suite", "save_checkpoint",
           "save_scene", "save_suite"]
