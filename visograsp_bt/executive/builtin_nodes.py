"""The composites and decorators every tree file can use, with their declared parameters.

See ``trees/FORMAT.md`` for their semantics. ``memory`` is required on sequences and selectors (py_trees'
with/without-memory difference is the most common source of surprises, so a file must say which).
"""

from __future__ import annotations

import typing
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import py_trees
from py_trees.behaviour import Behaviour

from visograsp_bt.executive.param_types import POSITIVE
from visograsp_bt.executive.sim_decorators import BlackboardGuard, RateLimit, SimTimeout

ParallelPolicyName = Literal["success_on_all", "success_on_one", "success_on_selected"]


@dataclass(frozen=True)
class MemoryParams:
    """Parameters of Sequence and Selector."""

    memory: bool
    """True: resume at the running child; False: re-evaluate from the first child every tick."""


@dataclass(frozen=True)
class ParallelParams:
    """Parameters of Parallel (FAILURE as soon as any child fails, under every policy)."""

    policy: ParallelPolicyName
    """When the parallel succeeds: all children, one child, or the ``selected`` ones."""
    synchronise: bool = False
    """success_on_all/selected: do not re-tick children that already succeeded (py_trees' default is
    True; here False, so that every child is ticked every tick unless the file asks otherwise)."""
    selected: tuple[str, ...] = ()
    """success_on_selected: names of the children that must succeed."""


@dataclass(frozen=True)
class NoParams:
    """A node without parameters."""


@dataclass(frozen=True)
class RetryParams:
    """Parameters of Retry."""

    num_failures: int
    """Retry fails on the child's num_failures-th failure; after each earlier one it restarts the child."""


@dataclass(frozen=True)
class RepeatParams:
    """Parameters of Repeat."""

    num_success: int
    """Child successes needed before Repeat succeeds (-1: repeat forever); a failure fails at once."""


@dataclass(frozen=True)
class TimeoutParams:
    """Parameters of Timeout."""

    duration_s: Annotated[float, POSITIVE]
    """Budget on the run's clock (s) for the child to finish."""


@dataclass(frozen=True)
class RateLimitParams:
    """Parameters of RateLimit."""

    period_s: Annotated[float, POSITIVE]
    """Minimum run time between two starts of the child (s)."""


@dataclass(frozen=True)
class GuardParams:
    """Parameters of Guard."""

    key: str
    """Blackboard key the guard reads before every tick."""
    value: Any = True
    """The child runs only while the key equals this value."""


@dataclass(frozen=True)
class RecoveryParams:
    """Parameters of RecoveryNode."""

    num_retries: int
    """Recoveries allowed: after the num_retries-th successful recovery a failure of the main child fails."""


class RecoveryNode(py_trees.composites.Composite):
    """nav2's RecoveryNode: tick the main (first) child; when it fails, tick the recovery (second) child;
    a successful recovery restarts the main child on the next tick.

    SUCCESS as soon as the main child succeeds; FAILURE when the recovery fails, or when the main child
    fails after ``num_retries`` recoveries; RUNNING otherwise (main running, recovery running, or main
    about to restart). The retry count starts afresh every time the node is started.
    """

    def __init__(self, name: str, children: Sequence[Behaviour], num_retries: int) -> None:
        if len(children) != 2:
            raise ValueError(f"RecoveryNode needs exactly two children (main, recovery), got {len(children)}")
        if num_retries < 0:
            raise ValueError(f"num_retries must be >= 0, got {num_retries}")
        super().__init__(name=name, children=list(children))
        self.num_retries = num_retries
        self.retries = 0
        self._recovering = False

    def tick(self) -> typing.Iterator[Behaviour]:
        """Main child, else the recovery child, as described above."""
        if self.status != py_trees.common.Status.RUNNING:
            for child in self.children:
                if child.status != py_trees.common.Status.INVALID:
                    child.stop(py_trees.common.Status.INVALID)
            self.retries, self._recovering = 0, False
            self.initialise()
        main, recovery = self.children
        if not self._recovering:
            self.current_child = main
            yield from main.tick()
            if main.status != py_trees.common.Status.FAILURE:
                self._finish(main.status, f"main: {main.status.name}")
                yield self
                return
            if self.retries >= self.num_retries:
                self._finish(py_trees.common.Status.FAILURE, f"main failed after {self.retries} recoveries")
                yield self
                return
            self._recovering = True
        self.current_child = recovery
        yield from recovery.tick()
        if recovery.status == py_trees.common.Status.SUCCESS:
            self.retries += 1
            self._recovering = False
            main.stop(py_trees.common.Status.INVALID)
            recovery.stop(py_trees.common.Status.INVALID)
            self.status = py_trees.common.Status.RUNNING
            self.feedback_message = f"recovered ({self.retries}/{self.num_retries}): main restarts"
        elif recovery.status == py_trees.common.Status.FAILURE:
            self._finish(py_trees.common.Status.FAILURE, "recovery failed")
        else:
            self.status = py_trees.common.Status.RUNNING
        yield self

    def _finish(self, status: py_trees.common.Status, message: str) -> None:
        self.feedback_message = message
        if status == py_trees.common.Status.RUNNING:
            self.status = status
        else:
            self.stop(status)


