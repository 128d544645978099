"""Analytic depth images of boxes, upright cylinders, cups and spheres on the table, for tests and benchmarks.

Ray casting without a simulator: every pixel's ray is intersected with the table plane z = 0 and the
primitives; the nearest hit gives the depth along the optical axis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, RGBDFrame

TABLE_HALF_EXTENT_M = 0.4
"""Half side of the square table top (m); rays missing it see nothing (depth 0)."""


@dataclass(frozen=True)
class Box:
    """An upright box standing on the table, rotated by ``yaw_rad`` about world z."""

    center_xy: tuple[float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder standing on the table."""

    center_xy: tuple[float, float]
    radius_m: float
    height_m: float


@dataclass(frozen=True)
class Sphere:
    """A sphere resting on the table."""

    center_xy: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class Cup:
    """An upright open cup standing on the table: a cylinder with walls and a floor ``wall_m`` thick."""

    center_xy: tuple[float, float]
    radius_m: float
    height_m: float
    wall_m: float = 0.003


Primitive = Box | Cylinder | Cup | Sphere


def _ray_box(o: NDArray[np.float64], d: NDArray[np.float64], box: Box) -> NDArray[np.float64]:
    c, s = np.cos(box.yaw_rad), np.sin(box.yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    center = np.array([box.center_xy[0], box.center_xy[1], box.size_m[2] / 2.0])
    ol = (o - center) @ R
    dl = d @ R
    half = np.asarray(box.size_m) / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - ol) / dl
        t2 = (half - ol) / dl
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((t_near <= t_far) & (t_near > 0.0), t_near, np.inf)


def _ray_cylinder(o: NDArray[np.float64], d: NDArray[np.float64], cyl: Cylinder) -> NDArray[np.float64]:
    cx, cy = cyl.center_xy
    ox, oy = o[0] - cx, o[1] - cy
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (ox * d[:, 0] + oy * d[:, 1])
    cc = ox**2 + oy**2 - cyl.radius_m**2
    disc = b * b - 4.0 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2.0 * a)
    z_side = o[2] + t_side * d[:, 2]
    side = np.where(
        (disc >= 0.0) & (t_side > 0.0) & (z_side >= 0.0) & (z_side <= cyl.height_m), t_side, np.inf
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (cyl.height_m - o[2]) / d[:, 2]
    xt, yt = ox + t_top * d[:, 0], oy + t_top * d[:, 1]
    top = np.where((t_top > 0.0) & (xt**2 + yt**2 <= cyl.radius_m**2), t_top, np.inf)
    return np.minimum(side, top)


def _ray_cup(o: NDArray[np.float64], d: NDArray[np.float64], cup: Cup) -> NDArray[np.float64]:
    ox, oy = o[0] - cup.center_xy[0], o[1] - cup.center_xy[1]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (ox * d[:, 0] + oy * d[:, 1])
    inner_r = cup.radius_m - cup.wall_m

    def side(radius: float, sign: float, z_low: float) -> NDArray[np.float64]:
        disc = b * b - 4.0 * a * (ox**2 + oy**2 - radius**2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t_hit = (-b + sign * np.sqrt(disc)) / (2.0 * a)
        z = o[2] + t_hit * d[:, 2]
        return np.where((disc >= 0.0) & (t_hit > 0.0) & (z >= z_low) & (z <= cup.height_m), t_hit, np.inf)

    def disc_at(z: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        with np.errstate(invalid="ignore", divide="ignore"):
            t_z = (z - o[2]) / d[:, 2]
        return t_z, (ox + t_z * d[:, 0]) ** 2 + (oy + t_z * d[:, 1]) ** 2

    t_top, rho2_top = disc_at(cup.height_m)
    rim = np.where((t_top > 0.0) & (rho2_top >= inner_r**2) & (rho2_top <= cup.radius_m**2), t_top, np.inf)
    t_floor, rho2_floor = disc_at(cup.wall_m)
    floor = np.where((t_floor > 0.0) & (rho2_floor <= inner_r**2), t_floor, np.inf)
    # Through the mouth the ray meets the inside: the far inner wall or the floor.
    mouth = (t_top > 0.0) & (rho2_top < inner_r**2)
    inside = np.where(mouth, np.minimum(side(inner_r, 1.0, cup.wall_m), floor), np.inf)
    return np.minimum(np.minimum(side(cup.radius_m, -1.0, 0.0), rim), inside)


def _ray_sphere(o: NDArray[np.float64], d: NDArray[np.float64], sphere: Sphere) -> NDArray[np.float64]:
    oc = o - np.array([sphere.center_xy[0], sphere.center_xy[1], sphere.radius_m])
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * (d @ oc)
    disc = b * b - 4.0 * a * (oc @ oc - sphere.radius_m**2)
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2.0 * a)
    return np.where((disc >= 0.0) & (t > 0.0), t, np.inf)


_RAY_CASTS: dict[type, Callable[..., NDArray[np.float64]]] = {
    Box: _ray_box,
    Cylinder: _ray_cylinder,
    Cup: _ray_cup,
    Sphere: _ray_sphere,
}


def render_depth(
    primitives: list[Primitive], intrinsics: CameraIntrinsics, T_world_camera: Mat4, *, stamp_s: float = 0.0
) -> RGBDFrame:
    """An RGB-D frame (grey colour) of the primitives on the table seen from ``T_world_camera``."""
    H, W = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays_cam = np.stack(
        [
            (u + 0.5 - intrinsics.cx) / intrinsics.fx,
            (v + 0.5 - intrinsics.cy) / intrinsics.fy,
            np.ones_like(u),
        ],
        axis=-1,
    ).reshape(-1, 3)
    d = rays_cam @ T_world_camera[:3, :3].T
    o = T_world_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = -o[2] / d[:, 2]
    hit = o + t_table[:, None] * d
    t = np.where(
        (t_table > 0.0)
        & (np.abs(hit[:, 0]) <= TABLE_HALF_EXTENT_M)
        & (np.abs(hit[:, 1]) <= TABLE_HALF_EXTENT_M),
        t_table,
        np.inf,
    )
    for prim in primitives:
        t = np.minimum(t, _RAY_CASTS[type(prim)](o, d, prim))
    depth = np.where(np.isfinite(t), t, 0.0).reshape(H, W).astype(np.float32)  # rays_cam has z = 1
    color = np.full((H, W, 3), 128, dtype=np.uint8)
    return RGBDFrame(
        color=color, depth_m=depth, intrinsics=intrinsics, T_world_camera=T_world_camera, stamp_s=stamp_s
    )
