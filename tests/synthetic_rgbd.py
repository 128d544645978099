"""Analytic RGB-D frames for perception tests: numpy ray casting of a table plane, boxes and cylinders.

No simulator: each primitive is intersected with every pixel's ray exactly, so tests know the true
geometry. Boxes are upright with a yaw; cylinders stand upright on their base centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, InstanceSegmentation, OrientedBox, RGBDFrame

TABLE_COLOR = (150, 120, 90)


@dataclass(frozen=True)
class Prim:
    """An upright box (``radius`` None) or cylinder resting with its base centre at ``base``."""

    label: str
    color_rgb: tuple[int, int, int]
    base: tuple[float, float, float]
    size: tuple[float, float, float] = (0.06, 0.06, 0.06)
    yaw_rad: float = 0.0
    radius: float | None = None
    color_name: str = "unknown"

    def box(self) -> OrientedBox:
        """True oriented box."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        if self.radius is not None:
            ext = np.array([2 * self.radius, 2 * self.radius, self.size[2]])
        else:
            ext = np.asarray(self.size, dtype=float)
        center = np.asarray(self.base, dtype=float) + np.array([0.0, 0.0, ext[2] / 2.0])
        return OrientedBox(center, R, ext)


def _rays(intr: CameraIntrinsics, T_world_camera: Mat4) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    u, v = np.meshgrid(np.arange(intr.width) + 0.5, np.arange(intr.height) + 0.5)
    d_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    d_world = d_cam @ T_world_camera[:3, :3].T
    return T_world_camera[:3, 3], d_world


def _hit_box(o: NDArray[np.float64], d: NDArray[np.float64], box: OrientedBox) -> NDArray[np.float64]:
    o_l = (o - box.center_world) @ box.R_world_box
    d_l = d @ box.R_world_box
    half = box.extent_m / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o_l) / d_l
        t2 = (half - o_l) / d_l
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def _hit_cyl(o: NDArray[np.float64], d: NDArray[np.float64], p: Prim) -> NDArray[np.float64]:
    bx, by, bz = p.base
    r, h = float(p.radius), p.size[2]
    ox, oy = o[0] - bx, o[1] - by
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    a = dx**2 + dy**2
    b = 2 * (ox * dx + oy * dy)
    c = ox**2 + oy**2 - r**2
    disc = b**2 - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
        z_side = o[2] + t_side * dz
        side_ok = (disc >= 0) & (t_side > 0) & (z_side >= bz) & (z_side <= bz + h)
        t_top = (bz + h - o[2]) / dz
        xt, yt = ox + t_top * dx, oy + t_top * dy
        top_ok = (t_top > 0) & (xt**2 + yt**2 <= r**2)
    return np.minimum(np.where(side_ok, t_side, np.inf), np.where(top_ok, t_top, np.inf))


def render(
    prims: list[Prim], intr: CameraIntrinsics, T_world_camera: Mat4, *, table: bool = True, seq: int = 0
) -> tuple[RGBDFrame, InstanceSegmentation]:
    """Ray-cast the primitives (instance id = index) and optionally the table plane z = 0."""
    o, d = _rays(intr, T_world_camera)
    H, W = intr.height, intr.width
    best_t = np.full((H, W), np.inf)
    ids = np.full((H, W), -1, dtype=np.int32)
    color = np.zeros((H, W, 3), dtype=np.uint8)
    if table:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / d[..., 2]
        t = np.where(t > 0, t, np.inf)
        best_t = t
        color[np.isfinite(t)] = TABLE_COLOR
    for i, p in enumerate(prims):
        t = _hit_cyl(o, d, p) if p.radius is not None else _hit_box(o, d, p.box())
        closer = t < best_t
        best_t = np.where(closer, t, best_t)
        ids[closer] = i
        color[closer] = p.color_rgb
    z_along_axis = best_t * (d @ T_world_camera[:3, :3])[..., 2]
    depth = np.where(np.isfinite(best_t), z_along_axis, 0.0).astype(np.float32)
    meta = {
        i: {
            "label": p.label,
            "color": p.color_name,
            "pattern": "plain",
            "shape": "cylinder" if p.radius else "box",
        }
        for i, p in enumerate(prims)
    }
    frame = RGBDFrame(color, depth, intr, T_world_camera, stamp_s=float(seq), seq=seq)
    return frame, InstanceSegmentation(ids, meta, seq)
