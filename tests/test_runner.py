"""The runner against a fake World: one world step per tick, clean ends on exceptions and stop conditions."""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
import pytest
from mcap.reader import make_reader
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from behaviours.generic import StatusQueue
from drivers.fake import FakeWorld
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.observers import TickInfo, TickLogger, TransitionCounter
from visograsp_bt.executive.progress import ProgressPrinter
from visograsp_bt.executive.recorder import McapRecorder
from visograsp_bt.executive.registry import default_registry
from visograsp_bt.executive.runner import EndReason, run_tree


class CountUp(Leaf):
    """Writes the tick count; raises on tick ``explode_at`` (0: never). RUNNING forever otherwise."""

    WRITES = {"count": Port(int, "ticks so far")}
    MOVES_ARM = True

    @dataclass(frozen=True)
    class Params:
        """Parameters of CountUp."""

        explode_at: int = 0
        """Tick on which update raises (0: never)."""

    def initialise(self) -> None:
        self.n = 0

    def update(self) -> Status:
        self.n += 1
        if self.n == self.params.explode_at:
            raise RuntimeError("driver exploded")
        self.write("count", self.n)
        return self.running("counting")


TREE = """\
# Count until the flag is set (a reactive fallback: the flag is checked first on every tick).
parameters:
  explode_at: 0
root:
  Selector:
    name: Root
    memory: false
    children:
      - CheckBlackboardFlag: {name: Done, key: done}
      - CountUp: {name: Count, explode_at: "${explode_at}"}
"""


@pytest.fixture(autouse=True)
def fresh_blackboard() -> Iterator[None]:
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def load(tmp_path: Path, **overrides: str) -> Any:
    registry = default_registry()
    registry.register_leaf("CountUp", CountUp)
    path = tmp_path / "count.yaml"
    path.write_text(TREE, encoding="utf-8")
    return load_tree(path, overrides=overrides, registry=registry, provided_keys={"done"})


class Collect:
    """Keeps every TickInfo."""

    def __init__(self) -> None:
        self.infos: list[TickInfo] = []

    def on_tick(self, info: TickInfo) -> None:
        self.infos.append(info)

    def close(self) -> None:
        pass


def test_each_tick_steps_the_world_exactly_one_period(tmp_path: Path) -> None:
    world = FakeWorld(start_s=3.0)
    collect = Collect()
    outcome = run_tree(
        load(tmp_path),
        world,
        period_s=0.1,
        max_sim_time_s=1.0,
        initial_blackboard={"done": False},
        observers=[collect],
    )
    assert [round(i.sim_time_s, 9) for i in collect.infos] == [round(3.0 + 0.1 * k, 9) for k in range(10)]
    assert [i.written for i in collect.infos[:2]] == [{"count": 1}, {"count": 2}]
    assert collect.infos[0].tip == "Root/Count" and collect.infos[0].blackboard["done"] is False
    assert outcome.reason is EndReason.MAX_SIM_TIME
    assert outcome.ticks == 10 and world.steps == [0.1] * 10
    assert outcome.sim_time_s == pytest.approx(1.0)
    assert outcome.blackboard["count"] == 10
    assert world.arm.stops == 1 and not world.closed  # a normal end stops the arm and leaves the world open
    assert len(outcome.tick_wall_ms) == 10
    assert py_trees.blackboard.Blackboard.storage == {}  # singleton cleared after the run


def test_stop_condition_ends_run_with_its_message(tmp_path: Path) -> None:
    world = FakeWorld()
    outcome = run_tree(
        load(tmp_path),
        world,
        initial_blackboard={"done": False},
        stop_when=lambda: "trial aborted" if world.now_s() >= 0.5 - 1e-9 else None,
    )
    assert outcome.reason is EndReason.STOP_CONDITION and outcome.detail == "trial aborted"
    assert outcome.ticks == 5


