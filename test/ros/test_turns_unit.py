"""ros/turns.py without ROS: a waiting request takes the planner lock before the worker's next plan."""
from __future__ import annotations

import threading
import time

from metric_planner_ros.ros.turns import Turns


def test_no_waiting_request_means_no_wait():
    turns = Turns(threading.RLock())
    t0 = time.monotonic()
    turns.let_requests_go_first(timeout=5.0)
    assert time.monotonic() - t0 < 1.0 and turns.waiting == 0


def test_a_request_waiting_for_the_lock_goes_before_the_workers_next_plan():
    lock = threading.RLock()
    turns = Turns(lock)
    order = []
    lock.acquire()                                   # the worker is planning
    requester = threading.Thread(target=lambda: _request(turns, order))
    requester.start()
    while turns.waiting == 0:                        # the request now waits for the lock
        time.sleep(0.001)
    lock.release()                                   # the worker's plan ends ...
    turns.let_requests_go_first(timeout=5.0)         # ... and it lets the request go first
    with lock:
        order.append('worker')
    requester.join(5.0)
    assert order == ['request', 'worker'] and turns.waiting == 0


def test_a_request_that_fails_inside_still_leaves_the_count_right():
    turns = Turns(threading.RLock())
    try:
        with turns.request():
            raise RuntimeError('boom')
    except RuntimeError:
        pass
    assert turns.waiting == 0


def _request(turns, order):
    with turns.request():
        time.sleep(0.05)                             # the worker must not slip in meanwhile
        order.append('request')
