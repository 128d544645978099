"""Simulated VLM/detector/segmenter: only visible objects, degradations, and the AMOV3D pipeline on top."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_rgbd import Prim, render

from drivers.pybullet.depth_noise import EdgeArtifactParams, add_edge_artifacts
from visograsp_bt.core.types import CameraIntrinsics, InstanceSegmentation
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.perception.amov3d import Amov3D, SkipReason
from visograsp_bt.perception.box_metrics import box_iou
from visograsp_bt.perception.interfaces import Detection2D, InstanceMask, KnownObject, ObjectDescription
from visograsp_bt.perception.simulated import SimulatedParams, simulated_backends

INTR = CameraIntrinsics.femto_mega(320, 240)
CAN = Prim("pringles can", (200, 20, 20), (0.10, 0.08, 0.0), radius=0.037, size=(0, 0, 0.2), color_name="red")
CUP = Prim("cup", (20, 20, 200), (-0.08, 0.06, 0.0), radius=0.04, size=(0, 0, 0.1), color_name="blue")
BOX = Prim("jello box", (200, 30, 30), (0.02, -0.03, 0.0), (0.09, 0.06, 0.03), yaw_rad=0.4, color_name="red")
HIDDEN = Prim("baseball", (250, 250, 250), (0.30, 0.0, 0.0), (0.03, 0.03, 0.03), color_name="white")
WALL = Prim("cereal box", (230, 200, 30), (0.22, 0.0, 0.0), (0.03, 0.25, 0.25), color_name="yellow")
SCENE = [CAN, CUP, BOX, HIDDEN, WALL]


class Holder:
    """A mutable segmentation source, like the sim camera's last_segmentation."""

    def __init__(self) -> None:
        self.seg: InstanceSegmentation | None = None

    def __call__(self) -> InstanceSegmentation:
        assert self.seg is not None
        return self.seg


def view(azimuth_deg: float, seq: int = 0, holder: Holder | None = None):  # noqa: ANN201
    T = view_on_sphere((0.0, 0.0, 0.03), 0.5, 45.0, azimuth_deg)
    frame, seg = render(SCENE, INTR, T, seq=seq)
    if holder is not None:
        holder.seg = seg
    return frame, seg


def test_hidden_objects_are_never_named_or_detected() -> None:
    holder = Holder()
    _, seg = view(180.0, holder=holder)  # from -x: the wall hides the baseball behind it
    assert int((seg.instance_ids == SCENE.index(HIDDEN)).sum()) == 0
    vlm, det, segm = simulated_backends(holder)
    labels = [d.label for d in vlm.describe(np.zeros(1), "baseball")]
    assert "baseball" not in labels and {"pringles can", "cup", "jello box", "cereal box"} <= set(labels)
    boxes = det.detect(
        np.zeros(1), [ObjectDescription("baseball", "white")] + vlm.describe(np.zeros(1), "cup")
    )
    assert all(b.description.label != "baseball" for b in boxes)


def test_detector_reports_only_objects_above_the_pixel_threshold() -> None:
    holder = Holder()
    _, seg = view(180.0, holder=holder)
    counts = {i: int((seg.instance_ids == i).sum()) for i in range(len(SCENE))}
    threshold = sorted(c for c in counts.values() if c > 0)[1]  # drops the smallest visible one
    vlm, det, _ = simulated_backends(holder, params=SimulatedParams(min_visible_px=threshold))
    named = {d.label for d in vlm.describe(np.zeros(1), "cup")}
    expected = {SCENE[i].label for i, c in counts.items() if c >= threshold}
    assert named == expected
    found = det.detect(np.zeros(1), [ObjectDescription(p.label, p.color_name) for p in SCENE])
    assert {d.description.label for d in found} == expected


