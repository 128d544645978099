"""Following the V-NBV field on the sphere: convergence, reachability projection, camera and TCP poses."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import OrientedBox
from visograsp_bt.planning.velocity_field import Hemisphere, VelocityField
from visograsp_bt.planning.view_motion import (
    FieldFollower,
    MotionParams,
    StepOutcome,
    camera_to_tcp,
    follow_field,
    ik_reachability,
    next_view,
    tcp_twist,
)

TARGET = np.array([0.0, 0.0, 0.03])
HEMI = Hemisphere(TARGET)
TALL = OrientedBox(np.array([-0.08, 0.0, 0.1]), np.eye(3), np.array([0.04, 0.12, 0.2]))
SECOND = OrientedBox(np.array([0.02, 0.09, 0.09]), np.eye(3), np.array([0.05, 0.05, 0.18]))
PARAMS = MotionParams()


def starts(min_el_deg: float) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    el = rng.uniform(np.radians(min_el_deg), np.radians(89.0), 40)
    az = rng.uniform(-np.pi, np.pi, 40)
    return [HEMI.point(e, a) for e, a in zip(el, az, strict=True)]


def test_converges_to_stagnation_from_many_starts_in_bounded_steps() -> None:
    for boxes in ([TALL], [TALL, SECOND]):
        field = VelocityField.from_boxes(TARGET, boxes, HEMI)
        for x0 in starts(45.0):
            path = follow_field(field, x0, params=PARAMS)
            assert path.reached_stagnation, (boxes, x0)
            assert len(path.steps) <= PARAMS.max_steps
            end = path.positions_world[-1]
            assert field.normalized_speed(end) < field.params.stagnation_speed
            assert np.isclose(np.linalg.norm(end - TARGET), HEMI.radius_m)


def test_every_step_is_bounded_and_the_camera_looks_at_the_target() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    path = follow_field(field, HEMI.point(np.radians(45.0), np.pi))
    steps = np.linalg.norm(np.diff(path.positions_world, axis=0), axis=1)
    assert steps.max() <= PARAMS.max_speed_mps * PARAMS.dt_s + 1e-9
    for s in path.steps:
        z = s.T_world_camera[:3, 2]
        to_target = (TARGET - s.position_world) / np.linalg.norm(TARGET - s.position_world)
        assert np.allclose(z, to_target)
    assert np.isclose(path.path_m, steps.sum())


def test_camera_off_the_sphere_first_moves_onto_it() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    far = TARGET + np.array([-0.4, 0.0, 0.4])
    s = next_view(field, far)
    assert s.outcome is StepOutcome.MOVED and "onto the sphere" in s.reason
    assert np.isclose(np.linalg.norm(s.position_world - far), PARAMS.max_speed_mps * PARAMS.dt_s)
    path = follow_field(field, far)
    assert path.reached_stagnation
    out_of_reach = next_view(field, far, is_reachable=lambda T: False)
    assert out_of_reach.outcome is StepOutcome.BLOCKED and np.allclose(out_of_reach.position_world, far)


def test_unreachable_region_is_never_entered_and_the_step_says_so() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    limit_x = 0.05  # the arm cannot put the camera beyond x = 0.05 (the field wants x ~ +0.21)

    def is_reachable(T: Mat4) -> bool:
        return bool(T[0, 3] <= limit_x)

    path = follow_field(field, HEMI.point(np.radians(45.0), np.radians(150.0)), is_reachable=is_reachable)
    assert path.positions_world[:, 0].max() <= limit_x
    assert any(s.projected for s in path.steps)
    assert path.outcome is StepOutcome.BLOCKED
    assert len(path.steps) < PARAMS.max_steps
    assert all(s.reason for s in path.steps)
    assert path.positions_world[-1][0] > path.positions_world[0][0]  # still made progress


def test_detour_is_taken_when_only_the_field_direction_is_blocked() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    x = HEMI.point(np.radians(50.0), np.radians(120.0))
    straight = next_view(field, x)
    assert straight.outcome is StepOutcome.MOVED

    def not_straight(T: Mat4) -> bool:
        return bool(np.linalg.norm(T[:3, 3] - straight.position_world) > 1e-4)

    s = next_view(field, x, is_reachable=not_straight)
    assert s.projected and "detour" in s.reason
    assert np.isclose(np.linalg.norm(s.position_world - TARGET), HEMI.radius_m)
    assert np.dot(s.position_world - x, straight.field_world) > 0.0  # still along the field
    blocked = next_view(field, x, is_reachable=lambda T: False)
    assert blocked.outcome is StepOutcome.BLOCKED and np.allclose(blocked.position_world, x)


def test_tcp_twist_carries_the_camera_to_the_next_pose() -> None:
    T_tcp_camera = make_transform(Rotation.from_euler("z", 90, degrees=True).as_matrix(), [0.0, 0.07, 0.03])
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    x = HEMI.point(np.radians(60.0), np.radians(140.0))
    s0 = next_view(field, x)
    s1 = next_view(field, s0.position_world, T_world_camera_now=s0.T_world_camera)
    v, w = tcp_twist(s0.T_world_camera, s1.T_world_camera, T_tcp_camera, PARAMS.dt_s)
    T0 = camera_to_tcp(s0.T_world_camera, T_tcp_camera)

    def integrate(v: np.ndarray, w: np.ndarray, n: int = 200) -> Mat4:
        T = T0.copy()  # rigid motion with a constant twist of the TCP origin, in small steps
        for _ in range(n):
            dt = PARAMS.dt_s / n
            T = make_transform(Rotation.from_rotvec(w * dt).as_matrix() @ T[:3, :3], T[:3, 3] + v * dt)
        return T

    T1 = integrate(v, w)
    assert np.allclose(T1 @ T_tcp_camera, s1.T_world_camera, atol=2e-4)
    # A big re-aim is rate-limited, but the camera position still lands where it should.
    T_aim = s1.T_world_camera @ make_transform(Rotation.from_euler("x", 30, degrees=True).as_matrix())
    v, w = tcp_twist(s0.T_world_camera, T_aim, T_tcp_camera, PARAMS.dt_s, max_angular_speed_radps=0.6)
    assert np.isclose(np.linalg.norm(w), 0.6)
    assert np.allclose((integrate(v, w) @ T_tcp_camera)[:3, 3], T_aim[:3, 3], atol=2e-4)


def test_ik_reachability_wraps_a_solver() -> None:
    T_tcp_camera = make_transform(t=[0.0, 0.0, 0.05])
    seen: list[Mat4] = []

    def solve_ik(T_world_tcp: Mat4) -> np.ndarray | None:
        seen.append(T_world_tcp)
        return None if T_world_tcp[2, 3] < 0.2 else np.zeros(6)

    reachable = ik_reachability(solve_ik, T_tcp_camera)
    assert reachable(make_transform(t=[0.0, 0.0, 0.3]))
    assert not reachable(make_transform(t=[0.0, 0.0, 0.22]))  # TCP at 0.17
    assert np.isclose(seen[0][2, 3], 0.25)
    far_branch = ik_reachability(solve_ik, T_tcp_camera, joint_positions=lambda: np.full(6, 1.0))
    assert not far_branch(make_transform(t=[0.0, 0.0, 0.3]))  # solution 1 rad away from the joints
    near_branch = ik_reachability(solve_ik, T_tcp_camera, joint_positions=lambda: np.full(6, 0.2))
    assert near_branch(make_transform(t=[0.0, 0.0, 0.3]))


def test_follower_stops_when_the_arm_does_not_follow() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    follower = FieldFollower(field)
    x = HEMI.point(np.radians(50.0), np.radians(150.0))
    outcomes = []
    for _ in range(3 * PARAMS.progress_window):
        s = follower.step(x)  # the camera never moves: the commands are not executed
        outcomes.append(s.outcome)
        if s.done:
            break
    assert outcomes[-1] is StepOutcome.BLOCKED and "no net progress" in follower.steps[-1].reason
    assert len(outcomes) == PARAMS.progress_window + 1
