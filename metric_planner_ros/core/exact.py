"""The documented import path ``metric_planner_ros.core.exact`` (docs/API.md): re-exports ``core.world.exact``."""
from .world.exact import *  # noqa: F401,F403
from .world.exact import __all__  # noqa: F401
