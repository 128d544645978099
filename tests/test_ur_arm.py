"""The UR adapter against fakes of ``rtde_control`` / ``rtde_receive`` (tests/fake_rtde.py)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from fake_rtde import FakeRobot, fake_modules, fk

from drivers.protocols import Arm, FaultKind, MotionError
from drivers.safety import SafeArm, SafetyLimits
from drivers.sdk_import import DriverUnavailableError, import_sdk
from drivers.ur.arm import UrArm, UrArmConfig, matrix_to_pose, pose_to_matrix
from visograsp_bt.core.transforms import make_transform, rpy_deg_to_matrix

T_WORLD_BASE = make_transform(rpy_deg_to_matrix([0.0, 0.0, 180.0]), [-0.75, 0.0, 0.0])


def _config() -> UrArmConfig:
    return UrArmConfig(
        host="192.0.2.10",
        T_world_base=T_WORLD_BASE,
        T_flange_tcp=make_transform(t=[0.0, 0.0, 0.174]),
        T_tcp_camera=make_transform(t=[0.0, 0.08, -0.1]),
        payload_kg=1.3,
        payload_cog_m=(0.0, 0.0, 0.06),
        joint_speed_radps=1.0,
        joint_acceleration_radps2=1.5,
        tcp_speed_mps=0.2,
        tcp_acceleration_mps2=0.8,
    )


def _arm() -> tuple[UrArm, FakeRobot]:
    robot = FakeRobot()
    control, receive = fake_modules(robot)
    arm = UrArm.connect(_config(), rtde_control=control, rtde_receive=receive, clock=lambda: robot.t)
    return arm, robot


def _run(arm: UrArm, robot: FakeRobot, ticks: int = 100) -> list[bool]:
    active = []
    for _ in range(ticks):
        robot.advance(0.1)
        state = arm.motion_state()
        active.append(state.active)
        if not state.active:
            break
    return active


def test_connect_sets_tcp_and_payload_and_is_an_arm() -> None:
    arm, robot = _arm()
    assert isinstance(arm, Arm)
    names = [name for name, _ in robot.calls]
    assert names[:2] == ["setTcp", "setPayload"]
    assert robot.calls[0][1][0] == pytest.approx([0.0, 0.0, 0.174, 0.0, 0.0, 0.0])
    assert robot.calls[1][1] == (1.3, [0.0, 0.0, 0.06])


def test_watchdog_is_set_at_connect_and_kicked_by_the_fault_poll() -> None:
    robot = FakeRobot()
    control, receive = fake_modules(robot)
    config = UrArmConfig(**{**_config().__dict__, "watchdog_hz": 2.0})
    arm = UrArm.connect(config, rtde_control=control, rtde_receive=receive, clock=lambda: robot.t)
    assert ("setWatchdog", (2.0,)) in robot.calls
    n = len(robot.calls)
    assert arm.fault() is None
    assert ("kickWatchdog", ()) in robot.calls[n:]


def test_pose_conversion_round_trip_and_world_frame() -> None:
    T = make_transform(rpy_deg_to_matrix([10.0, -170.0, 35.0]), [0.1, -0.2, 0.3])
    assert np.allclose(pose_to_matrix(matrix_to_pose(T)), T)
    arm, robot = _arm()
    robot.q = np.array([1.0, 2.0, 0.5, 0.0, 0.0, 0.0])
    T_world_tcp = arm.tcp_pose()
    assert np.allclose(T_world_tcp, T_WORLD_BASE @ pose_to_matrix(fk(robot.q)))
    assert np.allclose(T_world_tcp[:3, 3], [-0.75 - 0.1, -0.2, 0.55])


def test_async_move_reports_progress_and_reaches_its_target() -> None:
    arm, robot = _arm()
    q_target = np.array([0.5, -0.5, 0.3, 0.1, 0.0, 0.0])
    state = arm.move_to_joints(q_target)
    assert state.active and not state.reached
    name, args = robot.calls[-1]
    assert name == "moveJ" and args[1:] == (1.0, 1.5, True)
    # Expect: active while the controller's progress is -1 (not yet started), then >= 0, then ended
    assert arm.motion_state().active  # the move has not started yet: still active, not ended
    active = _run(arm, robot)
    assert active[:-1] == [True] * (len(active) - 1) and active[-1] is False
    final = arm.motion_state()
    assert final.reached and final.error is MotionError.NONE
    assert np.allclose(arm.joint_state().positions, q_target)


def test_linear_move_in_the_world_frame_and_ik_through_fk() -> None:
    arm, robot = _arm()
    T_goal = T_WORLD_BASE @ pose_to_matrix([0.05, 0.02, 0.53, 0.0, 0.0, 0.0])
    state = arm.move_to_pose(T_goal, linear=True)
    assert state.active and robot.calls[-1][0] == "moveL"
    assert robot.calls[-1][1][0] == pytest.approx([0.05, 0.02, 0.53, 0.0, 0.0, 0.0], abs=1e-9)
    _run(arm, robot)
    assert arm.motion_state().reached
    assert np.allclose(arm.tcp_pose(), T_goal, atol=1e-9)
    q = arm.solve_ik(T_goal)
    assert q is not None and np.allclose(fk(q), [0.05, 0.02, 0.53, 0.0, 0.0, 0.0])


def test_twist_is_speedl_in_the_base_frame_and_stop_is_speedstop() -> None:
    arm, robot = _arm()
    state = arm.command_velocity(np.array([0.02, 0.0, 0.0]), np.zeros(3))
    assert state.active
    name, args = robot.calls[-1]
    # the base is turned 180 deg about z: +x in the world is -x in the base frame
    assert name == "speedL" and args[0] == pytest.approx([-0.02, 0.0, 0.0, 0.0, 0.0, 0.0]) and args[1] == 0.8
    robot.advance(0.5)
    assert arm.motion_state().active
    arm.stop()
    assert robot.calls[-1][0] == "speedStop"
    assert arm.motion_state().error is MotionError.STOPPED


def test_stop_during_a_move_is_stopj_and_reports_stopped() -> None:
    arm, robot = _arm()
    arm.move_to_joints(np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    robot.advance(0.3)
    assert arm.motion_state().active
    arm.stop()
    assert robot.calls[-1] == ("stopJ", (1.5,))
    _run(arm, robot)
    assert arm.motion_state().error is MotionError.STOPPED


def test_a_move_too_short_to_be_seen_running_ends_by_the_toggled_progress() -> None:
    arm, robot = _arm()
    assert robot.progress() == -1
    arm.move_to_joints(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
    robot.advance(0.5)  # started and ended between two polls
    assert robot.progress() == -2
    state = arm.motion_state()
    assert not state.active and state.reached


def test_a_move_that_never_starts_fails_after_the_start_timeout() -> None:
    arm, robot = _arm()
    robot.silently_drop_moves = True
    arm.move_to_joints(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    robot.advance(1.0)
    assert arm.motion_state().active
    robot.advance(1.5)
    state = arm.motion_state()
    assert state.error is MotionError.TRAJECTORY and "did not start" in state.message


def test_rejected_move_is_a_trajectory_error() -> None:
    arm, robot = _arm()
    robot.reject_moves = True
    state = arm.move_to_joints(np.zeros(6))
    assert state.error is MotionError.TRAJECTORY and "rejected moveJ" in state.message


@pytest.mark.parametrize(
    ("mode", "kind", "error"),
    [
        (3, FaultKind.PROTECTIVE_STOP, MotionError.COLLISION),
        (7, FaultKind.EMERGENCY_STOP, MotionError.EMERGENCY_STOP),
        (9, FaultKind.DEVICE_ERROR, MotionError.DRIVER_FAULT),
    ],
)
def test_safety_modes_are_faults(mode: int, kind: FaultKind, error: MotionError) -> None:
    arm, robot = _arm()
    assert arm.fault() is None
    arm.move_to_joints(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    robot.advance(0.3)
    robot.safety_mode = mode
    fault = arm.fault()
    assert fault is not None and fault.kind is kind
    state = arm.motion_state()
    assert state.error is error and not state.active


def test_stopped_control_script_is_a_fault() -> None:
    arm, robot = _arm()
    robot.program_running = False
    fault = arm.fault()
    assert fault is not None and "control script" in fault.message


def test_dropped_connection_latches_and_reconnect_clears_it() -> None:
    arm, robot = _arm()
    robot.dropped = True
    assert np.all(np.isnan(arm.joint_state().positions))
    fault = arm.fault()
    assert fault is not None and fault.kind is FaultKind.CONNECTION_LOST
    assert arm.move_to_joints(np.zeros(6)).error is MotionError.DRIVER_FAULT
    assert arm.reconnect() and arm.fault() is None
    assert np.allclose(arm.joint_state().positions, 0.0)


def test_safe_arm_over_the_ur_arm_refuses_before_sending() -> None:
    arm, robot = _arm()
    limits = SafetyLimits(
        workspace_min_world=np.array([-0.4, -0.4, 0.0]),
        workspace_max_world=np.array([0.4, 0.4, 0.6]),
        joint_min_rad=np.full(6, -3.0),
        joint_max_rad=np.full(6, 3.0),
        max_tcp_speed_mps=0.25,
        max_tcp_angular_speed_radps=0.5,
    )
    safe = SafeArm(arm, limits, forward_kinematics=arm.forward_kinematics)
    n = len(robot.calls)
    # the toy robot's TCP is at world x = -0.75: far outside the box, so every joint move is refused
    assert safe.move_to_joints(np.zeros(6)).error is MotionError.OUTSIDE_WORKSPACE
    assert not any(name in ("moveJ", "moveL", "speedL") for name, _ in robot.calls[n:])


def test_missing_sdk_names_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rtde_control", None)
    with pytest.raises(DriverUnavailableError, match=r"ur-rtde .*\[robot\]"):
        import_sdk("rtde_control", "ur-rtde")


def test_real_ur_rtde_reports_a_refused_connection_at_once() -> None:
    """Only where the ``robot`` extra is installed: the real library fails fast on a closed port."""
    pytest.importorskip("rtde_receive")
    config = _config()
    closed = UrArmConfig(**{**config.__dict__, "host": "127.0.0.1"})
    with pytest.raises(RuntimeError, match="127.0.0.1"):
        UrArm.connect(closed)
