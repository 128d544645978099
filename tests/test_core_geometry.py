"""Core geometry: transforms, views, box corners, back-projection against the renderer."""

from __future__ import annotations

import numpy as np

from visograsp_bt.core.transforms import apply, invert, look_at, make_transform, rpy_deg_to_matrix
from visograsp_bt.core.types import (
    CameraIntrinsics,
    OrientedBox,
    approach_directions,
    backproject_pixels,
    flip_bins,
)
from visograsp_bt.core.views import view_on_sphere


def test_invert_round_trip() -> None:
    T_a_b = make_transform(rpy_deg_to_matrix([10, -20, 30]), [0.1, -0.2, 0.3])
    np.testing.assert_allclose(T_a_b @ invert(T_a_b), np.eye(4), atol=1e-12)


def test_look_at_points_optical_axis_at_target() -> None:
    T_world_camera = look_at([0.5, 0.0, 0.5], [0.0, 0.0, 0.0])
    p_camera = apply(invert(T_world_camera), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p_camera[:2], [0.0, 0.0], atol=1e-12)
    assert p_camera[2] > 0
    # image "down" (camera +y) points toward world -z
    assert T_world_camera[2, 1] < 0


def test_view_on_sphere_elevation() -> None:
    T = view_on_sphere([0.0, 0.0, 0.1], 0.4, 45.0, 180.0)
    eye = T[:3, 3]
    assert np.isclose(np.linalg.norm(eye - [0, 0, 0.1]), 0.4)
    assert np.isclose(np.degrees(np.arcsin((eye[2] - 0.1) / 0.4)), 45.0)
    assert eye[0] < 0


def test_box_corners_and_contains() -> None:
    box = OrientedBox(np.array([0.0, 0.0, 0.05]), rpy_deg_to_matrix([0, 0, 45]), np.array([0.2, 0.1, 0.1]))
    assert np.isclose(box.min_z, 0.0) and np.isclose(box.max_z, 0.1)
    assert box.contains(box.corners() * 0.99 + box.center_world * 0.01).all()
    assert not box.contains(np.array([[0.1, 0.0, 0.05]]))[0]  # outside the rotated narrow side


def test_backproject_center_pixel() -> None:
    K = CameraIntrinsics(4, 4, 2.0, 2.0, 2.0, 2.0)
    depth = np.full((4, 4), 1.0, dtype=np.float32)
    depth[0, 0] = np.nan
    mask = np.ones((4, 4), dtype=bool)
    pts = backproject_pixels(depth, K, np.eye(4), mask)
    assert pts.shape == (15, 3)
    np.testing.assert_allclose(pts[:, 2], 1.0)
    # pixel centres sit at u + 0.5: columns map to x = (u + 0.5 - cx) / fx at unit depth
    np.testing.assert_allclose(np.unique(pts[:, 0]), [-0.75, -0.25, 0.25, 0.75])


def test_approach_bins_perpendicular_and_flip() -> None:
    b = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    dirs = approach_directions(b, 19)
    assert dirs.shape == (2, 19, 3)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", dirs, b), 0.0, atol=1e-12)
    np.testing.assert_allclose(dirs[0, 0], [0.0, 0.0, -1.0], atol=1e-12)  # bin 0 approaches from above
    flipped = approach_directions(-b, 19)
    scores = np.arange(19.0)[None, :].repeat(2, axis=0)
    # the same physical approach direction keeps its score after flipping the baseline
    k = 5
    k_flipped = int(np.argmax(flipped[0] @ dirs[0, k]))
    assert flip_bins(scores)[0, k_flipped] == scores[0, k]
