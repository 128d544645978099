"""AMOV3D: describe -> detect -> segment -> lift -> merge into O' (paper §IV-B, Eq. 1–4).

:meth:`Amov3D.update` processes one RGB-D frame for a target prompt and reports what happened: which
objects were added or merged, which detections were skipped and why, whether the target is in view
now, and the time spent per stage. Occlusion reasoning (:meth:`Amov3D.find_occluder`,
:meth:`Amov3D.removal_order`) asks the VLM about O' with the pixels visible in the latest view.

A backend that needs the whole frame (the geometric backend uses depth) implements
:class:`~visograsp_bt.perception.interfaces.FrameObserver`; ``update`` hands it the frame first, once
per backend instance even when one instance plays several roles.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

from visograsp_bt.core.types import RGBDFrame, SceneObject
from visograsp_bt.perception.interfaces import (
    Detector,
    FrameObserver,
    InstanceMask,
    ObjectDescription,
    OccluderAnswer,
    RemovalOrder,
    Segmenter,
    VisionLanguageModel,
)
from visograsp_bt.perception.lifting import LiftingParams, lift_mask
from visograsp_bt.perception.object_list import MergeResult, ObjectList, ObjectListParams, Observation


class SkipReason(enum.StrEnum):
    """Why a detection did not reach O'."""

    EMPTY_MASK = "empty mask"
    NAN_DEPTH = "mask has only NaN depth"
    NO_VALID_DEPTH = "mask has no valid depth"
    TOO_FEW_POINTS = "too few points after filtering"


@dataclass(frozen=True)
class Amov3DParams:
    """Tuning of the pipeline.

    Attributes:
        lifting: mask lifting and box fitting.
        object_list: association, votes and memory of O'.
        target_min_similarity: an object detected now is the target when O' names it this well.

    """

    lifting: LiftingParams = field(default_factory=LiftingParams)
    object_list: ObjectListParams = field(default_factory=ObjectListParams)
    target_min_similarity: float = 0.6


@dataclass(frozen=True)
class SkippedDetection:
    """A detection that was dropped, with its label, the reason and a detail for logs."""

    label: str
    reason: SkipReason
    detail: str = ""


@dataclass(frozen=True)
class PerceptionUpdate:
    """What one :meth:`Amov3D.update` did.

    Attributes:
        seq: the frame's sequence number.
        stamp_s: the frame's time stamp.
        descriptions: what the VLM listed (Eq. 1).
        added: ids of objects new to O'.
        merged: ids of known objects that were refined.
        skipped: detections that did not reach O', with reasons.
        target_id: id in O' of the target (seen now or earlier), None if unknown.
        target_visible: whether the target was detected in this frame.
        visible_px: object id -> mask pixels in this frame (objects detected now).
        timings_s: stage name ("observe", "describe", "detect", "segment", "lift", "merge") -> seconds.
        absorbed: ids of O' fused into another object in this frame (duplicate id -> surviving id);
            a caller holding an absorbed id (e.g. the current grasp target) should switch to the survivor.

    """

    seq: int
    stamp_s: float
    descriptions: tuple[ObjectDescription, ...]
    added: tuple[int, ...]
    merged: tuple[int, ...]
    skipped: tuple[SkippedDetection, ...]
    target_id: int | None
    target_visible: bool
    visible_px: dict[int, int]
    timings_s: dict[str, float]
    absorbed: dict[int, int] = field(default_factory=dict)


