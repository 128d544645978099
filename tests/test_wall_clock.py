"""The runner and decorators on a wall clock driven by a fake time source, and leaves that never block.

Nothing here sleeps: ``FakeTime.sleep`` advances the fake clock, and ``time.sleep`` raises.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard
from py_trees.common import Status

from behaviours.base import Leaf
from behaviours.breyer import MoveToViewPose
from behaviours.generic import WaitSimTime
from behaviours.grasping import ExecuteGrasp, ReleaseObject
from behaviours.planning import MoveAlongField, MoveToView
from drivers.fake import FakeArm, FakeGripper, FakeWorld
from drivers.protocols import MotionState
from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import GraspPose, OrientedBox, SceneObject
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.executive.clock import Clock, SimClock, WallClock
from visograsp_bt.executive.runner import EndReason, run_tree
from visograsp_bt.executive.sim_decorators import RateLimit, SimTimeout
from visograsp_bt.grasping.fusion import GraspBuffer


class FakeTime:
    """A monotonic time source whose ``sleep`` advances it (records every sleep)."""

    def __init__(self, t_s: float = 100.0) -> None:
        self.t_s = t_s
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.t_s

    def sleep(self, dt_s: float) -> None:
        self.sleeps.append(dt_s)
        self.t_s += dt_s


@pytest.fixture(autouse=True)
def no_real_sleep(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    def refuse(dt_s: float) -> None:
        raise AssertionError(f"something called time.sleep({dt_s})")

    monkeypatch.setattr(time, "sleep", refuse)
    Blackboard.clear()
    yield
    Blackboard.clear()


class Costly(Leaf):
    """Each tick costs the next of ``costs_s`` seconds of (fake) wall time; RUNNING forever."""

    def __init__(self, name: str, fake: FakeTime, costs_s: list[float]) -> None:
        super().__init__(name)
        self.fake, self.costs_s = fake, list(costs_s)
        self.started_at: list[float] = []

    def update(self) -> Status:
        assert self.clock is not None
        self.started_at.append(round(self.clock.now_s(), 6))
        self.fake.t_s += self.costs_s.pop(0) if self.costs_s else 0.0
        return self.running("working")


def test_wall_clock_ticks_on_a_10_hz_schedule_and_counts_overruns_without_catching_up() -> None:
    fake = FakeTime()
    clock = WallClock(time_source=fake, sleep=fake.sleep)
    leaf = Costly("work", fake, [0.01, 0.25, 0.01, 0.01, 0.33, 0.02])
    world = FakeWorld()
    outcome = run_tree(leaf, world, clock=clock, max_sim_time_s=0.95)  # type: ignore[arg-type]
    # tick 2 ends at 0.35, 0.15 s after its deadline (0.2): the next tick starts at once, and the
    # schedule restarts from there (0.45, ...), it does not tick twice to make up the lost period.
    # Tick 5 (0.55 + 0.33 s) misses 0.65 by 0.23 s: tick 6 starts at 0.88 and ends the 0.95 s budget.
    assert leaf.started_at == [0.0, 0.1, 0.35, 0.45, 0.55, 0.88]
    assert outcome.clock == "wall" and outcome.overruns == 2 and outcome.ticks == 6
    assert outcome.overrun_ms == pytest.approx([150.0, 230.0])
    assert outcome.reason is EndReason.MAX_SIM_TIME and outcome.sim_time_s == pytest.approx(0.98)
    assert world.steps == []  # the world moves by itself: the runner never steps it
    assert all(dt <= 0.1 + 1e-9 for dt in fake.sleeps)


def test_sim_clock_still_steps_the_world_one_period_per_tick() -> None:
    fake = FakeTime()
    leaf = Costly("work", fake, [0.5, 0.5, 0.5])
    world = FakeWorld()
    outcome = run_tree(leaf, world, clock=SimClock(), max_sim_time_s=0.3)  # type: ignore[arg-type]
    assert world.steps == [0.1, 0.1, 0.1] and outcome.overruns == 0 and outcome.clock == "sim"
    assert leaf.started_at == [0.0, 0.1, 0.2]  # tick cost does not move sim time


class Running(Leaf):
    def update(self) -> Status:
        return self.running("busy")


def _clocks() -> list[tuple[str, Callable[[], tuple[Clock, Callable[[float], None]]]]]:
    def sim() -> tuple[Clock, Callable[[float], None]]:
        clock = SimClock()
        return clock, clock.advance

    def wall() -> tuple[Clock, Callable[[float], None]]:
        fake = FakeTime()

        def advance(dt_s: float) -> None:
            fake.t_s += dt_s

        return WallClock(time_source=fake, sleep=fake.sleep), advance

    return [("sim", sim), ("wall", wall)]


@pytest.mark.parametrize(("name", "make"), _clocks())
def test_timeout_fails_after_its_budget_on_either_clock(name: str, make: Callable[..., Any]) -> None:
    clock, advance = make()
    timeout = SimTimeout("budget", Running("busy"), duration_s=0.3)
    for node in timeout.iterate():
        node.setup(clock=clock, world=FakeWorld())
    statuses = []
    for _ in range(5):
        timeout.tick_once()
        statuses.append(timeout.status)
        advance(0.1)
    assert statuses == [Status.RUNNING] * 3 + [Status.FAILURE, Status.RUNNING], name


class Counter(Leaf):
    def initialise(self) -> None:
        self.count = getattr(self, "count", 0) + 1

    def update(self) -> Status:
        return self.succeed("done")


@pytest.mark.parametrize(("name", "make"), _clocks())
def test_rate_limit_ticks_its_child_once_per_period_on_either_clock(
    name: str, make: Callable[..., Any]
) -> None:
    clock, advance = make()
    child = Counter("child")
    limit = RateLimit("limit", child, period_s=0.25)
    for node in limit.iterate():
        node.setup(clock=clock, world=FakeWorld())
    for _ in range(10):  # 1 s at 10 Hz: started at 0, 0.3, 0.6, 0.9
        limit.tick_once()
        advance(0.1)
    assert child.count == 4, name


# --- leaves never block: motions take (fake) wall time, and each tick returns at once -------------


class SlowArm(FakeArm):
    """An arm whose motions last ``duration_s`` of the fake clock; state is only ever polled."""

    def __init__(self, fake: FakeTime, duration_s: float = 1.0) -> None:
        super().__init__()
        self.fake, self.duration_s = fake, duration_s
        self.until_s = -1.0
        self.T_tcp_camera = make_transform(t=[0.0, 0.0, 0.0])

    def move_to_joints(self, q_target: Any) -> MotionState:
        super().move_to_joints(q_target)
        return self._start()

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        super().move_to_pose(T_world_tcp, linear=linear)
        return self._start()

    def _start(self) -> MotionState:
        self.until_s = self.fake.t_s + self.duration_s
        return self.motion_state()

    def motion_state(self) -> MotionState:
        active = self.fake.t_s < self.until_s
        return MotionState(active=active, reached=not active)


class SlowGripper(FakeGripper):
    """A gripper moving for ``duration_s`` of the fake clock after every command."""

    def __init__(self, fake: FakeTime, duration_s: float = 0.45) -> None:
        super().__init__(holds=True)
        self.fake, self.duration_s, self.until_s = fake, duration_s, -1.0

    def open(self, width_m: float | None = None) -> None:
        super().open(width_m)
        self.until_s = self.fake.t_s + self.duration_s

    def close(self, force_n: float) -> None:
        super().close(force_n)
        self.until_s = self.fake.t_s + self.duration_s

    def is_moving(self) -> bool:
        return self.fake.t_s < self.until_s


@dataclass
class Slow:
    fake: FakeTime
    world: FakeWorld
    clock: WallClock


@pytest.fixture
def slow() -> Slow:
    fake = FakeTime()
    world = FakeWorld()
    world.arm = SlowArm(fake)
    world.gripper = SlowGripper(fake)
    return Slow(fake, world, WallClock(time_source=fake, sleep=fake.sleep))


def _run_on_wall_clock(leaf: Leaf, slow: Slow, **services: Any) -> list[tuple[float, Status]]:
    """Tick at 10 Hz of the fake clock (the test moves time, the leaf only polls)."""
    for node in leaf.iterate():
        node.setup(world=slow.world, clock=slow.clock, **services)
    ticks = []
    for _ in range(200):
        before = slow.fake.t_s
        leaf.tick_once()
        assert slow.fake.t_s == before  # the tick itself took no (fake) time: it waited for nothing
        ticks.append((round(slow.clock.now_s(), 6), leaf.status))
        if leaf.status != Status.RUNNING:
            break
        slow.fake.t_s += 0.1
    return ticks


def _bb(**values: Any) -> None:
    for key, value in values.items():
        Blackboard.set("/" + key, value)


def test_execute_grasp_starts_each_phase_and_polls_it(slow: Slow) -> None:
    _bb(grasp_pose=GraspPose(make_transform(t=[0.0, 0.0, 0.1]), 0.04, 0.8, 50.0, object_id=1), target_id=1)
    ticks = _run_on_wall_clock(ExecuteGrasp("Execute"), slow)
    # hover/pre-grasp, approach and lift motions (1 s each) and the close (0.5 s) pass while it polls
    assert ticks[-1][1] == Status.SUCCESS and ticks[-1][0] >= 3.0
    assert sum(1 for _, s in ticks if s == Status.RUNNING) >= 30
    assert slow.world.arm.commands.count("move_to_pose") >= 3


def test_move_to_view_polls_the_motion(slow: Slow) -> None:
    slow.world.arm._tcp = make_transform(t=[0.0, 0.0, 0.5])
    _bb(view_center=np.zeros(3), at_stagnation=True)
    ticks = _run_on_wall_clock(MoveToView("Return"), slow)
    assert ticks[-1][1] == Status.SUCCESS and ticks[-1][0] >= 1.0 and len(ticks) >= 10


def test_release_waits_for_the_gripper_by_polling(slow: Slow) -> None:
    class Amov3D:
        def remove(self, object_id: int) -> bool:
            return True

    _bb(grasp_pose=None, grasp_outcome=None)
    ticks = _run_on_wall_clock(ReleaseObject("Release"), slow, grasp_buffer=GraspBuffer(4), amov3d=Amov3D())
    assert ticks[-1] == (0.5, Status.SUCCESS) and len(ticks) == 6


def test_wait_leaf_reads_the_wall_clock(slow: Slow) -> None:
    ticks = _run_on_wall_clock(WaitSimTime("Settle", WaitSimTime.Params(duration_s=0.5)), slow)
    assert [s for _, s in ticks] == [Status.RUNNING] * 5 + [Status.SUCCESS]


def test_move_to_view_pose_commands_velocity_each_tick(slow: Slow) -> None:
    _bb(nbv_pose=view_on_sphere((0.0, 0.0, 0.0), 0.4, 45.0, 90.0))
    ticks = _run_on_wall_clock(MoveToViewPose("MoveToNbv"), slow)
    # The fake TCP never moves: the leaf keeps commanding one twist per tick, then reports the stall.
    assert ticks[-1][1] == Status.SUCCESS and len(ticks) == 11
    assert slow.world.arm.commands.count("command_velocity") == 10


def test_move_along_field_commands_one_twist_per_tick(slow: Slow) -> None:
    def obj(object_id: int, center: list[float], extent: list[float]) -> SceneObject:
        box = OrientedBox(np.array(center), np.eye(3), np.array(extent))
        return SceneObject(object_id, f"o{object_id}", "red", "plain", "", box, np.zeros((0, 3)))

    target = obj(1, [0.0, 0.0, 0.04], [0.06, 0.06, 0.08])
    occluder = obj(2, [-0.08, 0.0, 0.1], [0.04, 0.2, 0.2])
    slow.world.arm._tcp = view_on_sphere((0.0, 0.0, 0.04), 0.3, 45.0, 180.0)
    _bb(objects=[target, occluder], current_target_id=1, camera_path=None, at_stagnation=False)
    leaf = MoveAlongField("Field")
    leaf.setup(world=slow.world, clock=slow.clock)
    for _ in range(5):
        before = slow.fake.t_s
        leaf.tick_once()
        assert slow.fake.t_s == before and leaf.status == Status.RUNNING
        slow.fake.t_s += 0.1
    assert slow.world.arm.commands.count("command_velocity") == 5


def test_a_slowed_wall_clock_runs_at_its_rate_and_sleeps_in_wall_seconds() -> None:
    fake = FakeTime()
    clock = WallClock(time_source=fake, sleep=fake.sleep, rate=0.25)
    fake.t_s += 2.0
    assert clock.now_s() == pytest.approx(0.5)
    clock.sleep_until(0.6)  # 0.1 s of run time = 0.4 s of wall time
    assert fake.sleeps == [pytest.approx(0.4)] and clock.now_s() == pytest.approx(0.6)
    for bad in (0.0, -1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="rate"):
            WallClock(rate=bad)
