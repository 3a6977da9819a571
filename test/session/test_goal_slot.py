"""ros/goal_slot.py without ROS: a new goal preempts the running one at once, cancel ends a goal at once, jobs run
one at a time in order on the runner's thread, a job whose goal ended before its turn is skipped, a ticket ends
exactly once, and closing or stopping ends every open goal."""
from __future__ import annotations

import threading
import time

from metric_planner_ros.ros.goal_slot import (CANCELED, CLOSED, DONE, FAILED, PREEMPTED, GoalSlot, PlanRunner,
                                              Ticket)


def run_in_thread(slot, ticket, job, **kw):
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault('t', slot.run(ticket, job, **kw)), daemon=True)
    thread.start()
    return thread, out


def running_goal(slot, key='a', **kw):
    """Goal ``key`` admitted and its job running on the runner until ``release`` is set: (ticket, thread, out,
    release)."""
    release = threading.Event()
    ticket = slot.admit(key)
    thread, out = run_in_thread(slot, ticket, lambda tk: release.wait(5.0), **kw)
    time.sleep(0.05)
    return ticket, thread, out, release


def test_a_ticket_ends_once_and_the_first_end_wins():
    t = Ticket('a')
    assert not t.ended and not t.wait(0)
    assert t.finish(PREEMPTED, 'b') and t.ended and t.wait(0)
    assert not t.finish(DONE, 42) and not t.finish(CANCELED)
    assert (t.end, t.value) == (PREEMPTED, 'b')


def test_a_job_runs_on_the_runner_thread_and_its_value_ends_the_ticket():
    runner = PlanRunner('runner_test')
    slot = GoalSlot(runner)
    ticket = slot.admit('a')
    names = []
    out = slot.run(ticket, lambda t: names.append(threading.current_thread().name) or 'path')
    assert (out.end, out.value, names) == (DONE, 'path', ['runner_test'])
    assert slot.ticket('a') is None and slot.current is None          # released
    assert runner.stop(5.0) and not runner.alive


def test_a_new_goal_preempts_the_running_one_at_once_and_waits_for_its_plan():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    entered, release, order = threading.Event(), threading.Event(), []

    def long_job(t):
        order.append('first')
        entered.set()
        release.wait(5.0)
        return 'stale'

    first = slot.admit('first')
    thread, out = run_in_thread(slot, first, long_job)
    assert entered.wait(5.0)
    second = slot.admit('second')                     # preempts: the first's waiter returns without its plan
    thread.join(5.0)
    assert not thread.is_alive() and out['t'].end == PREEMPTED and out['t'].value == 'second'
    t2, out2 = run_in_thread(slot, second, lambda t: order.append('second') or 'fresh')
    time.sleep(0.1)
    assert order == ['first'], 'only one plan at a time: the second waits for the first to end'
    release.set()
    t2.join(5.0)
    assert out2['t'].end == DONE and out2['t'].value == 'fresh' and order == ['first', 'second']
    assert first.value == 'second'                    # the stale plan's value was dropped
    runner.stop(5.0)


def test_a_goal_preempted_before_its_turn_never_plans():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    ran = []
    blocker, ta, _, release = running_goal(slot)
    other = GoalSlot(runner)                           # another action sharing the runner
    b = other.admit('b')
    tb, outb = run_in_thread(other, b, lambda t: ran.append('b'))
    time.sleep(0.05)
    c = other.admit('c')                               # b is queued: preempted, it is skipped
    tc, outc = run_in_thread(other, c, lambda t: ran.append('c') or 'c')
    tb.join(5.0)
    assert outb['t'].end == PREEMPTED
    release.set()
    tc.join(5.0)
    assert outc['t'].value == 'c' and ran == ['c'] and runner.skipped == 1
    ta.join(5.0)
    assert blocker.end == DONE                        # the other action's goal was not preempted
    runner.stop(5.0)


def test_cancel_ends_an_open_goal_and_not_a_finished_one():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    _, thread, out, release = running_goal(slot)
    assert slot.cancel('a') and not slot.cancel('a')
    thread.join(5.0)
    assert out['t'].end == CANCELED
    release.set()
    done = slot.admit('b')
    slot.run(done, lambda tk: 1)
    assert not slot.cancel('b') and not slot.cancel('unknown')
    runner.stop(5.0)


def test_a_failing_job_ends_its_ticket_failed_and_the_runner_goes_on():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    bad = slot.run(slot.admit('a'), lambda t: 1 / 0)
    assert bad.end == FAILED and 'ZeroDivisionError' in bad.value
    assert slot.run(slot.admit('b'), lambda t: 'ok').value == 'ok'
    runner.stop(5.0)


def test_closing_ends_the_waiting_goals_and_a_stopped_runner_takes_no_job():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    _, thread, out, release = running_goal(slot)
    assert slot.close('cleaned up') == 1
    thread.join(5.0)
    assert out['t'].end == CLOSED and out['t'].value == 'cleaned up'
    release.set()
    assert runner.stop(5.0)
    late = slot.run(slot.admit('late'), lambda tk: 'never')
    assert late.end == CLOSED
    runner.start()                                     # configured again: it takes jobs
    assert slot.run(slot.admit('again'), lambda tk: 'yes').value == 'yes'
    runner.stop(5.0)


def test_the_closed_test_ends_a_waiting_goal():
    runner = PlanRunner()
    slot = GoalSlot(runner)
    closing = threading.Event()
    _, thread, out, release = running_goal(slot, closed=closing.is_set, poll=0.01)
    closing.set()
    thread.join(5.0)
    assert out['t'].end == CLOSED
    release.set()
    runner.stop(5.0)
