"""Timeout, RateLimit, Retry and Guard on the sim clock: one status per tick, bounded tick loops."""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
import pytest
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from behaviours.generic import StatusQueue, WaitSimTime
from visograsp_bt.executive.builtin_nodes import RetryParams, _retry
from visograsp_bt.executive.clock import SimClock
from visograsp_bt.executive.sim_decorators import BlackboardGuard, RateLimit, SimTimeout

PERIOD_S = 0.1
R, S, F, INV = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID


@pytest.fixture(autouse=True)
def fresh_blackboard() -> Iterator[None]:
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def stub(name: str, *queue: str, eventually: str = "SUCCESS") -> StatusQueue:
    return StatusQueue(name, StatusQueue.Params(queue=queue, eventually=eventually))


def tick(root: Behaviour, clock: SimClock, n: int) -> list[Status]:
    """Tick ``n`` times (bounded), advancing the clock one period after each tick."""
    out = []
    for _ in range(n):
        root.tick_once()
        out.append(root.status)
        clock.advance(PERIOD_S)
    return out


def setup(root: Behaviour, clock: SimClock) -> None:
    for node in root.iterate():
        node.setup(clock=clock)


def test_timeout_fails_when_child_runs_past_budget_on_sim_clock() -> None:
    clock = SimClock()
    child = stub("Forever", eventually="RUNNING")
    timeout = SimTimeout("Budget", child, duration_s=0.3)
    setup(timeout, clock)
    # Expect: t=0.0 R, 0.1 R, 0.2 R, 0.3 F (budget spent; child stopped to INVALID), then restarts: 0.4 R
    assert tick(timeout, clock, 5) == [R, R, R, F, R]
    assert timeout.feedback_message == "running within budget"


def test_timeout_passes_child_result_through_before_budget() -> None:
    clock = SimClock()
    child = stub("Slow", "RUNNING", "RUNNING", eventually="SUCCESS")
    timeout = SimTimeout("Budget", child, duration_s=1.0)
    setup(timeout, clock)
    # Expect: R, R, then the child's SUCCESS at t=0.2 (well within 1 s)
    assert tick(timeout, clock, 3) == [R, R, S]
    assert timeout.feedback_message == "child finished within budget"


def test_timeout_is_independent_of_wall_time() -> None:
    clock = SimClock()
    child = WaitSimTime("Wait", WaitSimTime.Params(duration_s=5.0))
    timeout = SimTimeout("Budget", child, duration_s=2.0)
    setup(timeout, clock)
    # Expect: RUNNING for ticks at 0.0 .. 1.9 (20 ticks), FAILURE at t=2.0; wall time plays no part
    statuses = tick(timeout, clock, 21)
    assert statuses == [R] * 20 + [F]
    assert child.status == INV


def test_rate_limit_starts_child_once_per_period_and_holds_result() -> None:
    clock = SimClock()
    child = stub("Perceive", eventually="SUCCESS")
    limit = RateLimit("Every0.3s", child, period_s=0.3)
    setup(limit, clock)
    # Expect: child ticked at t=0.0, 0.3, 0.6 (S each); held S in between without ticking it
    assert tick(limit, clock, 7) == [S] * 7
    assert child.ticks == 3


def test_rate_limit_keeps_ticking_a_running_child() -> None:
    clock = SimClock()
    child = stub("Move", "RUNNING", "RUNNING", "RUNNING", "FAILURE", eventually="SUCCESS")
    limit = RateLimit("Limited", child, period_s=0.5)
    setup(limit, clock)
    # Expect: started at 0.0, RUNNING until its FAILURE at 0.3; held F at 0.4; restarted at 0.5 -> S
    assert tick(limit, clock, 6) == [R, R, R, F, F, S]
    assert child.ticks == 5


def test_retry_restarts_failed_child_up_to_n_failures() -> None:
    clock = SimClock()
    child = stub("Grasp", "FAILURE", "FAILURE", eventually="SUCCESS")
    retry = _retry("Retry", RetryParams(num_failures=3), child)
    setup(retry, clock)
    # Expect: two failures are retried (RUNNING), the third attempt succeeds
    assert tick(retry, clock, 3) == [R, R, S]
    exhausted = _retry("RetryOnce", RetryParams(num_failures=2), stub("Never", eventually="FAILURE"))
    setup(exhausted, clock)
    # Expect: the first failure is retried, the second one fails the decorator
    assert tick(exhausted, clock, 2) == [R, F]


def test_guard_stops_child_when_flag_drops() -> None:
    clock = SimClock()
    writer = py_trees.blackboard.Client(name="test")
    writer.register_key("armed", access=py_trees.common.Access.WRITE)
    writer.armed = True
    child = stub("Move", eventually="RUNNING")
    guard = BlackboardGuard("WhileArmed", child, key="armed", value=True)
    setup(guard, clock)
    # Expect: R, R while armed; after the flag drops: F and the running child is stopped (INVALID)
    statuses = tick(guard, clock, 2)
    writer.armed = False
    statuses += tick(guard, clock, 1)
    assert statuses == [R, R, F]
    assert child.status == INV
    assert guard.feedback_message == "armed != True"


def test_sim_decorators_need_a_clock() -> None:
    timeout = SimTimeout("Budget", stub("X"), duration_s=1.0)
    with pytest.raises(RuntimeError, match="needs setup\\(clock=...\\)"):
        timeout.setup()
