"""Safety layer with the fake arm: refusals send nothing, faults stop the arm first, dry runs send none."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.fake import FakeArm, FakeCamera, FakeGripper, FakeWorld
from drivers.protocols import Arm, DeviceFault, FaultKind, MotionError
from drivers.safety import SafeArm, SafetyLimits, safety_limits_from_cell
from visograsp_bt.cell.schema import load_cell
from visograsp_bt.core.transforms import make_transform

EXAMPLE = Path(__file__).resolve().parents[1] / "cells" / "example.yaml"

LIMITS = SafetyLimits(
    workspace_min_world=np.array([-0.4, -0.4, 0.0]),
    workspace_max_world=np.array([0.4, 0.4, 0.6]),
    joint_min_rad=np.full(6, -3.0),
    joint_max_rad=np.full(6, 3.0),
    max_tcp_speed_mps=0.2,
    max_tcp_angular_speed_radps=0.5,
)


def _fk(q: np.ndarray) -> np.ndarray:
    """Place the stand-in TCP at 0.2 * (q0, q1, q2) + (0, 0, 0.3)."""
    return make_transform(t=0.2 * q[:3] + np.array([0.0, 0.0, 0.3]))


def _safe(**kwargs: object) -> tuple[SafeArm, FakeArm, FakeGripper, FakeCamera]:
    world = FakeWorld()
    world.arm._tcp = make_transform(t=[0.0, 0.0, 0.3])
    safe = SafeArm(world.arm, LIMITS, watch=(world.gripper, world.camera), **kwargs)  # type: ignore[arg-type]
    return safe, world.arm, world.gripper, world.camera


def test_safe_arm_is_an_arm() -> None:
    assert isinstance(_safe()[0], Arm)


def test_pose_outside_the_workspace_is_refused_and_nothing_moves() -> None:
    safe, arm, _, _ = _safe()
    state = safe.move_to_pose(make_transform(t=[0.5, 0.0, 0.2]))
    assert state.error is MotionError.OUTSIDE_WORKSPACE and not state.active
    assert arm.commands == []
    assert safe.motion_state().error is MotionError.OUTSIDE_WORKSPACE
    ok = safe.move_to_pose(make_transform(t=[0.1, 0.0, 0.2]), linear=True)
    assert ok.error is MotionError.NONE and arm.commands == ["move_to_pose"]
    assert safe.motion_state().error is MotionError.NONE


def test_joint_targets_outside_the_limits_or_not_finite_are_refused() -> None:
    safe, arm, _, _ = _safe()
    assert safe.move_to_joints(np.array([0.0, 0.0, 3.2, 0.0, 0.0, 0.0])).error is MotionError.JOINT_LIMIT
    assert safe.move_to_joints(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])).error is MotionError.JOINT_LIMIT
    assert safe.move_to_joints(np.zeros(5)).error is MotionError.JOINT_LIMIT
    assert arm.commands == []
    assert safe.move_to_joints(np.full(6, 0.5)).error is MotionError.NONE
    assert arm.commands == ["move_to_joints"]


def test_joint_path_through_the_box_wall_is_refused_with_kinematics() -> None:
    safe, arm, _, _ = _safe(forward_kinematics=_fk)
    # within the joint limits, but the TCP would end at x = 0.2 * 2.5 = 0.5 m, outside the box
    state = safe.move_to_joints(np.array([2.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert state.error is MotionError.OUTSIDE_WORKSPACE and arm.commands == []
    assert safe.move_to_joints(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])).error is MotionError.NONE


def test_ik_solutions_outside_the_limits_are_unreachable() -> None:
    safe, arm, _, _ = _safe()
    arm.solve_ik = lambda T: np.full(6, 3.1)  # type: ignore[method-assign,assignment]
    assert safe.solve_ik(np.eye(4)) is None
    state = safe.move_to_pose(make_transform(t=[0.0, 0.0, 0.2]))
    assert state.error is MotionError.JOINT_LIMIT and arm.commands == []


def test_twists_over_the_caps_or_out_of_the_box_stop_the_arm() -> None:
    safe, arm, _, _ = _safe()
    fast = safe.command_velocity(np.array([0.3, 0.0, 0.0]), np.zeros(3))
    assert fast.error is MotionError.SPEED_LIMIT and arm.stops == 1
    spin = safe.command_velocity(np.zeros(3), np.array([0.0, 0.0, 0.6]))
    assert spin.error is MotionError.SPEED_LIMIT and arm.stops == 2
    arm._tcp = make_transform(t=[0.39, 0.0, 0.3])
    out = safe.command_velocity(np.array([0.15, 0.0, 0.0]), np.zeros(3))
    assert out.error is MotionError.OUTSIDE_WORKSPACE and arm.stops == 3
    assert arm.commands == []
    back = safe.command_velocity(np.array([-0.15, 0.0, 0.0]), np.zeros(3))
    assert back.error is MotionError.NONE and arm.commands == ["command_velocity"]


@pytest.mark.parametrize(
    ("device", "kind", "error"),
    [
        ("gripper", FaultKind.CONNECTION_LOST, MotionError.DRIVER_FAULT),
        ("camera", FaultKind.STALLED, MotionError.DRIVER_FAULT),
        ("arm", FaultKind.PROTECTIVE_STOP, MotionError.COLLISION),
        ("arm", FaultKind.EMERGENCY_STOP, MotionError.EMERGENCY_STOP),
    ],
)
def test_a_fault_stops_the_arm_first_and_refuses_motion(
    device: str, kind: FaultKind, error: MotionError
) -> None:
    safe, arm, gripper, camera = _safe()
    sources: dict[str, FakeArm | FakeGripper | FakeCamera] = {"arm": arm, "gripper": gripper}
    sources["camera"] = camera
    source = sources[device]
    assert safe.poll() is None and arm.stops == 0
    source.injected_fault = DeviceFault(device, kind, "injected")
    fault = safe.poll()
    assert fault is not None and fault.kind is kind and arm.stops == 1
    assert safe.motion_state().error is error
    assert safe.move_to_joints(np.zeros(6)).error is error
    assert safe.command_velocity(np.array([0.01, 0.0, 0.0]), np.zeros(3)).error is error
    assert arm.commands == [] and arm.stops == 1  # stopped once, when the fault was first seen
    assert not safe.clear_fault()
    source.injected_fault = None
    assert safe.fault() is not None  # latched until cleared
    assert safe.clear_fault() and safe.poll() is None
    assert safe.move_to_joints(np.zeros(6)).error is MotionError.NONE


def test_dry_run_logs_every_command_and_sends_no_motion() -> None:
    lines: list[str] = []
    safe, arm, _, _ = _safe(dry_run=True, log=lines.append)
    assert safe.move_to_joints(np.full(6, 0.1)).reached
    safe.move_to_pose(make_transform(t=[0.1, 0.1, 0.2]), linear=True)
    safe.command_velocity(np.array([0.05, 0.0, 0.0]), np.zeros(3))
    refused = safe.move_to_pose(make_transform(t=[0.9, 0.0, 0.2]))
    safe.stop()
    assert arm.commands == [] and arm.stops == 1  # stop is forwarded: it cannot move the arm
    assert refused.error is MotionError.OUTSIDE_WORKSPACE
    logged = safe.logged_commands
    assert logged[0].startswith("move_to_joints q_deg=[5.73")
    assert logged[1] == "move_to_pose linear p_m=[0.1, 0.1, 0.2]"
    assert logged[2].startswith("command_velocity v_mps=[0.05, 0.0, 0.0]") and logged[3] == "stop"
    assert any(line.startswith("dry run: move_to_joints") for line in lines)
    assert any(line.startswith("REFUSED (OUTSIDE_WORKSPACE)") for line in lines)


def test_limits_from_the_example_cell() -> None:
    cell = load_cell(EXAMPLE).cell
    limits = safety_limits_from_cell(cell)
    assert np.allclose(limits.workspace_min_world, cell.workspace.min_m)
    assert np.allclose(np.degrees(limits.joint_max_rad), cell.limits.joint_max_deg)
    assert limits.max_tcp_speed_mps == cell.limits.max_tcp_speed_mps
