"""Hand-made metric fields for planner tests."""
import numpy as np
import torch

from metric_planner_ros.core.metric.model import MetricNet, ModelConfig


class FieldModel(MetricNet):
    """A MetricNet whose H(s) is a given function of the query points (for planner tests)."""

    def __init__(self, h_of_points):
        super().__init__(ModelConfig())
        self.h_of_points = h_of_points

    def lie_field(self, obstacles, goal, points, params=None):
        return self.h_of_points(points)


def constant_h(a=0.0, b=0.0, c=0.0):
    return lambda p: torch.tensor([a, b, c], dtype=p.dtype).expand(p.shape[0], 3)


