"""The PyBullet world in real time on its own thread, and a short wall-clock trial end to end."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import cast

import pytest

from drivers.facade import device_view
from drivers.protocols import DeviceFaultError, FaultKind, World
from drivers.pybullet.realtime import RealtimeSimWorld
from drivers.pybullet.trial import SimTrial
from visograsp_bt.executive.clock import WallClock
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.schema import load_scene


@pytest.fixture
def realtime() -> Iterator[tuple[RealtimeSimWorld, WallClock]]:
    trial = SimTrial.create(load_scene("paper-8-ball-in-cup"), seed=0)
    clock = WallClock()
    world = RealtimeSimWorld(trial.world, clock.now_s)
    world.start()
    yield world, clock
    world.close()


def test_the_world_moves_by_itself_and_motions_are_polled(
    realtime: tuple[RealtimeSimWorld, WallClock],
) -> None:
    world, clock = realtime
    assert isinstance(cast(object, world), World)
    view = device_view(world)  # type: ignore[arg-type]
    assert view is not None
    sim0 = world.sim_time_s()
    T_start = view.arm.tcp_pose()
    T_goal = T_start.copy()
    T_goal[2, 3] += 0.05
    t0 = clock.now_s()
    state = view.arm.move_to_pose(T_goal, linear=True)
    assert state.active and clock.now_s() - t0 < 0.5  # the command returns at once, the motion goes on
    polls = 0
    while view.arm.motion_state().active and clock.now_s() - t0 < 60.0:
        polls += 1
        time.sleep(0.05)  # the test is the one waiting here, as the runner does between ticks
    assert view.arm.motion_state().reached, view.arm.motion_state().message
    assert polls >= 2 and abs(view.arm.tcp_pose()[2, 3] - T_goal[2, 3]) < 0.005
    stats = world.stats()
    assert stats.sim_s > 0.0 and world.sim_time_s() > sim0 and stats.frames >= 2
    assert 0.0 < stats.real_time_factor <= 1.2  # paced to the wall clock, never far ahead of it
    assert stats.physics_cpu_s > 0.0


def test_capture_returns_the_latest_frame_without_rendering(
    realtime: tuple[RealtimeSimWorld, WallClock],
) -> None:
    world, clock = realtime
    first = world.camera.capture()
    again = world.camera.capture()
    assert again.seq >= first.seq
    assert first.stamp_s <= clock.now_s()  # stamped on the run's wall clock when rendered
    deadline = clock.now_s() + 30.0
    while world.camera.capture().seq == first.seq and clock.now_s() < deadline:
        time.sleep(0.02)
    newer = world.camera.capture()
    assert newer.seq > first.seq and newer.stamp_s > first.stamp_s
    assert world.camera.last_segmentation().seq == newer.seq  # the detector explains the frame handed out


def test_a_fault_of_the_physics_thread_reaches_every_device_call() -> None:
    trial = SimTrial.create(load_scene("paper-8-ball-in-cup"), seed=0)
    world = RealtimeSimWorld(trial.world, WallClock().now_s)

    def explode() -> None:
        raise ValueError("physics exploded")

    world.add_substep_hook(explode)
    world.start()
    try:
        deadline = time.monotonic() + 10.0
        while world.stats().sim_s == 0.0 and time.monotonic() < deadline:
            try:
                world.arm.joint_state()
            except RuntimeError as exc:
                assert "physics exploded" in str(exc)
                break
            time.sleep(0.01)
        with pytest.raises(RuntimeError, match="simulator thread failed"):
            world.arm.joint_state()
        fault = world.camera.fault()
        assert fault is not None and fault.kind is FaultKind.STALLED
        with pytest.raises(DeviceFaultError):
            world.camera.capture()
    finally:
        world.close()


def test_short_wall_clock_trial_ticks_at_10_hz_and_reports_the_real_time_factor(tmp_path: Path) -> None:
    options = TrialOptions(max_sim_time_s=3.0, progress=False, record=False, clock="wall")
    result = run_trial(load_scene("paper-8-ball-in-cup"), options, tmp_path)
    data = json.loads((tmp_path / "result.json").read_text())
    assert data["clock"] == "wall" and not result.final_success and "max sim time" in result.abort_reason
    assert result.sim_time_s >= 3.0  # the budget is wall seconds, checked before each tick
    assert 2 <= result.ticks <= 31  # 10 Hz at most; fewer when ticks overran (a shared machine)
    rt = data["realtime"]
    assert {"real_time_factor", "lag_s", "dropped_s", "sim_s", "wall_s", "frames", "physics_cpu_s"} <= set(rt)
    assert 0.0 < rt["real_time_factor"] <= 1.2 and rt["frames"] >= 1
    ticks = [json.loads(line) for line in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    stamps = [t["t_s"] for t in ticks if "tick" in t]
    assert len(stamps) == result.ticks
    assert stamps == sorted(stamps)  # the schedule itself is checked on a fake clock (test_wall_clock.py)
