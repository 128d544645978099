"""Embedded-default stand-ins for the VLM, detector and segmenter, fed by the renderer's segmentation.

They see only what is visible in the current frame: an instance counts as visible when it covers at
least ``min_visible_px`` pixels of the latest :class:`~visograsp_bt.core.types.InstanceSegmentation`
(from the sim camera's ``last_segmentation``). Nothing hidden is ever named. Degradations emulate real
model errors, all drawn from an RNG seeded by ``(seed, frame seq, instance id)``, so the VLM and the
detector agree on the same confusion in a frame, and runs repeat exactly:

* label confusion: ``label_confusions`` maps a true label to what the VLM says instead ("pringles can"
  -> "red can"), with ``confusion_probability`` per instance and frame;
* missed small masks: the detector misses instances under ``small_mask_px`` pixels with
  ``miss_small_probability``;
* eroded masks: the segmenter erodes every mask by ``erode_px``.

The VLM's reasoning answers come from :mod:`~visograsp_bt.perception.occlusion_reasoning` over the
object list it is given, restricted to objects visible now. :func:`add_edge_artifacts` adds the
flying pixels of real depth sensors at object edges.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from visograsp_bt.core.types import InstanceSegmentation, RGBDFrame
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
        pool = visible_instances(seg, replace(self.params, label_confusions={}))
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


@dataclass(frozen=True)
class EdgeArtifactParams:
    """Depth artefacts at object edges that a renderer does not produce (sensor noise is the camera's).

    Attributes:
        edge_jump_m: pixels whose 3x3 neighbourhood spans more depth than this are edge pixels (m).
        flying_pixel_probability: an edge pixel takes a random depth between its neighbours' min and max.
        dropout_probability: fraction of all valid pixels that read invalid (0).

    """

    edge_jump_m: float = 0.02
    flying_pixel_probability: float = 0.5
    dropout_probability: float = 0.01


def add_edge_artifacts(
    frame: RGBDFrame, *, params: EdgeArtifactParams, rng: np.random.Generator
) -> RGBDFrame:
    """A copy of ``frame`` with flying pixels at depth edges (mixed foreground/background) and dropouts."""
    d = frame.depth_m.astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    lo = ndimage.minimum_filter(np.where(valid, d, np.inf), size=3)
    hi = ndimage.maximum_filter(np.where(valid, d, 0.0), size=3)
    edge = valid & (hi - lo > params.edge_jump_m)
    fly = edge & (rng.random(d.shape) < params.flying_pixel_probability)
    out = d.copy()
    out[fly] = lo[fly] + rng.random(int(fly.sum())) * (hi[fly] - lo[fly])
    out[~valid | (rng.random(d.shape) < params.dropout_probability)] = 0.0
    return replace(frame, depth_m=out.astype(np.float32))
