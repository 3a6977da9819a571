"""The documented import path ``metric_planner_ros.core.geometry`` (docs/API.md): re-exports ``core.world.geometry``."""
from .world.geometry import *  # noqa: F401,F403
from .world.geometry import __all__  # noqa: F401
