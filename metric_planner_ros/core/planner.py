"""The documented import path ``metric_planner_ros.core.planner`` (docs/API.md): re-exports ``core.plan.planner``."""
from .plan.planner import *  # noqa: F401,F403
from .plan.planner import __all__  # noqa: F401
