"""Breyer's baseline: TSDF integration, ray casting, candidate views and information gain."""

from __future__ import annotations

import numpy as np
import pytest

from visograsp_bt.core.transforms import look_at
from visograsp_bt.core.types import CameraIntrinsics, RGBDFrame
from visograsp_bt.planning.information_gain import (
    CandidateParams,
    best_view,
    candidate_views,
    information_gain,
    reached_voxels,
)
from visograsp_bt.planning.tsdf import TsdfParams, TsdfVolume

BOX_LOWER = np.array([-0.04, -0.04, 0.0])
BOX_UPPER = np.array([0.04, 0.04, 0.2])
INTRINSICS = CameraIntrinsics.femto_mega(320, 240)


def _half_observed_volume(surface_x_m: float = -0.04) -> TsdfVolume:
    """A volume seen only from -x: a wall at ``surface_x_m`` (observed in front and within the
    truncation behind it), everything farther behind never observed.
    """
    tsdf = TsdfVolume(np.array([-0.2, -0.2, -0.03]), np.array([0.2, 0.2, 0.3]))
    index = np.stack(np.meshgrid(*(np.arange(n) for n in tsdf.shape), indexing="ij"), axis=-1)
    x = tsdf.voxel_centers(index.reshape(-1, 3))[:, 0].reshape(tsdf.shape)
    trunc = tsdf.params.sdf_trunc_m
    sdf = surface_x_m - x
    observed = sdf >= -trunc
    tsdf.tsdf[:] = np.where(observed, np.clip(sdf / trunc, -1.0, 1.0), 1.0)
    tsdf.weight[:] = observed
    return tsdf


def test_view_facing_the_unobserved_side_gains_more() -> None:
    tsdf = _half_observed_volume()
    seen_side = look_at([-0.4, 0.0, 0.1], [0.0, 0.0, 0.1])
    hidden_side = look_at([0.4, 0.0, 0.1], [0.0, 0.0, 0.1])
    gains = information_gain(tsdf, [seen_side, hidden_side], INTRINSICS, BOX_LOWER, BOX_UPPER)
    assert gains[0] == 0  # every ray stops at the observed wall in front of the box
    assert gains[1] > 100
    assert best_view(gains) == 1


def test_gain_is_bounded_by_the_box_voxels_and_falls_after_observing() -> None:
    empty = TsdfVolume(np.array([-0.2, -0.2, -0.03]), np.array([0.2, 0.2, 0.3]))
    view = look_at([0.4, 0.0, 0.1], [0.0, 0.0, 0.1])
    unseen = information_gain(empty, [view], INTRINSICS, BOX_LOWER, BOX_UPPER)[0]
    box_voxels = np.prod(np.ceil((BOX_UPPER - BOX_LOWER) / empty.voxel_size_m) + 1)
    assert 0 < unseen <= box_voxels
    partly_seen = information_gain(_half_observed_volume(0.0), [view], INTRINSICS, BOX_LOWER, BOX_UPPER)[0]
    assert partly_seen < unseen


def test_ray_stops_at_the_first_observed_sign_change() -> None:
    tsdf = TsdfVolume(np.zeros(3), np.array([0.06, 0.01, 0.01]), params=TsdfParams(voxel_size_m=0.01))
    assert tsdf.shape == (6, 1, 1)
    tsdf.tsdf[:, 0, 0] = [1.0, 0.5, -0.5, 1.0, 1.0, 1.0]
    tsdf.weight[:3, 0, 0] = 1.0  # voxels 0-2 observed (front, front, behind the surface), 3-5 unknown

    def reached(origin_x: float, direction_x: float) -> set[int]:
        origin = np.array([[origin_x, 0.005, 0.005]])
        _, flat = reached_voxels(
            tsdf, origin, np.array([[direction_x, 0.0, 0.0]]), np.zeros(1), np.array([0.06]), step_m=0.005
        )
        return {int(i) for i in np.unravel_index(flat, tsdf.shape)[0]}

    assert reached(0.0, 1.0) == {0, 1}  # blocked where it enters the surface
    assert reached(0.06, -1.0) == {5, 4, 3, 2}  # unknown space never blocks; stops leaving the surface
    tsdf.weight[:] = 0.0
    assert reached(0.0, 1.0) == {0, 1, 2, 3, 4, 5}


def test_integration_marks_front_behind_and_unobserved() -> None:
    tsdf = TsdfVolume(np.array([-0.05, -0.05, -0.1]), np.array([0.05, 0.05, 0.1]))
    K = CameraIntrinsics.femto_mega(160, 120)
    T_world_camera = look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0])  # straight down onto the plane z = 0
    depth = np.full((K.height, K.width), 0.5, dtype=np.float32)
    frame = RGBDFrame(np.zeros((K.height, K.width, 3), np.uint8), depth, K, T_world_camera, 0.0)
    tsdf.integrate(frame)
    assert tsdf.frames_integrated == 1
    column = (tsdf.shape[0] // 2, tsdf.shape[1] // 2)
    z = tsdf.voxel_centers(np.array([[*column, k] for k in range(tsdf.shape[2])]))[:, 2]
    t, w = tsdf.tsdf[column], tsdf.weight[column]
    trunc = tsdf.params.sdf_trunc_m
    assert np.all(w[z > 0.0] == 1.0) and np.all(t[z > 0.0] > 0.0)
    assert np.all(t[z > trunc] == 1.0)
    behind = (z < 0.0) & (z > -trunc + 1e-9)
    assert behind.any() and np.all(w[behind] == 1.0) and np.all(t[behind] < 0.0)
    assert np.all(w[z < -trunc - 1e-9] == 0.0)


def test_candidate_views_on_the_half_sphere() -> None:
    views = candidate_views(BOX_LOWER, BOX_UPPER)
    assert len(views) == 16
    center = 0.5 * (BOX_LOWER + BOX_UPPER)
    radius = 0.1 + CandidateParams.standoff_m
    for T in views:
        offset = T[:3, 3] - center
        assert np.linalg.norm(offset) == pytest.approx(radius)
        assert T[:3, 2] == pytest.approx(-offset / radius)  # optical axis at the centre
    polar = sorted({round(float(np.degrees(np.arccos((T[2, 3] - center[2]) / radius))), 6) for T in views})
    assert polar == pytest.approx([15.0, 30.0])


def test_candidate_views_keep_only_reachable_ones() -> None:
    views = candidate_views(BOX_LOWER, BOX_UPPER, is_reachable=lambda T: bool(T[0, 3] > 1e-6))
    assert len(views) == 6  # azimuths -45, 0, 45 deg on both rings
    assert all(T[0, 3] > 0.0 for T in views)
    assert candidate_views(BOX_LOWER, BOX_UPPER, is_reachable=lambda T: False) == []


def test_best_view_without_gain_is_none() -> None:
    assert best_view(np.zeros(4, dtype=np.int64)) is None
    assert best_view(np.zeros(0, dtype=np.int64)) is None
    assert best_view(np.array([3, 9, 1])) == 1
