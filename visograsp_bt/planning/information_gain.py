"""Breyer et al.'s next-best view: candidate views on a half sphere and information gain by ray casting.

Breyer, Ott, Siegwart, Chung, "Closed-Loop Next-Best-View Planning for Target-Driven Grasping"
(IROS 2022), the baseline of the VISO-Grasp paper (§V). Their public code (``active_grasp``,
``nbv.py``) casts, for every candidate view, one ray per (downsampled) pixel of the projection of
the target's axis-aligned box, marches it through the TSDF until it crosses an observed surface and
counts the distinct voxels inside the box it reached. Their loops over pixels and samples are
vectorised here: all rays of all views are marched at once on an (R, S) sample array.

Information gain of a view (what :func:`information_gain` counts): the number of distinct voxels
inside the target box that a ray reaches before it crosses an observed surface (a sign change of
the TSDF between two consecutive observed samples) and that are still *unobserved* (weight 0) or
*behind a surface* (observed, tsdf < 0). Unobserved voxels never stop a ray (optimistic, as in the
original). The original counted only the voxels behind surfaces; counting the unobserved ones as well
rewards views into never-seen space inside the box, as the baseline's description says.

Utility (original ``NextBestView.update``): ``u_i = g_i / sum(g) - c_i / sum(c)`` with a constant
cost ``c_i = 1`` per view, so the best view is the one of maximal gain; the constant is kept as the
documented cost term of the method.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4, invert, look_at
from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.planning.tsdf import TsdfVolume

ReachabilityFn = Callable[[Mat4], bool]
"""``is_reachable(T_world_camera) -> bool``: whether the arm can put the camera there."""


@dataclass(frozen=True)
class CandidateParams:
    """Where the candidate views lie (original: ``generate_views``).

    Attributes:
        polar_angles_deg: angles from world up of the view rings (deg; original 15 and 30).
        num_azimuths: views per ring, evenly spaced about world z (original 8).
        standoff_m: radius of the half sphere = half the box height + this (m; original 0.3).

    """

    polar_angles_deg: tuple[float, ...] = (15.0, 30.0)
    num_azimuths: int = 8
    standoff_m: float = 0.3


@dataclass(frozen=True)
class GainParams:
    """Ray casting of the information gain.

    Attributes:
        downsample: image downsampling of the rays: one ray per ``downsample`` x ``downsample``
            pixels (original ``nbv_grasp/downsample``).
        step_voxels: distance between samples along a ray, in voxels (the original used sqrt(3),
            which can step over a voxel; 0.5 does not).
        view_cost: the constant cost c of moving to any view (original ``cost_fn``: 1).

    """

    downsample: int = 10
    step_voxels: float = 0.5
    view_cost: float = 1.0


def candidate_views(
    box_lower_world: NDArray[np.float64],
    box_upper_world: NDArray[np.float64],
    *,
    is_reachable: ReachabilityFn | None = None,
    params: CandidateParams = CandidateParams(),
) -> list[Mat4]:
    """Views on the half sphere around an axis-aligned box, each looking at the box centre.

    Args:
        box_lower_world: (3,) lower corner of the target box (m).
        box_upper_world: (3,) upper corner (m).
        is_reachable: keeps only the views it accepts (all when None).
        params: rings, views per ring and standoff.

    Returns:
        The kept ``T_world_camera`` poses (optical frame, image up = world up), ring by ring.

    """
    lower, upper = np.asarray(box_lower_world, dtype=float), np.asarray(box_upper_world, dtype=float)
    center = 0.5 * (lower + upper)
    radius = 0.5 * (upper[2] - lower[2]) + params.standoff_m
    views = []
    azimuths = 2.0 * np.pi * np.arange(params.num_azimuths) / params.num_azimuths
    for polar, azimuth in itertools.product(np.radians(params.polar_angles_deg), azimuths):
        direction = np.array(
            [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)]
        )
        T_world_camera = look_at(center + radius * direction, center)
        if is_reachable is None or is_reachable(T_world_camera):
            views.append(T_world_camera)
    return views


def _slab(
    origin: NDArray[np.float64],
    direction: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Entry and exit distances (R,) of rays (R, 3) through an axis-aligned box (entry > exit: a miss)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / direction
        t0, t1 = (lower - origin) * inv, (upper - origin) * inv
    t0, t1 = np.nan_to_num(np.minimum(t0, t1), nan=-np.inf), np.nan_to_num(np.maximum(t0, t1), nan=np.inf)
    return t0.max(axis=1), t1.min(axis=1)


def box_rays(
    views: Sequence[Mat4],
    intrinsics: CameraIntrinsics,
    box_lower_world: NDArray[np.float64],
    box_upper_world: NDArray[np.float64],
    *,
    downsample: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Rays through the pixel centres that the projected box covers, for every view.

    The box's eight corners are projected into the downsampled image; every pixel of their bounding
    rectangle (clipped to the image) casts one ray from the camera centre.

    Returns:
        ``(origins (R, 3), unit directions (R, 3), view index (R,))``, all in the world frame.

    """
    K = intrinsics.scaled(max(1, intrinsics.width // downsample), max(1, intrinsics.height // downsample))
    lower, upper = np.asarray(box_lower_world, dtype=float), np.asarray(box_upper_world, dtype=float)
    corners = np.array(list(itertools.product(*zip(lower, upper, strict=True))))
    origins, directions, view_ids = [], [], []
    for n, T_world_camera in enumerate(views):
        T_camera_world = invert(T_world_camera)
        c = corners @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        if np.any(c[:, 2] <= 0.0):
            u_lo, u_hi, v_lo, v_hi = 0, K.width, 0, K.height
        else:
            u, v = K.fx * c[:, 0] / c[:, 2] + K.cx, K.fy * c[:, 1] / c[:, 2] + K.cy
            u_lo, u_hi = max(0, int(np.floor(u.min()))), min(K.width, int(np.ceil(u.max())))
            v_lo, v_hi = max(0, int(np.floor(v.min()))), min(K.height, int(np.ceil(v.max())))
        uu, vv = np.meshgrid(np.arange(u_lo, u_hi) + 0.5, np.arange(v_lo, v_hi) + 0.5)
        d_cam = np.stack([(uu.ravel() - K.cx) / K.fx, (vv.ravel() - K.cy) / K.fy, np.ones(uu.size)], axis=1)
        d_world = d_cam @ T_world_camera[:3, :3].T
        directions.append(d_world / np.linalg.norm(d_world, axis=1, keepdims=True))
        origins.append(np.broadcast_to(T_world_camera[:3, 3], d_world.shape))
        view_ids.append(np.full(uu.size, n, dtype=np.int64))
    if not directions:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return np.vstack(origins), np.vstack(directions), np.concatenate(view_ids)


def reached_voxels(
    tsdf: TsdfVolume,
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    t_start: NDArray[np.float64],
    t_stop: NDArray[np.float64],
    *,
    step_m: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """March rays through the TSDF until they cross an observed surface.

    A ray samples ``t_start + k * step_m`` up to ``t_stop``; it is blocked from the first sample at
    which the TSDF changes sign between two consecutive observed samples (that sample excluded).

    Returns:
        ``(ray index, flat voxel index)`` of every reached in-grid sample (repeats possible).

    """
    if len(origins) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    span = np.maximum(t_stop - t_start, 0.0)
    num_steps = int(np.ceil(span.max() / step_m)) + 1
    t = t_start[:, None] + step_m * np.arange(num_steps)[None, :]
    valid = t <= t_stop[:, None]
    index, inside = tsdf.voxel_index(origins[:, None, :] + t[..., None] * directions[:, None, :])
    inside &= valid
    flat = np.where(inside, tsdf.flat_index(np.where(inside[..., None], index, 0)), 0)
    observed = inside & tsdf.observed.reshape(-1)[flat]
    positive = tsdf.tsdf.reshape(-1)[flat] > 0.0
    crossing = np.zeros_like(observed)
    crossing[:, 1:] = observed[:, 1:] & observed[:, :-1] & (positive[:, 1:] != positive[:, :-1])
    reached = inside & ~np.logical_or.accumulate(crossing, axis=1)
    rays, _ = np.nonzero(reached)
    return rays, flat[reached]


def information_gain(
    tsdf: TsdfVolume,
    views: Sequence[Mat4],
    intrinsics: CameraIntrinsics,
    box_lower_world: NDArray[np.float64],
    box_upper_world: NDArray[np.float64],
    *,
    params: GainParams = GainParams(),
) -> NDArray[np.int64]:
    """Information gain of every view (see the module docstring): distinct unobserved or behind-surface
    voxels inside the target box that the view's box rays reach.

    Args:
        tsdf: the integrated volume (it should contain the box and its possible occluders).
        views: candidate ``T_world_camera`` poses.
        intrinsics: the camera's full-resolution intrinsics.
        box_lower_world: (3,) lower corner of the target's axis-aligned box (m).
        box_upper_world: (3,) upper corner (m).
        params: ray downsampling and sample step.

    Returns:
        (V,) voxel counts.

    """
    lower, upper = np.asarray(box_lower_world, dtype=float), np.asarray(box_upper_world, dtype=float)
    origins, directions, view_ids = box_rays(views, intrinsics, lower, upper, downsample=params.downsample)
    grid_in, _ = _slab(origins, directions, tsdf.origin_world, tsdf.upper_world)
    box_in, box_out = _slab(origins, directions, lower, upper)
    hit = (box_in <= box_out) & (box_out > 0.0)
    rays, flat = reached_voxels(
        tsdf,
        origins[hit],
        directions[hit],
        np.maximum(grid_in[hit], 0.0),
        box_out[hit],
        step_m=params.step_voxels * tsdf.voxel_size_m,
    )
    centers = tsdf.voxel_centers(np.stack(np.unravel_index(flat, tsdf.shape), axis=1))
    in_box = np.all((centers >= lower) & (centers <= upper), axis=1)
    unknown = ~tsdf.observed.reshape(-1)[flat] | (tsdf.tsdf.reshape(-1)[flat] < 0.0)
    keep = in_box & unknown
    num_voxels = int(np.prod(tsdf.shape))
    keys = np.unique(view_ids[hit][rays[keep]] * num_voxels + flat[keep])
    return np.bincount(keys // num_voxels, minlength=len(views)).astype(np.int64)


def best_view(gains: NDArray[np.int64], *, view_cost: float = GainParams.view_cost) -> int | None:
    """Index of the view of maximal utility ``g_i / sum(g) - c / sum(c)`` (constant cost c), or None
    when there is no view or no gain at all.
    """
    g = np.asarray(gains, dtype=float)
    if g.size == 0 or g.sum() <= 0.0:
        return None
    utility = g / g.sum() - view_cost / (view_cost * g.size)
    return int(np.argmax(utility))