class Amov3D:
    """The perception pipeline around a VLM, a detector and a segmenter (any backends)."""

    def __init__(
        self,
        vlm: VisionLanguageModel,
        detector: Detector,
        segmenter: Segmenter,
        params: Amov3DParams | None = None,
    ) -> None:
        self.vlm = vlm
        self.detector = detector
        self.segmenter = segmenter
        self.params = params or Amov3DParams()
        self.objects = ObjectList(params=self.params.object_list)
        self._last_image: np.ndarray | None = None
        self._last_visible_px: dict[int, int] = {}

    def update(self, frame: RGBDFrame, target: str) -> PerceptionUpdate:
        """Run the pipeline on one frame and merge the results into O' (Eq. 1–4).

        Args:
            frame: aligned RGB-D frame with intrinsics and camera pose.
            target: the target prompt, e.g. "red cup".

        Returns:
            The :class:`PerceptionUpdate` of this frame.

        """
        timings: dict[str, float] = {}
        clock = time.perf_counter()

        def lap(stage: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            timings[stage] = now - clock
            clock = now

        backends = {id(b): b for b in (self.vlm, self.detector, self.segmenter)}
        for backend in backends.values():
            if isinstance(backend, FrameObserver):
                backend.observe(frame)
        lap("observe")
        descriptions = self.vlm.describe(frame.color, target)
        lap("describe")
        detections = self.detector.detect(frame.color, descriptions) if descriptions else []
        lap("detect")
        masks = self.segmenter.segment(frame.color, detections) if detections else []
        lap("segment")
        observations, skipped = self._lift(masks, frame)
        lap("lift")
        absorbed_before = set(self.objects.absorbed)
        results = self.objects.integrate(observations, frame.stamp_s)
        lap("merge")

        visible = {r.object_id: o.visible_px for r, o in zip(results, observations, strict=True)}
        self._last_image = frame.color
        self._last_visible_px = visible
        target_now = self._target_in(results, target)
        known = self.objects.find_target(target)
        target_id = target_now if target_now is not None else (known.object_id if known else None)
        return PerceptionUpdate(
            seq=frame.seq,
            stamp_s=frame.stamp_s,
            descriptions=tuple(descriptions),
            added=tuple(r.object_id for r in results if not r.merged),
            merged=tuple(r.object_id for r in results if r.merged),
            skipped=tuple(skipped),
            target_id=target_id,
            target_visible=target_now is not None,
            visible_px=visible,
            timings_s=timings,
            absorbed={k: v for k, v in self.objects.absorbed.items() if k not in absorbed_before},
        )

    def find_occluder(self, target: str) -> OccluderAnswer:
        """Ask the VLM which object of O' most likely hides ``target`` (with the latest image)."""
        image = self._image()
        return self.vlm.find_occluder(image, target, self.objects.known_objects(self._last_visible_px))

    def removal_order(self, target: str) -> RemovalOrder:
        """Ask the VLM in which order to remove objects of O' to reach ``target``."""
        image = self._image()
        return self.vlm.removal_order(image, target, self.objects.known_objects(self._last_visible_px))

    def find_object(self, label: str) -> SceneObject | None:
        """The object of O' that best matches ``label`` (fuzzy, attribute-aware), or None."""
        return self.objects.find_target(label)

    def remove(self, object_id: int) -> bool:
        """Take an object that was grasped away out of O'."""
        self._last_visible_px.pop(object_id, None)
        return self.objects.remove(object_id)

    def _image(self) -> np.ndarray:
        return self._last_image if self._last_image is not None else np.zeros((1, 1, 3), dtype=np.uint8)

    def _lift(
        self, masks: list[InstanceMask], frame: RGBDFrame
    ) -> tuple[list[Observation], list[SkippedDetection]]:
        observations: list[Observation] = []
        skipped: list[SkippedDetection] = []
        lp = self.params.lifting
        for im in masks:
            label = im.detection.description.label
            n_px = int(im.mask.sum())
            if n_px == 0:
                skipped.append(SkippedDetection(label, SkipReason.EMPTY_MASK))
                continue
            d = frame.depth_m[im.mask]
            if np.all(np.isnan(d)):
                skipped.append(SkippedDetection(label, SkipReason.NAN_DEPTH, f"{n_px} px"))
                continue
            if not np.any(np.isfinite(d) & (d > 0)):
                skipped.append(SkippedDetection(label, SkipReason.NO_VALID_DEPTH, f"{n_px} px"))
                continue
            pts = lift_mask(im.mask, frame.depth_m, frame.intrinsics, frame.T_world_camera, params=lp)
            if len(pts) < lp.min_points:
                skipped.append(
                    SkippedDetection(label, SkipReason.TOO_FEW_POINTS, f"{len(pts)} < {lp.min_points}")
                )
                continue
            observations.append(Observation(im.detection.description, pts, im.detection.score, n_px))
        return observations, skipped

    def _target_in(self, results: list[MergeResult], target: str) -> int | None:
        """Id of the object detected in this frame that O' names the target, or None.

        This frame's naming counts only as one more vote (O's target evidence): a look-alike named as the
        target once is not the target.
        """
        best: tuple[float, int] | None = None
        for r in results:
            s = self.objects.target_similarity(target, r.object_id)
            if s >= self.params.target_min_similarity and (best is None or s > best[0]):
                best = (s, r.object_id)
        return best[1] if best else None
