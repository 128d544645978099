"""Tick a tree against a :class:`drivers.protocols.World` at a fixed period on the run's clock.

The runner owns the clock. Per tick: tick the tree (measured), hand a :class:`TickInfo` to the
observers, then wait one period: on a :class:`SimClock` by ``world.step`` of exactly one period and
advancing the clock; on a :class:`WallClock` by waiting for the next tick's deadline while the world
moves by itself. A tick that ends after its deadline is an *overrun*: it is logged and counted, and the
next tick starts at once on a schedule restarted from then (missed periods are dropped, never made up
by ticking faster). Leaves never step the world and receive it only as a
:class:`drivers.facade.WorldView`. The run ends on root SUCCESS/FAILURE,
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
from threadpoolctl import threadpool_limits

from drivers.facade import device_view
from drivers.protocols import World
from visograsp_bt.executive.clock import Clock, SimClock, WallClock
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

BLAS_THREADS = 1
"""BLAS threads while the tree runs. A tick's matrices are small (thousands of points, tens of grasps):
a second OpenBLAS thread gains nothing on them and spins between calls on the core that physics, the
camera or the VLM worker needs (``python -m benchmarks.loop``: grasp generation 78 against 120 ms CPU and
AMOV3D 44 against 87 ms per frame on paper-3 with two threads; docs/performance.md)."""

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
        clock: "sim" or "wall".
        overrun_ms: on the wall clock, by how much each late tick missed its deadline (ms).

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
    clock: str = "sim"
    overrun_ms: list[float] = field(default_factory=list)

    @property
    def median_tick_ms(self) -> float:
        """Median wall time of a tree tick (ms), 0 without ticks."""
        return float(np.median(self.tick_wall_ms)) if self.tick_wall_ms else 0.0

    @property
    def overruns(self) -> int:
        """Ticks that ended after their deadline on the wall clock."""
        return len(self.overrun_ms)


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
    privileged_services: Mapping[str, Any] | None = None,
    before_tick: Callable[[], object] | None = None,
) -> RunOutcome:
    """Run a tree until it finishes, the stop condition holds, or time runs out.

    Args:
        tree: a loaded tree (its initial blackboard is written first) or a bare py_trees root.
        world: the robot and its clock; on a sim clock stepped by exactly ``period_s`` after every tick.
        period_s: tick period (s of run time).
        clock: the run's clock; a :class:`SimClock` starting at ``world.now_s()`` when omitted, or a
            :class:`WallClock` for a world that moves by itself.
        stop_when: checked after every step; a truthy return ends the run (its text is the detail).
        observers: receive every tick, closed at the end in order.
        max_sim_time_s: run-time limit (s).
        initial_blackboard: extra keys written before the first tick (after the tree's own).
        services: extra ``setup`` kwargs for the leaves (``world`` as a
            :class:`drivers.facade.WorldView` and ``clock`` are always passed).
        privileged_services: simulation ground truth given only to the nodes that declare its name in
            their ``PRIVILEGED`` class attribute (Breyer's baseline); every other node never sees it.
        before_tick: called before every tick (on the robot: the safety layer's device poll, so a
            fault stops the arm first and the leaves see it in the same tick).

    Returns:
        The outcome; exceptions and Ctrl-C are reported in it, not raised.

    """
    root = tree.root if isinstance(tree, LoadedTree) else tree
    clock = clock or SimClock(world.now_s())
    outcome = RunOutcome(reason=EndReason.EXCEPTION, clock="wall" if isinstance(clock, WallClock) else "sim")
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
        common = {**(services or {}), "world": device_view(world), "clock": clock}
        _setup_nodes(root, common, privileged_services)
        types = tree.node_types if isinstance(tree, LoadedTree) else {}
        with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
            _loop(
                bt, types, world, clock, period_s, stop_when, observers, max_sim_time_s, outcome, before_tick
            )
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
    before_tick: Callable[[], object] | None = None,
) -> None:
    nodes = tuple(index_nodes(bt.root, types))
    previous = {n.path: Status.INVALID for n in nodes}
    start_s = clock.now_s()
    deadline_s = start_s
    while True:
        if outcome.sim_time_s >= max_sim_time_s - 1e-9:
            outcome.reason, outcome.detail = EndReason.MAX_SIM_TIME, f"{max_sim_time_s:g} s"
            return
        if before_tick is not None:
            before_tick()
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
        if isinstance(clock, WallClock):
            deadline_s = _wait_for_next_tick(clock, deadline_s + period_s, outcome)
        else:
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


def _setup_nodes(root: Behaviour, kwargs: Mapping[str, Any], privileged: Mapping[str, Any] | None) -> None:
    """Call ``setup`` of every node with ``kwargs`` and the privileged services the node declares."""
    for node in root.iterate():
        declared: frozenset[str] = getattr(node, "PRIVILEGED", frozenset())
        node.setup(**kwargs, **{k: v for k, v in (privileged or {}).items() if k in declared})


def _wait_for_next_tick(clock: WallClock, deadline_s: float, outcome: RunOutcome) -> float:
    """Sleep until ``deadline_s``; past it, count the overrun and restart the schedule from now.

    Returns:
        The deadline the next tick started on (``deadline_s``, or now after an overrun).

    """
    late_s = clock.now_s() - deadline_s
    if late_s <= 0.0:
        clock.sleep_until(deadline_s)
        return deadline_s
    outcome.overrun_ms.append(late_s * 1e3)
    LOG.info("tick %d overran its deadline by %.1f ms", outcome.ticks, late_s * 1e3)
    return deadline_s + late_s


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
    # In key order: children of a Concurrent node write from two threads in an order that varies.
    written = dict(sorted(written.items()))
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
