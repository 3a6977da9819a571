"""A clean end: callbacks stop at a gate, in-flight ones are waited for, then the node is destroyed.

rclpy's ``Executor.shutdown`` does not wait for callbacks already running in a
MultiThreadedExecutor's threads, and on Ctrl-C rclpy's signal handler shuts the context down
before ``main`` sees the KeyboardInterrupt. A callback that is still running then (a plan, a big
message being refused) would publish on a destroyed handle or a dead context and log an
``InvalidHandle`` error. So every callback of the node passes a :class:`CallbackGate`
(``safety.never_raises`` enters it): closing the gate makes new callbacks return at once, and the
node is destroyed only after the running ones have left (or a timeout).
"""
from __future__ import annotations

import gc
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

from metric_planner_ros.ros.safety import spin_resilient

DRAIN_TIMEOUT = 10.0        # seconds to wait for in-flight callbacks (a plan is bounded by max_planning_time)

# The GIL's switch interval in the node (Python's default 5 ms). The planning worker calls many short compiled
# kernels that release the GIL; each time it must win the GIL back from the executor's spinning threads, which
# hold it for a whole interval: a 5 ms plan took 100-400 ms in the node under a 20 Hz stream (bench/stream_load).
SWITCH_INTERVAL = 0.0002


def freeze_startup_objects() -> int:
    """Move every object alive now (the imported modules, torch, numba, the loaded planner) out of the cyclic
    garbage collector's reach (``gc.freeze``); returns how many.

    Python's full (generation 2) collection walks every tracked object: ~275,000 in the node, 96 ms each time, a
    few times a minute under a 20 Hz stream, during which no callback runs (the stream's latency p99 went from
    83 to 21 ms without ~/make_plan calls, bench/stream_load.py). Objects made later are collected as usual, and a
    frozen object that becomes garbage is still freed by reference counting; only a reference cycle among frozen
    objects is never collected (a planner replaced by a parameter change: at most once per change).
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class CallbackGate:
    """Counts the callbacks in flight; once closed, lets none in."""

    def __init__(self):
        self._cond = threading.Condition()
        self._inside = 0
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    def enter(self) -> bool:
        """True (and counted) unless the gate is closed; pair with ``leave`` when True."""
        with self._cond:
            if self._closed:
                return False
            self._inside += 1
            return True

    def leave(self) -> None:
        with self._cond:
            self._inside -= 1
            self._cond.notify_all()

    def close(self, timeout: float = DRAIN_TIMEOUT) -> bool:
        """Let no new callback in and wait for the running ones; False if some still run after ``timeout`` s."""
        with self._cond:
            self._closed = True
            return self._cond.wait_for(lambda: self._inside <= 0, timeout=timeout)


def run_node(factory, args=None, num_threads: int = 4) -> int:
    """Entry point of a managed node: spin until Ctrl-C, SIGTERM or shutdown, then end cleanly.

    ``factory()`` builds the node (with autostart it is configured and active). Exits 1 with
    ``<name>: cannot start: <reason>`` when construction fails. Whatever ends the spin, the node is
    closed (``node.close()``: gate, in-flight callbacks, lifecycle shutdown) and destroyed, then
    rclpy is shut down.
    """
    rclpy.init(args=args)
    sys.setswitchinterval(SWITCH_INTERVAL)
    node = executor = None
    code = 0
    try:
        node = factory()
        freeze_startup_objects()       # after configure (autostart): the planner and its caches too
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        spin_resilient(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as e:  # noqa: BLE001 - ConfigError, SceneError, CheckpointError, OSError...
        text = str(e).replace('\n', ' ')
        name = getattr(factory, 'NODE_NAME', 'node')
        print(f'{name}: cannot start: {type(e).__name__}: {text}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown()
    return code
