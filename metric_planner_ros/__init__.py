"""metric_planner_ros: geodesic path planning on a learned Riemannian metric field.

The pure-Python core lives in :mod:`metric_planner_ros.core` (no ROS imports);
the ROS 2 node and its message conversions in :mod:`metric_planner_ros.ros`.
"""

__version__ = "0.1.0"
