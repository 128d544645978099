"""Forward kinematics, Jacobian and damped-least-squares IK refinement of the UR10e-like arm (pure numpy).

Built from the same constants as the URDF (:mod:`drivers.pybullet.assets.ur10e_2f85`), so it agrees with
PyBullet's link frames without touching the simulation state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from drivers.pybullet.assets.ur10e_2f85 import (
    ARM_JOINT_LIMIT_RAD,
    DH_A_M,
    DH_ALPHA_RAD,
    DH_D_M,
    FLANGE_TO_TCP_M,
)
from visograsp_bt.core.transforms import Mat3, Mat4, make_transform

ELBOW_UP_MIN_RAD = 0.2
"""The simulated cell runs elbow-up: the elbow joint stays in [this, pi] (rad). Elbow-down solutions of
the same TCP pose put the elbow at clutter height on the robot's side of the table, where the forearm
swept objects on the way to a grasp; the two branches meet only at the stretched-arm singularity (elbow
0), which velocity commands could otherwise cross. 0.2 rad costs 6 mm of reach. A real cell sets the
same bound in its joint limits (``cells/example.yaml``)."""
JOINT_LOWER_RAD = -np.asarray(ARM_JOINT_LIMIT_RAD)
JOINT_LOWER_RAD[2] = ELBOW_UP_MIN_RAD
JOINT_UPPER_RAD = np.asarray(ARM_JOINT_LIMIT_RAD)
T_FLANGE_TCP = make_transform(t=[0.0, 0.0, FLANGE_TO_TCP_M])
NEAR_PI_RAD = np.pi - 1e-3


def _dh(theta: float, i: int) -> Mat4:
    """Rz(theta) Tz(d_i) Tx(a_i) Rx(alpha_i) (standard DH)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(DH_ALPHA_RAD[i]), np.sin(DH_ALPHA_RAD[i])
    return np.array(
        [
            [ct, -st * ca, st * sa, DH_A_M[i] * ct],
            [st, ct * ca, -ct * sa, DH_A_M[i] * st],
            [0.0, sa, ca, DH_D_M[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def joint_frames(q: NDArray[np.float64], T_world_base: Mat4) -> list[Mat4]:
    """World poses of DH frames 0..6 followed by the TCP (8 transforms)."""
    frames = [T_world_base.copy()]
    for i in range(6):
        frames.append(frames[-1] @ _dh(float(q[i]), i))
    frames.append(frames[-1] @ T_FLANGE_TCP)
    return frames


def forward_kinematics(q: NDArray[np.float64], T_world_base: Mat4) -> Mat4:
    """``T_world_tcp`` for joint positions ``q`` (rad)."""
    return joint_frames(q, T_world_base)[-1]


def _jacobian_from_frames(frames: list[Mat4]) -> NDArray[np.float64]:
    axes = np.array([f[:3, 2] for f in frames[:6]])
    lever = frames[-1][:3, 3] - np.array([f[:3, 3] for f in frames[:6]])
    linear = np.column_stack(
        [  # axes x lever, written out: np.cross dominates the solve time otherwise
            axes[:, 1] * lever[:, 2] - axes[:, 2] * lever[:, 1],
            axes[:, 2] * lever[:, 0] - axes[:, 0] * lever[:, 2],
            axes[:, 0] * lever[:, 1] - axes[:, 1] * lever[:, 0],
        ]
    )
    return np.vstack([linear.T, axes.T])


def jacobian(q: NDArray[np.float64], T_world_base: Mat4) -> NDArray[np.float64]:
    """Geometric 6x6 Jacobian of the TCP in the world frame: rows (v, w), columns joints."""
    return _jacobian_from_frames(joint_frames(q, T_world_base))


def _rotvec(R: Mat3) -> NDArray[np.float64]:
    """Rotation vector of R (log map); scipy handles the angles near pi where the skew part vanishes."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(c))
    if angle > NEAR_PI_RAD:
        return Rotation.from_matrix(R).as_rotvec()
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return skew * (angle / np.sin(angle)) if angle > 1e-9 else skew


def pose_error(T_target: Mat4, T_actual: Mat4) -> NDArray[np.float64]:
    """6-vector (position error m, rotation vector rad) from actual to target, world frame."""
    return np.concatenate([T_target[:3, 3] - T_actual[:3, 3], _rotvec(T_target[:3, :3] @ T_actual[:3, :3].T)])


def damped_pinv_step(J: NDArray[np.float64], err: NDArray[np.float64], damping: float) -> NDArray[np.float64]:
    """Damped least squares step ``J^T (J J^T + lambda^2 I)^-1 err``."""
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(J.shape[0]), err)


def wrap_near(q: NDArray[np.float64], q_ref: NDArray[np.float64]) -> NDArray[np.float64]:
    """Add multiples of 2*pi per joint to bring ``q`` closest to ``q_ref`` while staying within the limits."""
    out = q_ref + (q - q_ref + np.pi) % (2 * np.pi) - np.pi
    out = np.where(out > JOINT_UPPER_RAD, out - 2 * np.pi, out)
    return np.where(out < JOINT_LOWER_RAD, out + 2 * np.pi, out)


@dataclass(frozen=True)
class DlsParams:
    """Damped least-squares IK refinement.

    Attributes:
        damping: lambda of the damped pseudo-inverse.
        max_iterations: iteration budget per solve.
        position_tolerance_m: convergence threshold on the position error.
        rotation_tolerance_rad: convergence threshold on the rotation error.
        max_step_rad: largest joint change per iteration (keeps the linearisation valid).
        stall_window: the solve gives up when the error norm shrank by less than ``stall_ratio`` over
            this many iterations (an unreachable pose: the error settles at a local minimum).
        stall_ratio: see ``stall_window``.

    """

    damping: float = 0.02
    max_iterations: int = 100
    position_tolerance_m: float = 1e-5
    rotation_tolerance_rad: float = 1e-5
    max_step_rad: float = 0.3
    stall_window: int = 10
    stall_ratio: float = 0.9


def refine_ik(
    T_world_tcp: Mat4, q_seed: NDArray[np.float64], T_world_base: Mat4, *, params: DlsParams
) -> NDArray[np.float64]:
    """Damped least-squares IK from a seed, clipped to the joint limits at every iteration.

    Args:
        T_world_tcp: target TCP pose.
        q_seed: initial joint positions (rad).
        T_world_base: robot base pose.
        params: solver settings.

    Returns:
        The refined joint positions (the caller verifies the remaining error).

    """
    q = np.clip(np.asarray(q_seed, dtype=float).copy(), JOINT_LOWER_RAD, JOINT_UPPER_RAD)
    history: list[float] = []
    for k in range(params.max_iterations):
        frames = joint_frames(q, T_world_base)
        err = pose_error(T_world_tcp, frames[-1])
        if (
            np.linalg.norm(err[:3]) < params.position_tolerance_m
            and np.linalg.norm(err[3:]) < params.rotation_tolerance_rad
        ):
            break
        history.append(float(np.linalg.norm(err)))
        if k >= params.stall_window and history[-1] > params.stall_ratio * history[-1 - params.stall_window]:
            break
        dq = damped_pinv_step(_jacobian_from_frames(frames), err, params.damping)
        scale = max(1.0, float(np.max(np.abs(dq))) / params.max_step_rad)
        q = np.clip(q + dq / scale, JOINT_LOWER_RAD, JOINT_UPPER_RAD)
    return q
