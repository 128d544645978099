"""Tick a tree against a :class:`drivers.protocols.World` at a fixed period on the run's clock.

Per tick: tick the tree (measured), hand a :class:`TickInfo` to the observers, then ``world.step`` exactly
one period and advance the clock; leaves never step the world. The run ends on root SUCCESS/FAILURE,
on the caller's stop condition (e.g. the referee's ``trial_over``: the runner knows no referee), at
``max_sim_time_s``, on Ctrl-C or on an exception. However it ends: the arm is stopped, the tree shut
down, observers closed, and the blackboard singleton cleared (after a final snapshot).
"""

from __future__ import annotations

import enum
import logging
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import py_trees
from py_trees.behaviour import Behaviour
from py_trees.blackboard import ActivityType, Blackboard
from py_trees.common import Status

from drivers.protocols import World
from visograsp_bt.executive.clock import Clock, SimClock
from visograsp_bt.executive.loader import LoadedTree
from visograsp_bt.executive.observers import NodeRecord, Observer, StatusChange, TickInfo, index_nodes

LOG = logging.getLogger(__name__)

DEFAULT_PERIOD_S = 0.1
"""10 Hz."""

DEFAULT_MAX_SIM_TIME_S = 600.0
"""Upper bound of a run's sim time when the caller gives none (s)."""

SIM_TIME_DECIMALS = 9
"""Reported sim time is rounded to 1 ns (sums of 0.1 s periods are not exact in floating point)."""

ACTIVITY_STREAM_SIZE = 100_000
"""Blackboard activity items kept per tick (the stream is cleared after every tick)."""

WRITE_ACTIVITIES = (ActivityType.WRITE.value, ActivityType.INITIALISED.value)
"""Activity items store the type's value (a string), not the enum."""


class EndReason(enum.Enum):
    """Why a run ended."""

    SUCCESS = "root succeeded"
    FAILURE = "root failed"
    STOP_CONDITION = "stop condition"
    MAX_SIM_TIME = "max sim time reached"
    INTERRUPTED = "interrupted (Ctrl-C or SIGTERM)"
    EXCEPTION = "exception"


@dataclass
class RunOutcome:
    """The result of :func:`run_tree`.

    Attributes:
        reason: why the run ended.
        detail: the stop condition's message, or the exception's one-line summary.
        root_status: status of the root at the end.
        ticks: ticks executed.
        sim_time_s: run time elapsed (s) = ticks * period on the sim clock.
        wall_time_s: wall time of the whole loop (s).
        tick_wall_ms: wall time of each tree tick (ms).
        observer_wall_ms: wall time spent in observers per tick (ms).
        traceback: formatted traceback when ``reason`` is EXCEPTION.
        blackboard: the blackboard's final contents (key without '/').
    """

    reason: EndReason
    detail: str = ""
    root_status: Status = Status.INVALID
    ticks: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    tick_wall_ms: list[float] = field(default_factory=list)
    observer_wall_ms: list[float] = field(default_factory=list)
    traceback: str = ""
    blackboard: dict[str, Any] = field(default_factory=dict)

    @property
    def median_tick_ms(self) -> float:
        """Median wall time of a tree tick (ms), 0 without ticks."""
        return float(np.median(self.tick_wall_ms)) if self.tick_wall_ms else 0.0


StopCondition = Callable[[], "str | bool | None"]
"""Returns a truthy value (a message, or True) when the run should end."""


def run_tree(
    tree: LoadedTree | Behaviour,
    world: World,
    *,
    period_s: float = DEFAULT_PERIOD_S,
    clock: Clock | None = None,
    stop_when: StopCondition | None = None,
    observers: Sequence[Observer] = (),
    max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S,
    initial_blackboard: Mapping[str, Any] | None = None,
    services: Mapping[str, Any] | None = None,
) -> RunOutcome:
    """Run a tree until it finishes, the stop condition holds, or time runs out.

    Args:
        tree: a loaded tree (its initial blackboard is written first) or a bare py_trees root.
        world: the robot and its clock; stepped by exactly ``period_s`` after every tick.
        period_s: tick period (s of run time).
        clock: the run's clock; a :class:`SimClock` starting at ``world.now_s()`` when omitted.
        stop_when: checked after every step; a truthy return ends the run (its text is the detail).
        observers: receive every tick, closed at the end in order.
        max_sim_time_s: run-time limit (s).
        initial_blackboard: extra keys written before the first tick (after the tree's own).
        services: extra ``setup`` kwargs for the leaves (``world`` and ``clock`` are always passed).

    Returns:
        The outcome; exceptions and Ctrl-C are reported in it, not raised.
    """
    root = tree.root if isinstance(tree, LoadedTree) else tree
    clock = clock or SimClock(world.now_s())
    outcome = RunOutcome(reason=EndReason.EXCEPTION)
    bt = py_trees.trees.BehaviourTree(root)
    wall_start = time.perf_counter()
    try:
        Blackboard.storage.clear()
        Blackboard.enable_activity_stream(ACTIVITY_STREAM_SIZE)
        seed = {
            **(tree.initial_blackboard if isinstance(tree, LoadedTree) else {}),
            **(initial_blackboard or {}),
        }
        for key, value in seed.items():
            Blackboard.set(_absolute(key), value)
        bt.setup(world=world, clock=clock, **(services or {}))
        types = tree.node_types if isinstance(tree, LoadedTree) else {}
        _loop(bt, types, world, clock, period_s, stop_when, observers, max_sim_time_s, outcome)
    except KeyboardInterrupt as exc:  # also SIGTERM, see visograsp_bt.cli.interrupt
        outcome.reason, outcome.detail = EndReason.INTERRUPTED, str(exc) or "KeyboardInterrupt"
    except Exception as exc:  # noqa: BLE001 - any failure must end the run cleanly and be reported
        outcome.reason, outcome.detail = EndReason.EXCEPTION, f"{type(exc).__name__}: {exc}"
        outcome.traceback = traceback.format_exc()
    finally:
        outcome.wall_time_s = time.perf_counter() - wall_start
        outcome.root_status = root.status
        _cleanup(bt, world, observers, outcome)
    return outcome


