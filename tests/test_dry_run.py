"""``--dry-run`` sends nothing that moves; ``--cell`` is refused until the hardware drivers land."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.dry_run import NOT_SENT, DryRunWorld
from drivers.fake import FakeWorld
from drivers.protocols import World
from visograsp_bt.cli import main
from visograsp_bt.core.transforms import make_transform


def test_dry_run_prints_every_motion_command_and_sends_none() -> None:
    fake = FakeWorld()
    lines: list[str] = []
    world = DryRunWorld(fake, lines.append)  # type: ignore[arg-type]
    assert isinstance(world, World)
    T = make_transform(t=[0.1, 0.2, 0.3])
    assert world.arm.move_to_pose(T, linear=True) == NOT_SENT
    assert world.arm.move_to_joints(np.zeros(6)) == NOT_SENT
    assert world.arm.command_velocity(np.array([0.0, 0.0, 0.01]), np.zeros(3)) == NOT_SENT
    world.gripper.open(0.05)
    world.gripper.close(60.0)
    assert fake.arm.commands == []  # nothing reached the arm
    np.testing.assert_allclose(fake.arm.tcp_pose(), np.eye(4))
    assert fake.gripper.width_m() == fake.gripper.max_width_m  # nor the gripper
    assert world.arm.motion_state() == NOT_SENT
    assert [line.split()[1] for line in lines] == [
        "move_to_pose", "move_to_joints", "command_velocity", "gripper", "gripper"
    ]
    assert lines[0] == "dry-run: move_to_pose p=[0.1, 0.2, 0.3] R=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], " \
        "[0.0, 0.0, 1.0]] linear=True"
    # State is read from the real devices; stop (which only makes things safer) is passed through.
    assert world.arm.joint_state().positions.shape == (6,) and world.camera.capture().seq == 1
    world.arm.stop()
    assert fake.arm.stops == 1 and lines[-1] == "dry-run: stop (sent)"


def test_run_needs_a_scene_or_a_cell(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--cell", "cells/example.yaml"]) == 2
    err = capsys.readouterr().err
    assert "--cell cells/example.yaml" in err and "not available yet" in err and "Traceback" not in err
    assert main(["run"]) == 2
    assert "needs --scene" in capsys.readouterr().err


def test_real_time_factor_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scene", "paper-8-ball-in-cup", "--real-time-factor", "0.5"]) == 2
    assert "--clock wall only" in capsys.readouterr().err
    for bad in ("0", "1.5", "nan", "-0.2"):
        assert main(["run", "--scene", "paper-8-ball-in-cup", "--clock", "wall", "--real-time-factor", bad]) == 2
        assert "must lie in (0, 1]" in capsys.readouterr().err
