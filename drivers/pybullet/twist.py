"""Cartesian TCP twist to joint velocities: clipped at the workspace box, slowed to a stop at joint limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import MotionError
from drivers.pybullet.kinematics import (
    JOINT_LOWER_RAD,
    JOINT_UPPER_RAD,
    damped_pinv_step,
    forward_kinematics,
    jacobian,
)
from visograsp_bt.core.transforms import Mat4


@dataclass(frozen=True)
class TwistLimits:
    """Limits of Cartesian velocity commands.

    Attributes:
        max_linear_speed_mps: TCP speed cap (m/s); faster commands are scaled down.
        max_angular_speed_radps: TCP angular speed cap (rad/s).
        max_joint_acceleration_radps2: joint acceleration while the commanded twist changes (rad/s^2).
        damping: lambda of the damped pseudo-inverse near singularities.
        lookahead_s: the workspace and joint limits are checked this far ahead (s), so the arm slows down
            to stop at a boundary instead of crossing it (a joint also no faster than it can brake to rest
            at ``max_joint_acceleration_radps2`` before its limit).
        joint_limit_margin_rad: the arm stops this far inside the joint limits (rad).

    """

    max_linear_speed_mps: float = 0.25
    max_angular_speed_radps: float = 1.0
    max_joint_acceleration_radps2: float = 3.0
    damping: float = 0.02
    lookahead_s: float = 0.1
    joint_limit_margin_rad: float = 0.02


def _cap(v: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


def joint_velocity_for_twist(
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    v_world_mps: NDArray[np.float64],
    w_world_radps: NDArray[np.float64],
    T_world_base: Mat4,
    *,
    limits: TwistLimits,
    ws_min: NDArray[np.float64],
    ws_max: NDArray[np.float64],
    max_velocity: NDArray[np.float64],
    dt_s: float,
) -> tuple[NDArray[np.float64], MotionError, str]:
    """Joint velocities for the next step of a TCP twist.

    The linear velocity loses the components that would carry the TCP out of the workspace box within
    ``lookahead_s``; the joint velocities (damped pseudo-inverse of the Jacobian) are scaled down together
    so that none crosses a joint limit within ``lookahead_s`` (the TCP slows along the commanded twist and
    stops at the limit); the result is scaled to the joint speed limits and rate-limited by the joint
    acceleration over ``dt_s``.

    Args:
        q: current joint set-point (rad).
        qd: current joint velocity set-point (rad/s).
        v_world_mps: commanded TCP linear velocity, world frame.
        w_world_radps: commanded TCP angular velocity, world frame.
        T_world_base: robot base pose.
        limits: twist limits.
        ws_min: lower corner of the TCP workspace box (m).
        ws_max: upper corner of the box (m).
        max_velocity: joint speed limits (rad/s).
        dt_s: duration of the coming step (s); 0 evaluates the clipping without moving.

    Returns:
        ``(joint velocities, error, message)``; ``error`` is ``OUTSIDE_WORKSPACE`` or ``JOINT_LIMIT``
        when the command was clipped, ``NONE`` otherwise.

    """
    v = _cap(np.asarray(v_world_mps, dtype=float), limits.max_linear_speed_mps)
    w = _cap(np.asarray(w_world_radps, dtype=float), limits.max_angular_speed_radps)
    h = limits.lookahead_s
    error, message = MotionError.NONE, "following velocity command"
    p = forward_kinematics(q, T_world_base)[:3, 3]
    v_lo, v_hi = (ws_min - p) / h, (ws_max - p) / h
    v_clipped = np.clip(v, np.minimum(v_lo, 0.0), np.maximum(v_hi, 0.0))
    if np.any(np.abs(v_clipped - v) > 1e-9):
        error, message = MotionError.OUTSIDE_WORKSPACE, "velocity clipped at the workspace box"
    qd_des = damped_pinv_step(jacobian(q, T_world_base), np.concatenate([v_clipped, w]), limits.damping)
    # Toward a limit a joint may move at most what reaches it within the lookahead, and at most what it
    # can still brake to rest from at its acceleration limit (near the stretched-arm singularity the
    # elbow speeds up fast).
    room_lo = np.maximum(q - JOINT_LOWER_RAD - limits.joint_limit_margin_rad, 0.0)
    room_hi = np.maximum(JOINT_UPPER_RAD - limits.joint_limit_margin_rad - q, 0.0)
    brake = 2.0 * limits.max_joint_acceleration_radps2
    lo = -np.minimum(room_lo / h, np.sqrt(brake * room_lo))
    hi = np.minimum(room_hi / h, np.sqrt(brake * room_hi))
    # Scale all joints together: clipping only the limited ones would move the TCP in a direction nobody
    # commanded (a stretched arm with its elbow at the limit sank toward the table).
    with np.errstate(divide="ignore", invalid="ignore"):
        allowed = np.where(qd_des < lo, lo / qd_des, np.where(qd_des > hi, hi / qd_des, 1.0))
    qd_lim = qd_des * float(np.min(allowed))
    if np.any(allowed < 1.0):
        joints = np.flatnonzero(allowed < 1.0).tolist()
        error, message = MotionError.JOINT_LIMIT, f"velocity scaled down at the limits of joints {joints}"
    qd_lim = qd_lim / max(1.0, float(np.max(np.abs(qd_lim) / max_velocity)))
    step = limits.max_joint_acceleration_radps2 * dt_s
    return qd + np.clip(qd_lim - qd, -step, step), error, message