def test_root_success_ends_run(tmp_path: Path) -> None:
    outcome = run_tree(load(tmp_path), FakeWorld(), initial_blackboard={"done": True})
    # Expect: the flag check succeeds on tick 1, so the selector succeeds at once
    assert (
        outcome.reason is EndReason.SUCCESS and outcome.ticks == 1 and outcome.root_status == Status.SUCCESS
    )


def test_exception_mid_run_stops_arm_and_leaves_logs_readable(tmp_path: Path) -> None:
    world = FakeWorld()
    counter = TransitionCounter()
    logger, recorder = TickLogger(tmp_path / "run"), McapRecorder(tmp_path / "run")
    outcome = run_tree(
        load(tmp_path, explode_at="4"),
        world,
        initial_blackboard={"done": False},
        observers=[logger, recorder, counter],
    )
    assert outcome.reason is EndReason.EXCEPTION and "driver exploded" in outcome.detail
    assert "RuntimeError" in outcome.traceback
    assert outcome.ticks == 3
    assert world.arm.stops >= 1 and world.closed
    assert counter.closed and counter.ticks == 3
    lines = (tmp_path / "run" / "ticks.jsonl").read_text().splitlines()
    header = json.loads(lines[0])["header"]
    assert [n["type"] for n in header["nodes"]] == ["Selector", "CheckBlackboardFlag", "CountUp"]
    assert [json.loads(x)["tick"] for x in lines[1:]] == [1, 2, 3]
    with (tmp_path / "run" / "run.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert counts["/tree/state"] == 3


def test_pre_empted_motion_leaf_stops_the_arm(tmp_path: Path) -> None:
    world = FakeWorld()
    # Expect: ticks 1-2 Count runs; the flag is set after tick 2 -> tick 3: Done succeeds, pre-empts Count
    flips = iter([None, "set"])

    def flip_flag() -> None:
        if next(flips, None):
            py_trees.blackboard.Blackboard.set("/done", True)

    counter = TransitionCounter()
    outcome = run_tree(
        load(tmp_path),
        world,
        initial_blackboard={"done": False},
        observers=[counter],
        stop_when=lambda: flip_flag(),
    )  # type: ignore[func-returns-value]
    assert outcome.reason is EndReason.SUCCESS and outcome.ticks == 3
    assert counter.count("Root/Count", Status.INVALID) == 1
    assert world.arm.stops == 2  # once by the pre-empted leaf, once by the runner at the end


def test_keyboard_interrupt_is_a_clean_end(tmp_path: Path) -> None:
    world = FakeWorld()

    def interrupt() -> None:
        raise KeyboardInterrupt

    outcome = run_tree(load(tmp_path), world, initial_blackboard={"done": False}, stop_when=interrupt)
    assert outcome.reason is EndReason.INTERRUPTED and outcome.ticks == 1
    assert world.arm.stops >= 1 and world.closed


def test_bare_root_and_failure_reason() -> None:
    root = StatusQueue("Fails", StatusQueue.Params(queue=("RUNNING",), eventually="FAILURE"))
    outcome = run_tree(root, FakeWorld(), initial_blackboard={"error_code": ErrorCode.NONE, "error_msg": ""})
    assert (
        outcome.reason is EndReason.FAILURE
        and outcome.ticks == 2
        and outcome.detail == "Fails: scripted failure"
    )


def test_progress_printer_prints_only_changes(tmp_path: Path) -> None:
    stream = io.StringIO()
    world = FakeWorld()
    run_tree(
        load(tmp_path),
        world,
        max_sim_time_s=0.5,
        initial_blackboard={"done": False},
        observers=[ProgressPrinter(keys=("done",), stream=stream)],
    )
    lines = stream.getvalue().splitlines()
    # Expect: one line at tick 1 (branch Root, done=False); nothing changes afterwards
    assert len(lines) == 1 and "tick     1" in lines[0] and "RUNNING" in lines[0] and "done=False" in lines[0]