def _ticked(child: Behaviour) -> list[Behaviour]:
    """Tick ``child`` to the end of its traversal; the nodes it yielded, in order."""
    return list(child.tick())


class ConcurrentNode(py_trees.composites.Parallel):
    """Tick all children at the same time, each on its own thread, and wait for them within the tick.

    For computations on the same inputs (AMOV3D and grasp generation on one frame): the loader refuses
    children that read or write a blackboard key another child writes, so the outcome is that of ticking
    them one after the other, only sooner (numpy and scipy release the GIL in their heavy loops). The
    first child runs on the ticking thread; the tree's visitors see the children's nodes in child order.

    SUCCESS when every child succeeded, FAILURE as soon as one failed (running ones are stopped), RUNNING
    otherwise; a child that succeeded is not ticked again until the node restarts (py_trees' Parallel
    with a synchronised SuccessOnAll, whose display and tools it shares).
    """

    def __init__(self, name: str, children: Sequence[Behaviour]) -> None:
        policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True)
        super().__init__(name=name, policy=policy, children=list(children))
        # A worker per child but the first, of this node alone: a Concurrent node inside another one
        # never waits for a thread that its parent's children hold (threads start on first use).
        self._pool = ThreadPoolExecutor(
            max_workers=max(1, len(self.children) - 1), thread_name_prefix=f"visograsp-{name}"
        )

    def tick(self) -> typing.Iterator[Behaviour]:
        """Tick the unfinished children concurrently, then decide as described above."""
        Status = py_trees.common.Status
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
        pending = [c for c in self.children if c.status != Status.SUCCESS]
        futures = [self._pool.submit(_ticked, c) for c in pending[1:]]
        try:
            traversals = [_ticked(pending[0])] if pending else []
        finally:  # even when the first child raised: no child may still run once the tick has ended
            wait(futures)
        traversals += [f.result() for f in futures]
        for nodes in traversals:
            yield from nodes
        failed = [c for c in self.children if c.status == Status.FAILURE]
        if failed:
            self.current_child = failed[0]
            self.stop(Status.FAILURE)
        elif all(c.status == Status.SUCCESS for c in self.children):
            self.current_child = self.children[-1]
            self.stop(Status.SUCCESS)
        else:
            self.current_child = next(c for c in self.children if c.status == Status.RUNNING)
            self.status = Status.RUNNING
        yield self


def _sequence(name: str, params: MemoryParams, children: Sequence[Behaviour]) -> Behaviour:
    return py_trees.composites.Sequence(name=name, memory=params.memory, children=list(children))


def _selector(name: str, params: MemoryParams, children: Sequence[Behaviour]) -> Behaviour:
    return py_trees.composites.Selector(name=name, memory=params.memory, children=list(children))


