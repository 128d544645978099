"""Rigid transforms as 4x4 homogeneous matrices.

Convention (shared/STYLE.md R2): ``T_a_b`` maps points expressed in frame ``b`` into frame ``a``;
compose only when the inner letters match (``T_world_grasp = T_world_camera @ T_camera_grasp``).
Quaternions are ``(x, y, z, w)`` as in pybullet and scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

Mat4 = NDArray[np.float64]
Mat3 = NDArray[np.float64]
Vec3 = NDArray[np.float64]


def make_transform(R: ArrayLike | None = None, t: ArrayLike | None = None) -> Mat4:
    """Build ``T`` from a rotation matrix and a translation.

    Args:
        R: 3x3 rotation matrix (identity when omitted).
        t: translation (zero when omitted).

    Returns:
        The 4x4 homogeneous transform.
    """
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=float)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float)
    return T


def invert(T_a_b: Mat4) -> Mat4:
    """Return ``T_b_a``, the inverse of a rigid transform ``T_a_b``."""
    R = T_a_b[:3, :3]
    t = T_a_b[:3, 3]
    return make_transform(R.T, -R.T @ t)


def apply(T_a_b: Mat4, p_b: ArrayLike) -> NDArray[np.float64]:
    """Map points from frame ``b`` into frame ``a``.

    Args:
        T_a_b: transform from ``b`` to ``a``.
        p_b: a point (3,) or points (N, 3) in frame ``b``.

    Returns:
        The points in frame ``a``, same shape as ``p_b``.
    """
    p = np.asarray(p_b, dtype=float)
    return p @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def from_pos_quat(position: ArrayLike, quat_xyzw: ArrayLike) -> Mat4:
    """Build ``T`` from a position and an ``(x, y, z, w)`` quaternion."""
    return make_transform(Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix(), position)


def to_pos_quat(T: Mat4) -> tuple[Vec3, NDArray[np.float64]]:
    """Split ``T`` into a position and an ``(x, y, z, w)`` quaternion."""
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3]).as_quat()


def rpy_deg_to_matrix(rpy_deg: ArrayLike) -> Mat3:
    """Rotation matrix from roll, pitch, yaw in degrees (extrinsic x, y, z, as in URDF)."""
    return Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=float), degrees=True).as_matrix()


def normalize(v: ArrayLike, eps: float = 1e-12) -> NDArray[np.float64]:
    """Unit vector(s) along the last axis; zero vectors stay zero."""
    a = np.asarray(v, dtype=float)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.maximum(n, eps)


def look_at(eye_world: ArrayLike, target_world: ArrayLike, up_world: ArrayLike = (0.0, 0.0, 1.0)) -> Mat4:
    """Camera pose looking from ``eye`` at ``target`` in the optical (OpenCV) convention.

    The camera's z axis points at the target, x to the right of the image and y down the image.

    Args:
        eye_world: camera position in the world frame (m).
        target_world: point to look at in the world frame (m).
        up_world: world direction that should appear as "up" in the image.

    Returns:
        ``T_world_camera``.
    """
    eye = np.asarray(eye_world, dtype=float)
    z = normalize(np.asarray(target_world, dtype=float) - eye)
    up = np.asarray(up_world, dtype=float)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking straight along "up": pick any perpendicular
        x = np.cross(z, np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    x = normalize(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)


def rotation_angle_rad(R_a: Mat3, R_b: Mat3) -> float:
    """Geodesic angle between two rotations (rad)."""
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
