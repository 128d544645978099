"""Decorators on the run's clock (py_trees' ``Timeout`` uses the wall clock) and a blackboard guard.

Both clock decorators receive the clock in ``setup(clock=...)``, like leaves; the runner passes it.
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from visograsp_bt.executive.clock import Clock

TIME_EPS_S = 1e-9
"""Tolerance for comparing sums of tick periods with a duration (0.1 * 3 != 0.3 in floating point)."""


def _clock_from(kwargs: dict[str, Any], owner: py_trees.behaviour.Behaviour) -> Clock:
    clock = kwargs.get("clock")
    if clock is None:
        raise RuntimeError(f"{type(owner).__name__} '{owner.name}' needs setup(clock=...)")
    return clock


class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE when the child is still RUNNING ``duration_s`` after it started, on the run's clock.

    The child is ticked first; if it is still RUNNING once the budget is spent it is stopped (INVALID)
    and the decorator returns FAILURE. Otherwise the child's status passes through.

    Args:
        name: instance name.
        child: the decorated subtree.
        duration_s: budget (s of run time).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration_s: float) -> None:
        super().__init__(name=name, child=child)
        self.duration_s = duration_s
        self.clock: Clock | None = None
        self.start_s = 0.0

    def setup(self, **kwargs: Any) -> None:
        """Take the run's clock from ``clock``."""
        self.clock = _clock_from(kwargs, self)

    def initialise(self) -> None:
        """Start the budget."""
        assert self.clock is not None, "setup() was not called"
        self.start_s = self.clock.now_s()
        self.feedback_message = "running within budget"

    def update(self) -> Status:
        """Fail and stop the child once the budget is spent, else reflect the child."""
        assert self.clock is not None, "setup() was not called"
        if self.decorated.status == Status.RUNNING:
            if self.clock.now_s() - self.start_s >= self.duration_s - TIME_EPS_S:
                self.decorated.stop(Status.INVALID)
                self.feedback_message = f"timed out after {self.duration_s:g} s"
                return Status.FAILURE
            self.feedback_message = "running within budget"
            return Status.RUNNING
        self.feedback_message = "child finished within budget"
        return self.decorated.status


class RateLimit(py_trees.decorators.Decorator):
    """Tick the child at most once per ``period_s`` of run time; in between, repeat its last result.

    A RUNNING child is ticked every tick (a started action is never starved). Once the child has
    finished, it is ticked again only ``period_s`` after the tick that started it; the ticks in between
    return that last SUCCESS/FAILURE without ticking the child.

    Args:
        name: instance name.
        child: the decorated subtree.
        period_s: minimum run time between two starts of the child (s).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, period_s: float) -> None:
        super().__init__(name=name, child=child)
        self.period_s = period_s
        self.clock: Clock | None = None
        self.last_start_s: float | None = None
        self.last_result = Status.INVALID

    def setup(self, **kwargs: Any) -> None:
        """Take the run's clock from ``clock``."""
        self.clock = _clock_from(kwargs, self)

    def tick(self) -> Any:
        """Tick the child when it is running or due; otherwise repeat its last result."""
        assert self.clock is not None, "setup() was not called"
        now = self.clock.now_s()
        due = self.last_start_s is None or now - self.last_start_s >= self.period_s - TIME_EPS_S
        if self.decorated.status == Status.RUNNING or due:
            if self.decorated.status != Status.RUNNING:
                self.last_start_s = now
            yield from super().tick()
            return
        self.feedback_message = "holding last result until due"
        self.status = self.last_result
        yield self

    def update(self) -> Status:
        """Reflect the child and remember a finished result."""
        status = self.decorated.status
        if status != Status.RUNNING:
            self.last_result = status
        self.feedback_message = "child ticked"
        return status


class BlackboardGuard(py_trees.decorators.EternalGuard):
    """Tick the child only while blackboard ``key`` equals ``value``; otherwise stop it and FAIL.

    An :class:`py_trees.decorators.EternalGuard` whose condition is checked before every tick; a key
    that was never written counts as not equal.

    Args:
        name: instance name.
        child: the guarded subtree.
        key: blackboard key to check.
        value: the value that lets the child run.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, key: str, value: Any) -> None:
        self.key = key
        self.value = value
        super().__init__(name=name, child=child, condition=self._holds, blackboard_keys=[key])

    def _holds(self) -> bool:
        holds = bool(self.blackboard.exists(self.key) and self.blackboard.get(self.key) == self.value)
        self.feedback_message = f"{self.key} == {self.value!r}" if holds else f"{self.key} != {self.value!r}"
        return holds
