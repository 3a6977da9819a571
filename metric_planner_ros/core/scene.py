"""The documented import path ``metric_planner_ros.core.scene`` (docs/API.md): re-exports ``core.world.scene``."""
from .world.scene import *  # noqa: F401,F403
from .world.scene import __all__  # noqa: F401