def _recovery(name: str, params: RecoveryParams, children: Sequence[Behaviour]) -> Behaviour:
    return RecoveryNode(name, children, params.num_retries)


def _parallel(name: str, params: ParallelParams, children: Sequence[Behaviour]) -> Behaviour:
    policies = py_trees.common.ParallelPolicy
    policy: py_trees.common.ParallelPolicy.Base
    if params.policy == "success_on_all":
        policy = policies.SuccessOnAll(synchronise=params.synchronise)
    elif params.policy == "success_on_one":
        policy = policies.SuccessOnOne()
    else:
        by_name = {c.name: c for c in children}
        missing = [n for n in params.selected if n not in by_name]
        if missing or not params.selected:
            raise ValueError(
                f"selected must name children of the parallel; unknown: {missing or '(none given)'}"
            )
        policy = policies.SuccessOnSelected(
            children=[by_name[n] for n in params.selected], synchronise=params.synchronise
        )
    return py_trees.composites.Parallel(name=name, policy=policy, children=list(children))


def _concurrent(name: str, params: NoParams, children: Sequence[Behaviour]) -> Behaviour:
    return ConcurrentNode(name=name, children=list(children))


def _inverter(name: str, params: NoParams, child: Behaviour) -> Behaviour:
    return py_trees.decorators.Inverter(name=name, child=child)


def _retry(name: str, params: RetryParams, child: Behaviour) -> Behaviour:
    return py_trees.decorators.Retry(name=name, child=child, num_failures=params.num_failures)


def _repeat(name: str, params: RepeatParams, child: Behaviour) -> Behaviour:
    return py_trees.decorators.Repeat(name=name, child=child, num_success=params.num_success)


def _timeout(name: str, params: TimeoutParams, child: Behaviour) -> Behaviour:
    return SimTimeout(name=name, child=child, duration_s=params.duration_s)


def _rate_limit(name: str, params: RateLimitParams, child: Behaviour) -> Behaviour:
    return RateLimit(name=name, child=child, period_s=params.period_s)


def _guard(name: str, params: GuardParams, child: Behaviour) -> Behaviour:
    return BlackboardGuard(name=name, child=child, key=params.key, value=params.value)


BuiltinEntry = tuple[str, Callable[..., Behaviour], type, str]

BUILTIN_COMPOSITES: tuple[BuiltinEntry, ...] = (
    ("Sequence", _sequence, MemoryParams, "Tick children in order until one does not succeed."),
    ("Selector", _selector, MemoryParams, "Tick children in order until one does not fail (fallback)."),
    ("Parallel", _parallel, ParallelParams, "Tick every child every tick; policy decides success."),
    ("RecoveryNode", _recovery, RecoveryParams, "Tick main; on its failure tick recovery, then retry main."),
    ("Concurrent", _concurrent, NoParams, "Tick every child at once on threads; SUCCESS when all succeeded."),
)
"""(name, build(name, params, children), Params, description) of the built-in composites."""

BUILTIN_DECORATORS: tuple[BuiltinEntry, ...] = (
    ("Inverter", _inverter, NoParams, "Swap SUCCESS and FAILURE of the child."),
    ("Retry", _retry, RetryParams, "Restart a failed child; FAILURE on its num_failures-th failure."),
    ("Repeat", _repeat, RepeatParams, "Restart a succeeded child until num_success successes."),
    ("Timeout", _timeout, TimeoutParams, "FAILURE if the child runs longer than duration_s of run time."),
    ("RateLimit", _rate_limit, RateLimitParams, "Start the child at most once per period_s of run time."),
    ("Guard", _guard, GuardParams, "Run the child only while blackboard key == value (checked every tick)."),
)
"""(name, build(name, params, child), Params, description) of the built-in decorators."""

CONCURRENT_TYPE = "Concurrent"
"""The composite whose children must not share written blackboard keys (the loader checks it)."""

GUARD_TYPE = "Guard"
"""The decorator whose ``key`` parameter is a blackboard read (the loader checks it like a port)."""
