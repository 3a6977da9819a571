"""The node never dies: refused input as a failed result, callbacks that cannot raise, an executor that keeps spinning."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import rclpy
from nav_msgs.msg import Path as PathMsg
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException


@dataclass
class Rejected:
    """A failed plan for input the node refused before it reached the planner.

    Duck-types the fields of the core's PlanResult that the node reports.
    """

    reason: str
    message: str
    success: bool = False
    collision_free: bool = False
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cost: float = math.inf
    cost_grid: float = math.inf
    length: float = 0.0
    clearance: float = math.nan
    timings: dict = field(default_factory=lambda: {'total': 0.0})
    start: np.ndarray | None = None
    goal: np.ndarray | None = None


def never_raises(method):
    """Callbacks log unexpected exceptions instead of propagating them into the executor.

    A failed ``~/make_plan`` still answers (an empty plan in the global frame); a failed parameter
    callback refuses the change with the exception as its reason. The undecorated callback stays
    reachable as ``__wrapped__`` (the reliability tests call it, so an error the net would hide still
    fails them).

    Shutdown: the callback passes the node's ``_gate`` (shutdown.CallbackGate). Once it is closed,
    callbacks return that same fallback answer at once, and an exception raised while the node is
    ending (a destroyed handle, a dead context) is not an error: it is dropped silently.
    """
    @functools.wraps(method)
    def wrapper(self, *args):
        gate = getattr(self, '_gate', None)
        if gate is not None and not gate.enter():
            return _fallback(self, method, args, 'the node is shutting down')
        if gate is not None and _ending(self, gate):     # Ctrl-C: rclpy has shut the context down already
            gate.leave()
            return _fallback(self, method, args, 'the node is shutting down')
        try:
            return method(self, *args)
        except Exception as e:  # noqa: BLE001 - the node must keep serving
            text = f'{method.__name__}: unexpected {type(e).__name__}: {e}'.replace('\n', ' ')
            if not _ending(self, gate):
                try:
                    self.get_logger().error(text)
                except Exception:  # noqa: BLE001 - logging itself failed (shutdown); stay silent
                    pass
            return _fallback(self, method, args, text)
        finally:
            if gate is not None:
                gate.leave()
    return wrapper


def _ending(node, gate) -> bool:
    """The node is being shut down (its gate is closed, or its context is no longer valid)."""
    try:
        return (gate is not None and gate.closed) or not node.context.ok()
    except Exception:  # noqa: BLE001 - no context any more
        return True


def _fallback(node, method, args, reason: str):
    """The answer of a callback that could not run: an empty plan, a refused parameter change, or nothing."""
    for a in args:
        if isinstance(a, GetPlan.Response):
            try:
                a.plan = PathMsg()
                a.plan.header.frame_id = node._cfg['global_frame']
            except Exception:  # noqa: BLE001
                pass
            return a
    if method.__name__ == '_on_set_parameters':
        return SetParametersResult(successful=False, reason=reason)
    return None


def spin_resilient(executor, node) -> None:
    """Spin until shutdown; an exception that escapes the executor is logged and spinning goes on.

    The node's callbacks catch their own errors; this is the second line (e.g. rclpy failing to
    send a response to a client that vanished).
    """
    while rclpy.ok(context=node.context):
        try:
            executor.spin()
            return
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as e:  # noqa: BLE001 - keep serving
            if not node.context.ok():    # the context was shut down under the executor (SIGTERM): the end
                return
            if teardown_race(node, e):
                node.get_logger().debug(f'executor: {e} (an entity the node destroyed; still spinning)')
                continue
            node.get_logger().error(f'executor: {type(e).__name__}: {e}; still spinning')


def teardown_race(node, e: Exception) -> bool:
    """rclpy's race, not an error: a lifecycle cleanup or shutdown destroyed publishers and subscriptions (in a
    transition callback) while the executor's thread was adding their QoS event handlers to its wait set, which
    then raises InvalidHandle "destruction was requested" and ends ``spin()`` (seen in 1 of ~750 test runs).

    Since interfaces.py the node's own publishers and subscriptions have no event handlers, so its cleanup no
    longer destroys any and the race should not occur; this stays as a second line should handlers come back
    (an rclpy that adds its own to every entity)."""
    return (isinstance(e, InvalidHandle) and 'destruction was requested' in str(e)
            and getattr(node, 'interfaces_destroyed', 0) > 0)