def test_target_is_listed_first_and_label_confusion_is_seeded() -> None:
    holder = Holder()
    view(180.0, seq=3, holder=holder)
    params = SimulatedParams(label_confusions={"pringles can": "red can"}, confusion_probability=1.0)
    vlm, det, segm = simulated_backends(holder, params=params)
    descs = vlm.describe(np.zeros(1), "cup")
    assert descs[0].label == "cup"
    assert "red can" in [d.label for d in descs] and "pringles can" not in [d.label for d in descs]
    # the detector knows what the VLM meant and the segmenter returns that instance's mask
    [d] = det.detect(np.zeros(1), [next(x for x in descs if x.label == "red can")])
    [m] = segm.segment(np.zeros(1), [d])
    assert np.array_equal(m.mask, holder().instance_ids == SCENE.index(CAN))
    again = simulated_backends(
        holder,
        params=SimulatedParams(label_confusions={"pringles can": "red can"}, confusion_probability=0.5),
    )[0]
    assert again.describe(np.zeros(1), "cup") == again.describe(np.zeros(1), "cup")


def test_missed_small_masks_and_erosion() -> None:
    holder = Holder()
    _, seg = view(180.0, holder=holder)
    params = SimulatedParams(small_mask_px=10**6, miss_small_probability=1.0)
    vlm, det, _ = simulated_backends(holder, params=params)
    assert det.detect(np.zeros(1), vlm.describe(np.zeros(1), "cup")) == []
    vlm, det, segm = simulated_backends(holder, params=SimulatedParams(erode_px=2))
    dets = det.detect(np.zeros(1), vlm.describe(np.zeros(1), "cup"))
    masks = segm.segment(np.zeros(1), dets)
    full = {
        d.description.label: int(
            (seg.instance_ids == [p.label for p in SCENE].index(d.description.label)).sum()
        )
        for d in dets
    }
    assert all(0 < m.mask.sum() < full[m.detection.description.label] for m in masks)


def test_vlm_reasoning_names_only_visible_objects() -> None:
    holder = Holder()
    view(180.0, holder=holder)
    vlm, _, _ = simulated_backends(holder)
    known = [
        KnownObject(
            "cup", "blue", (-0.08, 0.06, 0.05), (0.08, 0.08, 0.1), 0.1, visible_px=0, is_container=True
        ),
        KnownObject("cereal box", "yellow", (0.22, 0.0, 0.125), (0.03, 0.25, 0.25), 0.25, visible_px=900),
        KnownObject("jello box", "red", (0.02, -0.03, 0.015), (0.09, 0.06, 0.03), 0.03, visible_px=300),
    ]
    answer = vlm.find_occluder(np.zeros(1), "baseball", known)
    assert answer.occluder_label in {"cereal box", "jello box"}
    order = vlm.removal_order(np.zeros(1), "baseball", known)
    # a ranking of the visible candidates, the presumed occluder first (nothing rests on it)
    assert "cup" not in order.labels and order.labels[0] == answer.occluder_label


def test_pipeline_merges_five_views_within_the_issue_target() -> None:
    holder = Holder()
    vlm, det, segm = simulated_backends(holder)
    amov = Amov3D(vlm, det, segm)
    for k, az in enumerate((180.0, 140.0, 220.0, 100.0, 260.0)):
        frame, _ = view(az, seq=k, holder=holder)
        update = amov.update(frame, "cup")
        # the first naming is one vote; the target is confirmed from the second frame on
        assert update.target_visible == (k > 0) and (update.target_id is not None) == (k > 0)
        assert set(update.timings_s) == {"observe", "describe", "detect", "segment", "lift", "merge"}
    objs = amov.objects.objects()
    assert {o.label for o in objs} == {"pringles can", "cup", "jello box", "cereal box"}
    for o in objs:
        truth = next(p for p in SCENE if p.label == o.label).box()
        assert np.linalg.norm(o.box.center_world - truth.center_world) <= 0.015, o.label
        assert box_iou(o.box, truth) >= 0.5, o.label
    assert amov.find_occluder("baseball").occluder_label in {o.label for o in objs}