def _loop(
    bt: py_trees.trees.BehaviourTree,
    types: Mapping[str, str],
    world: World,
    clock: Clock,
    period_s: float,
    stop_when: StopCondition | None,
    observers: Sequence[Observer],
    max_sim_time_s: float,
    outcome: RunOutcome,
) -> None:
    nodes = tuple(index_nodes(bt.root, types))
    previous = {n.path: Status.INVALID for n in nodes}
    start_s = clock.now_s()
    while True:
        if outcome.sim_time_s >= max_sim_time_s - 1e-9:
            outcome.reason, outcome.detail = EndReason.MAX_SIM_TIME, f"{max_sim_time_s:g} s"
            return
        t0 = time.perf_counter()
        bt.tick()
        wall_ms = (time.perf_counter() - t0) * 1e3
        info = _tick_info(bt, nodes, previous, outcome.ticks + 1, clock.now_s(), wall_ms)
        previous = dict(info.statuses)
        t1 = time.perf_counter()
        for observer in observers:
            observer.on_tick(info)
        outcome.observer_wall_ms.append((time.perf_counter() - t1) * 1e3)
        outcome.tick_wall_ms.append(wall_ms)
        outcome.ticks += 1
        world.step(period_s)
        clock.advance(period_s)
        outcome.sim_time_s = round(clock.now_s() - start_s, SIM_TIME_DECIMALS)
        if bt.root.status == Status.SUCCESS:
            outcome.reason = EndReason.SUCCESS
            return
        if bt.root.status == Status.FAILURE:
            tip = bt.root.tip()
            message = tip.feedback_message if tip is not None else bt.root.feedback_message
            outcome.reason, outcome.detail = (
                EndReason.FAILURE,
                f"{info.tip}: {message}" if info.tip else message,
            )
            return
        stop = stop_when() if stop_when is not None else None
        if stop:
            outcome.reason = EndReason.STOP_CONDITION
            outcome.detail = stop if isinstance(stop, str) else EndReason.STOP_CONDITION.value
            return


def _tick_info(
    bt: py_trees.trees.BehaviourTree,
    nodes: tuple[NodeRecord, ...],
    previous: Mapping[str, Status],
    tick: int,
    now_s: float,
    wall_ms: float,
) -> TickInfo:
    statuses = {n.path: n.node.status for n in nodes}
    changes = tuple(
        StatusChange(n.path, previous[n.path], n.node.status, n.node.feedback_message)
        for n in nodes
        if n.node.status != previous[n.path]
    )
    tip_node = bt.root.tip()
    tip = next((n.path for n in nodes if n.node is tip_node), "")
    stream = Blackboard.activity_stream
    written: dict[str, Any] = {}
    if stream is not None:
        for item in stream.data:
            if item.activity_type in WRITE_ACTIVITIES:
                written[item.key.lstrip("/")] = item.current_value
        stream.clear()
    blackboard = MappingProxyType({k.lstrip("/"): v for k, v in Blackboard.storage.items()})
    return TickInfo(tick, now_s, wall_ms, bt.root.status, tip, nodes, statuses, changes, written, blackboard)


def _cleanup(
    bt: py_trees.trees.BehaviourTree, world: World, observers: Sequence[Observer], outcome: RunOutcome
) -> None:
    """Leave everything safe and closed; each step runs even if an earlier one fails."""
    abnormal = outcome.reason in (EndReason.EXCEPTION, EndReason.INTERRUPTED)
    steps: list[tuple[str, Callable[[], None]]] = [("arm.stop", world.arm.stop)]
    if abnormal:
        steps.append(("world.close", world.close))
    steps.append(("tree.shutdown", bt.shutdown))
    steps.extend((f"close {type(o).__name__}", o.close) for o in observers)
    for what, step in steps:
        try:
            step()
        except Exception:  # noqa: BLE001 - keep cleaning up; the failure is logged
            LOG.exception("cleanup step %s failed", what)
    outcome.blackboard = {k.lstrip("/"): v for k, v in Blackboard.storage.items()}
    Blackboard.clear()


def _absolute(key: str) -> str:
    return key if key.startswith("/") else "/" + key
