"""Model-free backend: RANSAC table plane, clustering, colour names, and AMOV3D on top of it."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_rgbd import Prim, render

from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.perception.amov3d import Amov3D
from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
from visograsp_bt.perception.geometric import (
    GeometricParams,
    GeometricPerception,
    color_name,
    fit_table_plane,
)

INTR = CameraIntrinsics.femto_mega(320, 240)
SCENE = [
    Prim("jello box", (200, 30, 30), (0.02, -0.05, 0.0), (0.09, 0.06, 0.04), yaw_rad=0.4),
    Prim("cup", (20, 20, 200), (-0.1, 0.08, 0.0), radius=0.04, size=(0, 0, 0.1)),
    Prim("can", (30, 160, 40), (0.12, 0.1, 0.0), radius=0.035, size=(0, 0, 0.12)),
]


@pytest.mark.parametrize(
    ("rgb", "name"),
    [
        ((200, 30, 30), "red"),
        ((20, 20, 200), "blue"),
        ((30, 160, 40), "green"),
        ((240, 230, 40), "yellow"),
        ((250, 250, 250), "white"),
        ((20, 20, 20), "black"),
        ((128, 128, 128), "gray"),
        ((255, 140, 0), "orange"),
    ],
)
def test_color_names(rgb: tuple[int, int, int], name: str) -> None:
    assert color_name(np.array(rgb, dtype=float)) == name


def test_ransac_finds_a_tilted_table_plane_among_outliers() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.3, 0.3, size=(3000, 2))
    plane = np.column_stack([xy, 0.1 * xy[:, 0] + 0.02])
    clutter = rng.uniform([-0.1, -0.1, 0.05], [0.1, 0.1, 0.2], size=(800, 3))
    n, d = fit_table_plane(np.vstack([plane, clutter]), params=GeometricParams())
    truth = np.array([-0.1, 0.0, 1.0]) / np.linalg.norm([-0.1, 0.0, 1.0])
    assert n == pytest.approx(truth, abs=1e-3)
    assert -d / n[2] == pytest.approx(0.02, abs=1e-3)


def test_clusters_are_the_objects_with_colour_labels() -> None:
    frame, seg = render(SCENE, INTR, view_on_sphere((0.0, 0.0, 0.03), 0.5, 45.0, 180.0))
    g = GeometricPerception()
    g.observe(frame)
    assert sorted(c.description.label for c in g.clusters) == ["blue object", "green object", "red object"]
    for c in g.clusters:
        ids, counts = np.unique(seg.instance_ids[c.mask], return_counts=True)
        assert counts.max() / counts.sum() > 0.97  # each cluster is one object
    descs = g.describe(frame.color, "blue cup")
    assert descs[0].label == "blue object"
    masks = g.segment(frame.color, g.detect(frame.color, descs))
    assert len(masks) == 3 and all(m.mask.sum() > 0 for m in masks)


def test_amov3d_runs_on_the_geometric_backend_alone() -> None:
    amov = build_amov3d(PerceptionConfig(vlm="geometric", detector="geometric", segmenter="geometric"))
    assert isinstance(amov, Amov3D)
    for k, az in enumerate((180.0, 140.0, 220.0)):
        frame, _ = render(SCENE, INTR, view_on_sphere((0.0, 0.0, 0.03), 0.5, 45.0, az), seq=k)
        update = amov.update(frame, "blue cup")
    assert update.target_visible
    assert len(amov.objects) == 3
    cup = amov.find_object("blue cup")
    assert np.linalg.norm(cup.box.center_world - SCENE[1].box().center_world) < 0.015


def test_no_table_means_no_objects() -> None:
    frame, _ = render([], INTR, view_on_sphere((0.0, 0.0, 0.03), 0.5, 45.0, 180.0), table=False)
    g = GeometricPerception()
    g.observe(frame)
    assert g.clusters == []
