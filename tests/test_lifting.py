"""Lifting masks to 3D and fitting oriented boxes, against analytic ray-cast shapes."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_rgbd import Prim, render

from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.types import CameraIntrinsics, OrientedBox, backproject_pixels
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.perception.box_metrics import box_iou, overlap_of_smaller
from visograsp_bt.perception.lifting import LiftingParams, fit_box, lift_mask, min_area_yaw, voxel_downsample

INTR = CameraIntrinsics.femto_mega(320, 240)
BOX = Prim("jello box", (200, 30, 30), (0.02, -0.03, 0.0), (0.09, 0.06, 0.03), yaw_rad=0.4)
CYL = Prim("cup", (20, 20, 200), (-0.08, 0.06, 0.0), radius=0.04, size=(0.0, 0.0, 0.10))


def test_backprojection_of_a_fronto_parallel_plane_is_exact() -> None:
    depth = np.full((INTR.height, INTR.width), 0.5, dtype=np.float32)
    T = make_transform(t=(0.1, 0.2, 0.3))
    pts = backproject_pixels(depth, INTR, T, np.ones_like(depth, dtype=bool))
    assert np.allclose(pts[:, 2], 0.8)
    # pixel (u, v) has its centre at (u + 0.5, v + 0.5): X = (u + 0.5 - cx) * Z / fx
    grid = pts.reshape(INTR.height, INTR.width, 3)
    assert grid[3, 7, 0] == pytest.approx(0.1 + (7.5 - INTR.cx) * 0.5 / INTR.fx, abs=1e-12)
    assert grid[3, 7, 1] == pytest.approx(0.2 + (3.5 - INTR.cy) * 0.5 / INTR.fy, abs=1e-12)


def test_iou_of_shifted_axis_aligned_boxes_matches_the_analytic_value() -> None:
    a = OrientedBox(np.zeros(3), np.eye(3), np.array([0.1, 0.1, 0.1]))
    b = OrientedBox(np.array([0.05, 0.0, 0.0]), np.eye(3), np.array([0.1, 0.1, 0.1]))
    assert box_iou(a, b) == pytest.approx(1.0 / 3.0, abs=0.01)
    assert box_iou(a, a) == pytest.approx(1.0, abs=1e-9)
    far = OrientedBox(np.array([1.0, 0.0, 0.0]), np.eye(3), np.array([0.1, 0.1, 0.1]))
    assert box_iou(a, far) == 0.0
    small = OrientedBox(np.zeros(3), np.eye(3), np.array([0.02, 0.02, 0.02]))
    assert overlap_of_smaller(a, small) == pytest.approx(1.0)


@pytest.mark.parametrize("prim", [BOX, CYL], ids=["box", "cylinder"])
def test_upright_box_of_one_view_is_close_to_the_truth(prim: Prim) -> None:
    T = view_on_sphere((0.0, 0.0, 0.03), 0.45, 45.0, 200.0)
    frame, seg = render([BOX, CYL], INTR, T)
    params = LiftingParams()
    pts = lift_mask(seg.instance_ids == [BOX, CYL].index(prim), frame.depth_m, INTR, T, params=params)
    box = fit_box(pts, params=params)
    truth = prim.box()
    assert np.linalg.norm(box.center_world - truth.center_world) < 0.01
    assert box_iou(box, truth) > 0.6
    assert box.R_world_box[:, 2] == pytest.approx([0.0, 0.0, 1.0])


def test_upright_fit_recovers_the_yaw_of_a_box_seen_from_one_side() -> None:
    T = view_on_sphere((0.0, 0.0, 0.03), 0.45, 45.0, 150.0)
    frame, seg = render([BOX], INTR, T)
    pts = lift_mask(seg.instance_ids == 0, frame.depth_m, INTR, T, params=LiftingParams())
    yaw = min_area_yaw(pts[:, :2])
    diff = np.mod(yaw - BOX.yaw_rad, np.pi / 2.0)
    assert min(diff, np.pi / 2.0 - diff) < np.radians(4.0)


def test_pca_fit_gives_a_box_around_all_points() -> None:
    rng = np.random.default_rng(0)
    R = make_transform()[:3, :3]
    pts = rng.uniform(-1, 1, size=(2000, 3)) * np.array([0.1, 0.04, 0.02])
    box = fit_box(pts @ R.T, params=LiftingParams(box_fit="pca"))
    assert np.all(box.contains(pts, margin_m=1e-9))
    assert sorted(box.extent_m) == pytest.approx([0.04, 0.08, 0.2], abs=0.005)


def test_flying_pixels_at_mask_edges_are_filtered() -> None:
    T = view_on_sphere((0.0, 0.0, 0.03), 0.45, 45.0, 180.0)
    frame, seg = render([BOX], INTR, T)
    mask = seg.instance_ids == 0
    depth = frame.depth_m.copy()
    grown = np.zeros_like(mask)
    grown[1:, :] |= mask[:-1, :]
    grown[:, 1:] |= mask[:, :-1]
    ring = grown & ~mask
    depth[ring] += 0.25  # a leaked background ring, 25 cm behind the object
    corrupt = mask | ring
    depth[np.nonzero(mask)[0][:20], np.nonzero(mask)[1][:20]] = 0.1  # a few pixels far in front
    pts = lift_mask(corrupt, depth, INTR, T, params=LiftingParams())
    truth = BOX.box()
    assert np.all(truth.contains(pts, margin_m=0.01))
    raw = backproject_pixels(depth, INTR, T, corrupt)
    assert not np.all(truth.contains(raw, margin_m=0.01))


def test_voxel_downsample_keeps_one_point_per_voxel() -> None:
    pts = np.array([[0.0001, 0.0, 0.0], [0.0002, 0.0, 0.0], [0.01, 0.0, 0.0]])
    out = voxel_downsample(pts, 0.005)
    assert len(out) == 2
    assert out[0] == pytest.approx([0.00015, 0.0, 0.0])


def test_veil_filter_drops_flying_pixels_between_object_and_background() -> None:
    from visograsp_bt.perception.lifting import veil_pixels

    depth = np.full((20, 20), 1.0)
    depth[5:15, 5:15] = 0.5  # a square 0.5 m in front of a wall
    depth[5:15, 14] = 0.75  # its right column flies half-way to the wall
    mask = np.zeros((20, 20), dtype=bool)
    mask[5:15, 5:15] = True
    veil = veil_pixels(depth, mask, 0.01)
    assert veil[6:14, 14].all()  # flying column
    assert not veil[6:14, 6:13].any()  # the surface itself
