"""Render RGB, metric depth and instance ids from any camera pose with PyBullet."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4, invert
from visograsp_bt.core.types import CameraIntrinsics

Renderer = Literal["tiny", "egl"]

T_OPENCV_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenGL camera frame (looks along -z, y up) expressed in the optical (OpenCV) frame."""

SAMPLE_SHIFT_PX: dict[Renderer, tuple[float, float]] = {"tiny": (-0.5, 0.5), "egl": (0.0, 0.0)}
"""Principal-point shift (u, v) that makes a renderer's image follow the project's pixel convention
(pixel ``(u, v)`` covers ``[u, u+1) x [v, v+1)``, centre at ``(u + 0.5, v + 0.5)``; see
``core.types.backproject_pixels``). OpenGL (EGL) samples pixel centres; TinyRenderer samples columns at
their left edge and, after flipping rows, rows at their lower edge, which left its images 0.5 px right
of and 0.5 px above the model (measured with ChArUco corners, tests/test_calibration_sim.py)."""


@dataclass(frozen=True)
class RenderSettings:
    """Clipping planes and renderer of a simulated RGB-D camera.

    Attributes:
        near_m: near clipping plane (m); the Femto Mega's minimum depth is about 0.25 m.
        far_m: far clipping plane (m); depth beyond it reads as invalid (0).
        renderer: "tiny" (TinyRenderer, CPU) or "egl" (EGL plugin; software Mesa on machines without GPU).

    """

    near_m: float = 0.05
    far_m: float = 3.0
    renderer: Renderer = "tiny"


def projection_matrix(
    intrinsics: CameraIntrinsics, near_m: float, far_m: float, renderer: Renderer = "tiny"
) -> list[float]:
    """OpenGL projection matrix (column-major list) matching a pinhole model with any principal point."""
    W, H = intrinsics.width, intrinsics.height
    n, f = near_m, far_m
    cx = intrinsics.cx + SAMPLE_SHIFT_PX[renderer][0]
    cy = intrinsics.cy + SAMPLE_SHIFT_PX[renderer][1]
    P = np.array(
        [
            [2.0 * intrinsics.fx / W, 0.0, (W - 2.0 * cx) / W, 0.0],
            [0.0, 2.0 * intrinsics.fy / H, (2.0 * cy - H) / H, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return list(P.T.flatten())


def view_matrix(T_world_camera: Mat4) -> list[float]:
    """OpenGL view matrix (column-major list) of an optical-frame camera pose."""
    T_gl_world = invert(T_world_camera @ T_OPENCV_OPENGL)
    return list(T_gl_world.T.flatten())


def depth_buffer_to_m(buffer: NDArray[np.float32], near_m: float, far_m: float) -> NDArray[np.float32]:
    """Metric depth along the optical axis from OpenGL's [0, 1] depth buffer.

    The far plane reads 0 (invalid).
    """
    d = buffer.astype(np.float64)
    z = far_m * near_m / (far_m - (far_m - near_m) * d)
    z[d >= 1.0 - 1e-7] = 0.0
    return z.astype(np.float32)


def render(
    client_id: int, T_world_camera: Mat4, intrinsics: CameraIntrinsics, settings: RenderSettings
) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
    """Render one frame.

    Args:
        client_id: PyBullet physics client.
        T_world_camera: optical-frame camera pose.
        intrinsics: pinhole model (any resolution and principal point).
        settings: clipping planes and renderer.

    Returns:
        ``(color (H, W, 3) uint8, depth_m (H, W) float32 with 0 = invalid,
        body_ids (H, W) int32 with -1 = none)``.
    """
    W, H = intrinsics.width, intrinsics.height
    renderer = pb.ER_TINY_RENDERER if settings.renderer == "tiny" else pb.ER_BULLET_HARDWARE_OPENGL
    _, _, rgba, depth, seg = pb.getCameraImage(
        W,
        H,
        viewMatrix=view_matrix(T_world_camera),
        projectionMatrix=projection_matrix(intrinsics, settings.near_m, settings.far_m, settings.renderer),
        renderer=renderer,
        shadow=0,
        physicsClientId=client_id,
    )
    color = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[:, :, :3].copy()
    depth_m = depth_buffer_to_m(
        np.asarray(depth, dtype=np.float32).reshape(H, W), settings.near_m, settings.far_m
    )
    raw_ids = np.asarray(seg, dtype=np.int64).reshape(H, W)
    body_ids: NDArray[np.int32] = np.where(raw_ids >= 0, raw_ids & ((1 << 24) - 1), -1).astype(np.int32)
    return color, depth_m, body_ids
