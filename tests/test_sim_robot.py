"""The simulated arm, gripper and camera: kinematics, motions, safety, reproducibility."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest

from drivers.protocols import Arm, Camera, Gripper, MotionError, World
from drivers.pybullet.camera import NO_INSTANCE, SimCameraConfig
from drivers.pybullet.kinematics import ELBOW_UP_MIN_RAD, JOINT_LOWER_RAD, JOINT_UPPER_RAD, forward_kinematics
from drivers.pybullet.robot import SimArmConfig
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import from_pos_quat, make_transform, rotation_angle_rad
from visograsp_bt.core.views import view_on_sphere

TICK_S = 0.1
MAX_TICKS = 100


@pytest.fixture
def world() -> Iterator[SimWorld]:
    w = SimWorld(SimWorldConfig(), seed=0)
    yield w
    w.close()


def _add_table(w: SimWorld) -> int:
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], physicsClientId=w.client_id)
    return pb.createMultiBody(0, col, -1, basePosition=[0, 0, -0.02], physicsClientId=w.client_id)


def _run_until_idle(w: SimWorld) -> int:
    for tick in range(MAX_TICKS):
        w.step(TICK_S)
        if not w.arm.motion_state().active:
            return tick
    raise AssertionError(f"motion still active after {MAX_TICKS} ticks: {w.arm.motion_state()}")


def _top_down(p: list[float], yaw_rad: float = 0.0) -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    x = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    return make_transform(np.column_stack([x, np.cross(z, x), z]), p)


def test_world_satisfies_the_protocols(world: SimWorld) -> None:
    assert isinstance(world, World)
    assert (
        isinstance(world.arm, Arm) and isinstance(world.gripper, Gripper) and isinstance(world.camera, Camera)
    )


def test_numpy_kinematics_match_pybullet_link_frames(world: SimWorld) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        world.teleport_to_joints(q)
        tcp = pb.getLinkState(
            world.robot_body_id,
            world.tcp_link_id,
            computeForwardKinematics=True,
            physicsClientId=world.client_id,
        )
        np.testing.assert_allclose(
            from_pos_quat(tcp[4], tcp[5]), forward_kinematics(q, world.T_world_base), atol=1e-5
        )
        np.testing.assert_allclose(
            world.camera.pose(), world.arm.tcp_pose() @ world.arm.T_tcp_camera, atol=1e-5
        )


@pytest.mark.parametrize(
    "T_world_tcp",
    [
        _top_down([0.0, 0.0, 0.05]),
        _top_down([0.2, -0.2, 0.1], yaw_rad=1.0),
        _top_down([-0.3, 0.3, 0.02], yaw_rad=-2.0),
        view_on_sphere([0.0, 0.0, 0.05], 0.4, 45.0, 180.0),
        view_on_sphere([0.1, 0.1, 0.05], 0.3, 60.0, 90.0),
        view_on_sphere([0.0, -0.2, 0.05], 0.5, 89.0, 250.0),
    ],
)
def test_ik_round_trip(world: SimWorld, T_world_tcp: np.ndarray) -> None:
    q = world.arm.solve_ik(T_world_tcp)
    assert q is not None
    assert np.all(q >= JOINT_LOWER_RAD) and np.all(q <= JOINT_UPPER_RAD)
    T = forward_kinematics(q, world.T_world_base)
    assert np.linalg.norm(T[:3, 3] - T_world_tcp[:3, 3]) < 1e-4
    assert rotation_angle_rad(T[:3, :3], T_world_tcp[:3, :3]) < 1e-3


def test_unreachable_pose_is_reported(world: SimWorld) -> None:
    far = _top_down([0.65, 0.65, 1.1])
    assert world.arm.solve_ik(far) is None
    state = world.arm.move_to_pose(far)
    assert state.error is MotionError.UNREACHABLE and not state.active and "no IK solution" in state.message
    outside = world.arm.move_to_pose(_top_down([0.0, 0.0, -0.2]))
    assert outside.error is MotionError.OUTSIDE_WORKSPACE
    beyond = world.arm.move_to_joints(np.array([0.0, 0.0, 3.5, 0.0, 0.0, 0.0]))
    assert beyond.error is MotionError.JOINT_LIMIT


def test_ruckig_move_reaches_joint_target(world: SimWorld) -> None:
    q_target = world.arm.joint_state().positions + np.array([0.4, -0.2, 0.3, -0.3, 0.5, 1.0])
    assert world.arm.move_to_joints(q_target).active
    _run_until_idle(world)
    state = world.arm.motion_state()
    assert state.reached and state.error is MotionError.NONE
    np.testing.assert_allclose(
        world.arm.joint_state().positions, q_target, atol=world.config.arm.reach_tolerance_rad
    )


def test_pose_move_and_linear_move_follow_a_straight_line(world: SimWorld) -> None:
    start = _top_down([-0.1, 0.0, 0.3])
    world.arm.move_to_pose(start)
    _run_until_idle(world)
    goal = _top_down([0.15, 0.1, 0.15], yaw_rad=0.5)
    assert world.arm.move_to_pose(goal, linear=True).active
    deviations = []
    direction = (goal[:3, 3] - start[:3, 3]) / np.linalg.norm(goal[:3, 3] - start[:3, 3])
    for _ in range(MAX_TICKS):
        world.step(TICK_S)
        d = world.arm.tcp_pose()[:3, 3] - start[:3, 3]
        deviations.append(np.linalg.norm(d - (d @ direction) * direction))
        if not world.arm.motion_state().active:
            break
    assert world.arm.motion_state().reached
    assert max(deviations) < 2e-3
    np.testing.assert_allclose(world.arm.tcp_pose()[:3, 3], goal[:3, 3], atol=2e-3)


def test_velocity_command_moves_in_direction_and_is_clipped_at_workspace() -> None:
    probe = SimWorld(SimWorldConfig(), seed=0)
    p0 = probe.arm.tcp_pose()[:3, 3]
    probe.close()
    box_max = (p0[0] + 1.0, p0[1] + 0.05, p0[2] + 1.0)
    arm = replace(SimArmConfig(), workspace_min_world=tuple(p0 - 1.0), workspace_max_world=box_max)
    w = SimWorld(replace(SimWorldConfig(), arm=arm), seed=0)
    try:
        v = np.array([0.0, 0.1, 0.0])
        assert w.arm.command_velocity(v, np.zeros(3)).error is MotionError.NONE
        w.step(0.3)
        d = w.arm.tcp_pose()[:3, 3] - p0
        assert d[1] > 0.01 and np.linalg.norm(d - d[1] * np.array([0, 1, 0])) < 0.1 * d[1]
        w.step(1.5)
        assert w.arm.motion_state().error is MotionError.OUTSIDE_WORKSPACE
        assert w.arm.tcp_pose()[1, 3] <= box_max[1] + 2e-3
        w.arm.stop()
        _run_until_idle(w)
        assert w.arm.motion_state().error is MotionError.STOPPED
    finally:
        w.close()


def test_protective_stop_when_pressing_into_the_table(world: SimWorld) -> None:
    _add_table(world)
    world.arm.move_to_pose(_top_down([0.0, 0.0, 0.15]))
    _run_until_idle(world)
    assert world.arm.move_to_pose(_top_down([0.0, 0.0, 0.0]), linear=True).active
    _run_until_idle(world)
    state = world.arm.motion_state()
    assert state.error is MotionError.COLLISION and "protective stop" in state.message
    assert world.arm.tcp_pose()[2, 3] > 0.015


def test_gripper_opens_closes_and_reports_no_object_when_empty(world: SimWorld) -> None:
    world.gripper.open(0.06)
    world.step(1.0)
    assert abs(world.gripper.width_m() - 0.06) < 1e-3 and not world.gripper.is_moving()
    world.gripper.close(40.0)
    world.step(0.05)
    assert world.gripper.is_moving()
    world.step(1.5)
    assert world.gripper.width_m() < 1e-3 and not world.gripper.object_held()


def test_camera_frame_stamp_pose_and_segmentation(world: SimWorld) -> None:
    _add_table(world)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.03] * 3, physicsClientId=world.client_id)
    box = pb.createMultiBody(0.1, col, -1, basePosition=[0.0, 0.0, 0.03], physicsClientId=world.client_id)
    world.camera.set_instance_metadata({box: {"label": "red box"}})
    world.step(0.5)
    frame = world.camera.capture()
    seg = world.camera.last_segmentation()
    assert frame.stamp_s == pytest.approx(0.5) and frame.seq == 1 and seg.seq == 1
    np.testing.assert_allclose(frame.T_world_camera, world.arm.tcp_pose() @ world.arm.T_tcp_camera, atol=1e-6)
    assert (seg.instance_ids == box).sum() > 300
    assert set(np.unique(seg.instance_ids)) == {NO_INSTANCE, box} and seg.metadata == {
        box: {"label": "red box"}
    }
    assert world.camera.capture().seq == 2


def _noisy_run(seed: int) -> tuple[np.ndarray, np.ndarray]:
    cfg = replace(
        SimWorldConfig(), camera=replace(SimCameraConfig(), depth_noise=True, width_px=80, height_px=60)
    )
    w = SimWorld(cfg, seed=seed)
    try:
        _add_table(w)
        w.arm.move_to_joints(w.arm.joint_state().positions + 0.2)
        positions = []
        for _ in range(15):
            w.step(TICK_S)
            positions.append(w.arm.joint_state().positions)
        return np.array(positions), w.camera.capture().depth_m
    finally:
        w.close()


def test_same_seed_reproduces_a_run() -> None:
    q_a, depth_a = _noisy_run(seed=3)
    q_b, depth_b = _noisy_run(seed=3)
    _, depth_c = _noisy_run(seed=4)
    np.testing.assert_array_equal(q_a, q_b)
    np.testing.assert_array_equal(depth_a, depth_b)
    assert not np.array_equal(depth_a, depth_c)


def test_velocity_command_is_clipped_at_a_joint_limit(world: SimWorld) -> None:
    q = np.asarray(world.config.home_joints_rad, dtype=float).copy()
    q[5] = JOINT_UPPER_RAD[5] - 0.1
    world.teleport_to_joints(q)
    approach_world = world.arm.tcp_pose()[:3, 2]
    world.arm.command_velocity(np.zeros(3), 0.5 * approach_world)
    world.step(1.0)
    state = world.arm.motion_state()
    assert state.error is MotionError.JOINT_LIMIT and "joints [5]" in state.message
    q_now = world.arm.joint_state().positions
    assert q[5] + 0.05 < q_now[5] <= JOINT_UPPER_RAD[5]


def _elbow_height_m(world: SimWorld) -> float:
    return float(pb.getLinkState(world.robot_body_id, 2, physicsClientId=world.client_id)[4][2])


def test_ik_stays_elbow_up_even_from_an_elbow_down_start(world: SimWorld) -> None:
    # The top-down view pose of the same TCP has an elbow-down solution with the elbow near the table.
    elbow_down = np.array([-0.22, 0.04, -1.5, -0.13, -1.57, -0.22])
    T_world_tcp = forward_kinematics(elbow_down, world.T_world_base)
    world.teleport_to_joints(elbow_down)
    low = _elbow_height_m(world)
    q = world.arm.solve_ik(T_world_tcp)
    assert q is not None and q[2] >= ELBOW_UP_MIN_RAD
    world.teleport_to_joints(q)
    assert _elbow_height_m(world) > low + 0.3
    assert world.arm.move_to_joints(elbow_down).error is MotionError.JOINT_LIMIT


def test_velocity_command_stops_at_the_elbow_up_bound(world: SimWorld) -> None:
    q = np.asarray(world.config.home_joints_rad, dtype=float).copy()
    world.teleport_to_joints(q)
    T = world.arm.tcp_pose()
    away = T[:3, 3] - world.T_world_base[:3, 3]
    away[2] = 0.0
    world.arm.command_velocity(0.25 * away / np.linalg.norm(away), np.zeros(3))
    for _ in range(80):
        world.step(TICK_S)
        if world.arm.motion_state().error is not MotionError.NONE:
            break
    for _ in range(10):  # keep commanding into the limit: the TCP must stay where it stopped
        world.step(TICK_S)
    state = world.arm.motion_state()
    assert state.error is MotionError.JOINT_LIMIT and "joints [2]" in state.message, state
    assert world.arm.joint_state().positions[2] >= ELBOW_UP_MIN_RAD
    moved = world.arm.tcp_pose()[:3, 3] - T[:3, 3]
    along = float(moved @ away) / float(np.linalg.norm(away))
    off_line = np.linalg.norm(moved - along * away / np.linalg.norm(away))
    assert along > 0.05 and off_line < 0.05 * along and moved[2] > -0.005, moved  # on the line, not sinking
