"""ros/worker.py without ROS: the planning thread runs once per wake (wakes during a run coalesce into one more
run), ends after its current run on stop, and starts afresh after a stop."""
from __future__ import annotations

import threading
import time

from metric_planner_ros.ros.worker import PlanningWorker


def wait_until(cond, timeout=5.0):
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, 'timed out'
        time.sleep(0.001)


def test_a_wake_runs_the_drain_in_the_worker_thread_not_in_the_caller():
    threads = []
    worker = PlanningWorker(lambda: threads.append(threading.current_thread().name), name='pw_test')
    assert not worker.wake()                         # never started: nothing runs
    worker.start()
    try:
        assert worker.wake()
        wait_until(lambda: threads)
        assert threads == ['pw_test'] and worker.runs == 1
    finally:
        assert worker.stop(5.0)
    assert not worker.alive


def test_wakes_during_a_run_coalesce_into_one_more_run():
    entered, release = threading.Event(), threading.Event()
    runs = []

    def run():
        runs.append(len(runs))
        if len(runs) == 1:
            entered.set()
            release.wait(5.0)

    worker = PlanningWorker(run)
    worker.start()
    try:
        worker.wake()
        assert entered.wait(5.0)
        for _ in range(5):                           # inputs arriving while the first plan runs
            assert worker.wake()
        release.set()
        wait_until(lambda: len(runs) == 2)
        time.sleep(0.05)
        assert len(runs) == 2                        # one more drain, not five
    finally:
        worker.stop(5.0)


def test_stop_waits_for_the_run_in_progress_and_wakes_after_it_do_nothing():
    started, done = threading.Event(), []

    def run():
        started.set()
        time.sleep(0.1)
        done.append(True)

    worker = PlanningWorker(run)
    worker.start()
    worker.wake()
    assert started.wait(5.0)
    assert worker.stop(5.0) and done == [True] and not worker.alive
    assert not worker.wake()
    assert worker.runs == 1


def test_start_after_stop_is_a_fresh_thread_and_stop_from_inside_does_not_deadlock():
    seen = []
    worker = PlanningWorker(lambda: seen.append(worker.stop(5.0)))    # a run that ends the worker itself
    worker.start()
    first = worker._thread
    worker.wake()
    wait_until(lambda: not worker.alive)
    assert seen == [True]
    worker.start()
    assert worker.alive and worker._thread is not first
    worker.wake()
    wait_until(lambda: len(seen) == 2)
    wait_until(lambda: not worker.alive)


def test_a_stop_that_times_out_says_so():
    release = threading.Event()
    worker = PlanningWorker(lambda: release.wait(5.0))
    worker.start()
    worker.wake()
    wait_until(lambda: worker.runs == 1)
    assert worker.stop(0.05) is False and worker.alive
    release.set()
    wait_until(lambda: not worker.alive)
