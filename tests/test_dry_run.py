"""``--dry-run`` sends nothing that moves (the safety layer's dry run); bad ``run`` options are refused."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest

from drivers.fake import FakeWorld
from drivers.protocols import MotionError, World
from drivers.pybullet.robot import HOME_JOINTS_RAD
from drivers.pybullet.world import SimWorldConfig
from visograsp_bt.cli import main
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.executive.sim_trial_run import DryRunWorld


def test_dry_run_logs_every_motion_command_and_sends_none() -> None:
    fake = FakeWorld()
    lines: list[str] = []
    world = DryRunWorld(fake, SimWorldConfig().safety_limits(), lines.append)  # type: ignore[arg-type]
    assert isinstance(cast(object, world), World)
    T = make_transform(np.diag([1.0, -1.0, -1.0]), [0.1, 0.2, 0.3])
    assert world.arm.move_to_pose(T, linear=True).message.startswith("dry run")
    assert world.arm.move_to_joints(np.asarray(HOME_JOINTS_RAD)).error is MotionError.NONE
    assert world.arm.command_velocity(np.array([0.0, 0.0, 0.01]), np.zeros(3)).error is MotionError.NONE
    world.gripper.open(0.05)
    world.gripper.close(60.0)
    assert fake.arm.commands == []  # nothing reached the arm
    np.testing.assert_allclose(fake.arm.tcp_pose(), np.eye(4))
    assert fake.gripper.width_m() == fake.gripper.max_width_m  # nor the gripper
    assert len(lines) == 5 and all(line.startswith("dry run: ") for line in lines)
    assert "move_to_pose linear p_m=[0.1, 0.2, 0.3]" in lines[0]
    # The safety checks still apply: a target outside the workspace box is refused, not logged as sent.
    far = make_transform(t=[5.0, 0.0, 0.3])
    assert world.arm.move_to_pose(far).error is MotionError.OUTSIDE_WORKSPACE
    assert lines[5].startswith("REFUSED (OUTSIDE_WORKSPACE)")
    # State is read from the real devices; stop (which only makes things safer) is passed through.
    assert world.arm.joint_state().positions.shape == (6,) and world.camera.capture().seq == 1
    world.arm.stop()
    assert fake.arm.stops == 1


def test_real_time_factor_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scene", "paper-8-ball-in-cup", "--real-time-factor", "0.5"]) == 2
    assert "--clock wall in simulation only" in capsys.readouterr().err
    for bad in ("0", "1.5", "nan", "-0.2"):
        args = ["run", "--scene", "paper-8-ball-in-cup", "--clock", "wall", "--real-time-factor", bad]
        assert main(args) == 2
        assert "must lie in (0, 1]" in capsys.readouterr().err