class _FixedMasks:
    def __init__(self, masks: list[InstanceMask]) -> None:
        self.masks = masks

    def describe(self, image, target):  # noqa: ANN001, ANN201
        return [m.detection.description for m in self.masks]

    def detect(self, image, descriptions):  # noqa: ANN001, ANN201
        return [m.detection for m in self.masks]

    def segment(self, image, detections):  # noqa: ANN001, ANN201
        return self.masks


def test_pipeline_skips_bad_masks_with_reasons() -> None:
    frame, seg = view(180.0)
    depth = frame.depth_m.copy()
    nan_mask = seg.instance_ids == SCENE.index(CUP)
    zero_mask = seg.instance_ids == SCENE.index(BOX)
    depth[nan_mask] = np.nan
    depth[zero_mask] = 0.0
    tiny = np.zeros_like(nan_mask)
    tiny[
        np.nonzero(seg.instance_ids == SCENE.index(CAN))[0][0],
        np.nonzero(seg.instance_ids == SCENE.index(CAN))[1][0],
    ] = True

    def mk(label: str, mask: np.ndarray) -> InstanceMask:
        return InstanceMask(Detection2D((0, 0, 1, 1), 1.0, ObjectDescription(label)), mask)

    fake = _FixedMasks(
        [mk("empty", np.zeros_like(tiny)), mk("nan", nan_mask), mk("zero", zero_mask), mk("tiny", tiny)]
    )
    amov = Amov3D(fake, fake, fake)
    from dataclasses import replace

    update = amov.update(replace(frame, depth_m=depth), "cup")
    reasons = {s.label: s.reason for s in update.skipped}
    assert reasons == {
        "empty": SkipReason.EMPTY_MASK,
        "nan": SkipReason.NAN_DEPTH,
        "zero": SkipReason.NO_VALID_DEPTH,
        "tiny": SkipReason.TOO_FEW_POINTS,
    }
    assert update.added == () and not update.target_visible and len(amov.objects) == 0


def test_edge_artifacts_are_seeded_and_only_touch_edges() -> None:
    frame, _ = view(180.0)
    a = add_edge_artifacts(frame, params=EdgeArtifactParams(), rng=np.random.default_rng(1))
    b = add_edge_artifacts(frame, params=EdgeArtifactParams(), rng=np.random.default_rng(1))
    assert np.array_equal(a.depth_m, b.depth_m)
    assert np.all(a.depth_m[frame.depth_m == 0] == 0)
    valid = (a.depth_m > 0) & (frame.depth_m > 0)
    err = np.abs(a.depth_m[valid] - frame.depth_m[valid])
    assert np.median(err) == 0.0 and err.max() > 0.02  # flying pixels at edges, interiors untouched


def test_build_amov3d_defaults_to_simulated_backends_without_transformers() -> None:
    import subprocess
    import sys

    from visograsp_bt.errors import UserInputError
    from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
    from visograsp_bt.perception.simulated import SimulatedDetector, SimulatedVLM

    holder = Holder()
    amov = build_amov3d(PerceptionConfig(), segmentation_source=holder)
    assert isinstance(amov.vlm, SimulatedVLM) and isinstance(amov.detector, SimulatedDetector)
    code = (
        "import sys; from visograsp_bt.perception.config import PerceptionConfig, build_amov3d; "
        "build_amov3d(PerceptionConfig(), segmentation_source=lambda: None); "
        "print('transformers' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
    with pytest.raises(UserInputError, match="segmentation source"):
        build_amov3d(PerceptionConfig())
    with pytest.raises(UserInputError, match="not one of"):
        PerceptionConfig(vlm="gpt")  # type: ignore[arg-type]
    with pytest.raises(UserInputError, match="grounding_dino_dir"):
        PerceptionConfig(detector="transformers")
    with pytest.raises(UserInputError, match="unknown key"):
        PerceptionConfig.from_dict({"vlm": "simulated", "detektor": "x"})
