"""Requests go before the stream: the planning worker lets a waiting ``~/make_plan`` take the planner first.

The node's planner lock (an RLock) is not fair: the worker, draining a 20 Hz stream, released it and took it
back at once, and a ``~/make_plan`` request waited behind plan after plan (round trip p99 675 ms, up to 1 s,
in ``python -m bench.stream_load``). ``Turns`` counts the requests waiting for the lock; the worker waits,
between two plans, until none is (or ``YIELD_TIMEOUT``).
"""
from __future__ import annotations

import threading
from contextlib import contextmanager

YIELD_TIMEOUT = 0.5     # s: the worker never waits longer than this for the requests ahead of it


class Turns:
    """Requests waiting for ``lock`` are served before the worker's next plan."""

    def __init__(self, lock):
        self._lock = lock
        self._cv = threading.Condition()
        self._waiting = 0

    @contextmanager
    def request(self):
        """Hold ``lock`` as a request: counted as waiting until it has the lock."""
        with self._cv:
            self._waiting += 1
        counted = True
        try:
            with self._lock:
                with self._cv:
                    self._waiting -= 1
                    counted = False
                    self._cv.notify_all()
                yield
        finally:
            if counted:                       # never got the lock (an exception while waiting)
                with self._cv:
                    self._waiting -= 1
                    self._cv.notify_all()

    def let_requests_go_first(self, timeout: float = YIELD_TIMEOUT) -> None:
        """The worker, between two plans (lock not held): wait until no request is waiting for the lock."""
        with self._cv:
            self._cv.wait_for(lambda: self._waiting == 0, timeout=timeout)

    @property
    def waiting(self) -> int:
        return self._waiting
