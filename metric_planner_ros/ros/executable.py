"""The frame of the package's small executables: init rclpy, run one node's job, always clean up."""
from __future__ import annotations

import rclpy
from rclpy.node import Node


def run_with_node(name: str, job, args=None, interrupted: int = 1) -> int:
    """rclpy.init, a node called ``name``, ``job(node)``'s exit code; Ctrl-C gives ``interrupted``.

    The node is destroyed and rclpy shut down whatever happens.
    """
    rclpy.init(args=args)
    node = Node(name)
    try:
        return job(node)
    except KeyboardInterrupt:
        return interrupted
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
