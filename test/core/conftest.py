import pytest
import torch

from core_fields import FieldModel, constant_h
from metric_planner_ros.core.metric.model import MetricNet, ModelConfig


@pytest.fixture
def identity_model():
    return FieldModel(constant_h())


@pytest.fixture
def untrained_model():
    torch.manual_seed(0)
    return MetricNet(ModelConfig())
