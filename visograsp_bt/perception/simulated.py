"""Embedded-default stand-ins for the VLM, detector and segmenter, fed by the renderer's segmentation.

They see only what is visible in the current frame: an instance counts as visible when it covers at
least ``min_visible_px`` pixels of the latest :class:`~visograsp_bt.core.types.InstanceSegmentation`
(from the sim camera's ``last_segmentation``). Nothing hidden is ever named. Degradations emulate real
model errors, all drawn from an RNG seeded by ``(seed, frame seq, instance id)``, so the VLM and the
detector agree on the same confusion in a frame, and runs repeat exactly:

* label confusion: ``label_confusions`` maps a true label to what the VLM says instead ("pringles can"
  -> "red can"), with ``confusion_probability`` per instance and frame;
* look-alike confusion: with ``lookalike_probability`` per instance and frame, an instance is named
  (label and colour) as another visible instance of the same noun (the last word: "red cup" for a
  "blue cup");
* missed small masks: the detector misses instances under ``small_mask_px`` pixels with
  ``miss_small_probability``;
* eroded masks: the segmenter erodes every mask by ``erode_px``.

The VLM's reasoning answers come from :mod:`~visograsp_bt.perception.occlusion_reasoning` over the
object list it is given, restricted to objects visible now. The depth sensor's own errors (noise,
flying pixels at object edges) belong to the simulated camera (:mod:`drivers.pybullet.depth_noise`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from visograsp_bt.core.types import InstanceSegmentation
from visograsp_bt.perception.box_metrics import box_iou_2d
from visograsp_bt.perception.interfaces import (
    Detection2D,
    InstanceMask,
    KnownObject,
    ObjectDescription,
    OccluderAnswer,
    RemovalOrder,
)
from visograsp_bt.perception.labels import query_similarity
from visograsp_bt.perception.occlusion_reasoning import ReasoningParams, find_occluder, removal_order

SegmentationSource = Callable[[], InstanceSegmentation]
"""Returns the segmentation of the latest camera frame (``SimCamera.last_segmentation``)."""

SOURCE_NAME = "simulated"

NEIGHBOUR_GAP_PX = 2
"""Masks closer than this (px) touch, for the "next to" relation."""


@dataclass(frozen=True)
class SimulatedParams:
    """Visibility and degradation settings of the simulated backends.

    Attributes:
        min_visible_px: fewer pixels than this and an instance is not visible.
        small_mask_px: instances below this many pixels may be missed by the detector.
        miss_small_probability: probability of missing such a small instance.
        erode_px: erosion of the segmenter's masks (px).
        label_confusions: true label -> the label the VLM says instead.
        confusion_probability: probability that a confusable instance is misnamed in a frame.
        lookalike_probability: probability that an instance is named as a visible look-alike (same
            noun) in a frame, when there is one.
        match_min_similarity: detector: minimum label similarity between a prompt and an instance.
        box_min_iou: segmenter: minimum 2D box IoU between a detection and an instance.
        seed: RNG seed of all degradations.
        reasoning: thresholds of the occlusion reasoner.

    """

    min_visible_px: int = 50
    small_mask_px: int = 0
    miss_small_probability: float = 0.0
    erode_px: int = 0
    label_confusions: Mapping[str, str] = field(default_factory=dict)
    confusion_probability: float = 0.0
    lookalike_probability: float = 0.0
    match_min_similarity: float = 0.55
    box_min_iou: float = 0.5
    seed: int = 0
    reasoning: ReasoningParams = field(default_factory=ReasoningParams)


@dataclass(frozen=True)
class VisibleInstance:
    """One visible instance of the current segmentation."""

    instance_id: int
    mask: NDArray[np.bool_]
    pixels: int
    box_xyxy: tuple[float, float, float, float]
    description: ObjectDescription
    true_label: str


def _rng(params: SimulatedParams, seq: int, instance_id: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([params.seed, seq, instance_id, stream])


@dataclass(frozen=True)
class _InstanceGeometry:
    """Mask, size and image box of one visible instance (shared, read-only mask)."""

    instance_id: int
    mask: NDArray[np.bool_]
    pixels: int
    box_xyxy: tuple[float, float, float, float]


_last_geometry: list[tuple[InstanceSegmentation, int, tuple[_InstanceGeometry, ...]]] = []
"""Memo of :func:`_instance_geometry` for the latest segmentation (the VLM, detector and segmenter of a
frame all ask for the same one)."""


def _instance_geometry(seg: InstanceSegmentation, min_visible_px: int) -> tuple[_InstanceGeometry, ...]:
    """Instances with at least ``min_visible_px`` pixels, largest first (ties: lower id); memoised."""
    if _last_geometry and _last_geometry[0][0] is seg and _last_geometry[0][1] == min_visible_px:
        return _last_geometry[0][2]
    counts = np.bincount(seg.instance_ids[seg.instance_ids >= 0])
    kept = [
        (int(i), int(counts[i]))
        for i in np.flatnonzero(counts)
        if counts[i] >= min_visible_px and int(i) in seg.metadata
    ]
    kept.sort(key=lambda ic: (-ic[1], ic[0]))
    out = []
    for i, c in kept:
        mask = seg.instance_ids == i
        mask.flags.writeable = False
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        box = (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
        out.append(_InstanceGeometry(i, mask, c, box))
    _last_geometry[:] = [(seg, min_visible_px, tuple(out))]
    return tuple(out)


def _neighbour(instance: _InstanceGeometry, instances: Sequence[_InstanceGeometry]) -> int | None:
    """The visible instance with the longest shared mask border with ``instance``, None if none touches.

    The dilation runs on the instance's box grown by ``NEIGHBOUR_GAP_PX`` (all it can reach).
    """
    x0, y0, x1, y1 = (int(c) for c in instance.box_xyxy)
    window = (
        slice(max(y0 - NEIGHBOUR_GAP_PX, 0), y1 + NEIGHBOUR_GAP_PX),
        slice(max(x0 - NEIGHBOUR_GAP_PX, 0), x1 + NEIGHBOUR_GAP_PX),
    )
    grown = ndimage.binary_dilation(instance.mask[window], iterations=NEIGHBOUR_GAP_PX)
    contact = {
        g.instance_id: int(np.count_nonzero(grown & g.mask[window]))
        for g in instances
        if g.instance_id != instance.instance_id
    }
    best = max(contact.items(), key=lambda kv: (kv[1], -kv[0]), default=(None, 0))
    return best[0] if best[1] > 0 else None


def _lookalike(instance_id: int, labels: Mapping[int, str], seq: int, params: SimulatedParams) -> int | None:
    """The visible instance this one is mistaken for in frame ``seq`` (same noun), or None."""
    noun = labels[instance_id].rsplit(" ", 1)[-1]
    alikes = sorted(j for j, label in labels.items() if j != instance_id and label.rsplit(" ", 1)[-1] == noun)
    rng = _rng(params, seq, instance_id, 2)
    if not alikes or rng.random() >= params.lookalike_probability:
        return None
    return alikes[int(rng.integers(len(alikes)))]


def visible_instances(
    seg: InstanceSegmentation, params: SimulatedParams, *, relations: bool = False
) -> list[VisibleInstance]:
    """Instances with at least ``min_visible_px`` pixels, largest first, with the VLM's (confused) naming.

    The "next to X" relation costs a mask dilation per instance, so it is filled in only on request.
    The masks are read-only and shared between calls for the same segmentation.
    """
    instances = _instance_geometry(seg, params.min_visible_px)
    labels = {g.instance_id: seg.metadata[g.instance_id].get("label", "object") for g in instances}
    out = []
    for g in instances:
        i = g.instance_id
        meta = seg.metadata[i]
        said = labels[i]
        wrong = params.label_confusions.get(said)
        if wrong is not None and _rng(params, seg.seq, i, 0).random() < params.confusion_probability:
            said = wrong
        elif params.lookalike_probability > 0.0:
            alike = _lookalike(i, labels, seg.seq, params)
            if alike is not None:
                meta, said = seg.metadata[alike], labels[alike]
        nb = _neighbour(g, instances) if relations else None
        rel = f"next to {labels[nb]}" if nb is not None else ""
        desc = ObjectDescription(said, meta.get("color", "unknown"), meta.get("pattern", "plain"), rel)
        out.append(VisibleInstance(i, g.mask, g.pixels, g.box_xyxy, desc, labels[i]))
    return out


class SimulatedVLM:
    """Names the visible instances (target first) and reasons over the visible part of O'."""

    def __init__(self, source: SegmentationSource, *, params: SimulatedParams | None = None) -> None:
        self.source = source
        self.params = params or SimulatedParams()

    def describe(self, image: NDArray[np.uint8], target: str) -> list[ObjectDescription]:
        """Visible objects as (label, colour, pattern, relation); the best target match first."""
        descs = [v.description for v in visible_instances(self.source(), self.params, relations=True)]
        scores = [query_similarity(target, d.prompt()) for d in descs]
        if descs and max(scores) >= self.params.match_min_similarity:
            first = int(np.argmax(scores))
            descs.insert(0, descs.pop(first))
        return descs

    def find_occluder(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> OccluderAnswer:
        """MoRE vote among the objects visible now (never a hidden one)."""
        return find_occluder(
            target, self._visible(target, objects), params=self.params.reasoning, source=SOURCE_NAME
        )

    def removal_order(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> RemovalOrder:
        """Heuristic removal order among the objects visible now."""
        return removal_order(
            target, self._visible(target, objects), params=self.params.reasoning, source=SOURCE_NAME
        )

    def _visible(self, target: str, objects: Sequence[KnownObject]) -> list[KnownObject]:
        """Objects visible now, plus the target's last known entry if it is out of sight.

        The target entry is never a candidate (the reasoner recognises it by label); it only tells the
        spatial expert where the target was last seen.
        """
        visible = [o for o in objects if o.visible_px >= self.params.min_visible_px]
        hidden = [o for o in objects if o.visible_px < self.params.min_visible_px]
        match = self.params.reasoning.target_match
        scored = [(query_similarity(target, f"{o.color} {o.label}"), i) for i, o in enumerate(hidden)]
        best = max(scored, default=(0.0, -1))
        return visible + ([hidden[best[1]]] if best[0] >= match else [])


class SimulatedDetector:
    """A perfect open-vocabulary detector over the visible instances, optionally missing small ones."""

    def __init__(self, source: SegmentationSource, *, params: SimulatedParams | None = None) -> None:
        self.source = source
        self.params = params or SimulatedParams()

    def detect(
        self, image: NDArray[np.uint8], descriptions: Sequence[ObjectDescription]
    ) -> list[Detection2D]:
        """Return at most one box per description.

        Descriptions and visible instances are paired greedily by match score (an exact description
        first, then label similarity), so a prompt never takes an instance that another prompt names
        exactly.
        """
        seg = self.source()
        p = self.params
        pool = [
            v
            for v in visible_instances(seg, p)
            if not (
                v.pixels < p.small_mask_px
                and _rng(p, seg.seq, v.instance_id, 1).random() < p.miss_small_probability
            )
        ]
        pairs = []
        for i, d in enumerate(descriptions):
            for v in pool:
                said = v.description
                exact = (said.label, said.color, said.pattern) == (d.label, d.color, d.pattern)
                score = 1.0 if exact else query_similarity(d.prompt(), said.prompt())
                if score >= p.match_min_similarity:
                    pairs.append((score, v.pixels, i, v))
        pairs.sort(key=lambda t: (-t[0], -t[1], t[2]))
        chosen: dict[int, tuple[float, VisibleInstance]] = {}
        used: set[int] = set()
        for score, _, i, v in pairs:
            if i not in chosen and v.instance_id not in used:
                chosen[i] = (score, v)
                used.add(v.instance_id)
        return [
            Detection2D(chosen[i][1].box_xyxy, float(chosen[i][0]), d)
            for i, d in enumerate(descriptions)
            if i in chosen
        ]


class SimulatedSegmenter:
    """Box-prompted masks from the segmentation buffer: the instance that best fills the box."""

    def __init__(self, source: SegmentationSource, *, params: SimulatedParams | None = None) -> None:
        self.source = source
        self.params = params or SimulatedParams()

    def segment(self, image: NDArray[np.uint8], detections: Sequence[Detection2D]) -> list[InstanceMask]:
        """One mask per detection (empty when no visible instance matches the box)."""
        seg = self.source()
        pool = visible_instances(seg, replace(self.params, label_confusions={}, lookalike_probability=0.0))
        out = []
        for det in detections:
            scored = [(box_iou_2d(det.box_xyxy, v.box_xyxy), v) for v in pool]
            iou, best = max(scored, key=lambda sv: (sv[0], sv[1].pixels), default=(0.0, None))
            mask = np.zeros(seg.instance_ids.shape, dtype=bool)
            if best is not None and iou >= self.params.box_min_iou:
                x0, y0, x1, y1 = (int(round(c)) for c in det.box_xyxy)
                mask[y0:y1, x0:x1] = best.mask[y0:y1, x0:x1]
                if self.params.erode_px > 0:
                    mask = ndimage.binary_erosion(mask, iterations=self.params.erode_px)
            out.append(InstanceMask(det, mask))
        return out


def simulated_backends(
    source: SegmentationSource, *, params: SimulatedParams | None = None
) -> tuple[SimulatedVLM, SimulatedDetector, SimulatedSegmenter]:
    """The three stand-ins sharing one segmentation source and one parameter set."""
    p = params or SimulatedParams()
    return (
        SimulatedVLM(source, params=p),
        SimulatedDetector(source, params=p),
        SimulatedSegmenter(source, params=p),
    )
