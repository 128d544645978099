"""The renderer's depth and projection agree with back-projection (the camera model is consistent)."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from drivers.pybullet.rendering import RenderSettings, render
from visograsp_bt.core.types import CameraIntrinsics, backproject_pixels
from visograsp_bt.core.views import view_on_sphere


def test_rendered_box_backprojects_to_its_extent() -> None:
    client = pb.connect(pb.DIRECT)
    try:
        half = [0.05, 0.03, 0.04]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=[1, 0, 0, 1], physicsClientId=client
        )
        body = pb.createMultiBody(0.1, col, vis, basePosition=[0.1, 0.05, 0.04], physicsClientId=client)
        K = CameraIntrinsics.femto_mega(320, 240)
        T_world_camera = view_on_sphere([0, 0, 0], 0.5, 45, 180)
        color, depth_m, ids = render(client, T_world_camera, K, RenderSettings())
        assert color.shape == (240, 320, 3) and depth_m.shape == (240, 320)
        pts = backproject_pixels(depth_m, K, T_world_camera, ids == body)
        assert len(pts) > 500
        np.testing.assert_allclose(pts.min(axis=0), [0.05, 0.02, 0.0], atol=4e-3)
        np.testing.assert_allclose(pts.max(axis=0), [0.15, 0.08, 0.08], atol=4e-3)
        assert (ids == -1).any()
    finally:
        pb.disconnect(client)
