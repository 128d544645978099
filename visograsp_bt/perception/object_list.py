"""The persistent object list O' of AMOV3D (paper §IV-B2, Eq. 3–4): merge or add, across views.

Association of a new observation O_i^t with a known object O_j (the φ of Eq. 4):

* **Geometry agrees** when the new box and the known box overlap (intersection over the smaller box
  >= ``merge_min_overlap``), or when a fraction >= ``merge_min_overlap`` of the new points lies within
  ``point_near_m`` of the object's accumulated points (a partial view that re-sees a face), or when the
  box centres are closer than ``merge_center_distance_m``.
* **Semantics agree** when :func:`~visograsp_bt.perception.labels.label_similarity` of the new label to
  any label voted for the object is >= ``label_min_similarity`` ("red mug" joins "red cup").
* Merge when both agree, or when the boxes overlap *strongly* (box overlap >= ``strong_overlap`` and
  volume ratio >= ``strong_volume_ratio``; near points do not count, touching objects share surfaces)
  whatever the labels: two objects cannot fill the same space, so this
  is a label confusion ("red can" for the Pringles can). A ball inside a bowl overlaps fully but has a
  small volume ratio, so it stays a separate object.
* Otherwise add. Within one frame each known object takes at most one observation (greedy by score).
* Duplicates: a thin sliver seen from an odd angle can start a second object for the same thing; after
  each frame two objects that were never detected in the same frame and either pass the association
  test or carry near-identical labels (similarity >= ``fuse_min_label_similarity``) with boxes less than
  ``fuse_gap_m`` apart (the two sides of one object) are fused into the older one (the lower id
  survives; :attr:`ObjectList.absorbed` maps the absorbed id to the surviving one).

Label votes: every merge adds ``score * min(1, n_points / vote_full_points)`` to the voted label's weight
(clear, large views count more). The object's label is the label of largest weight; ties go to the label
seen first. Colour and pattern are voted the same way.

Target evidence: a label names the object for a target prompt only when it was voted in at least
``target_min_frames`` frames and holds at least ``target_min_vote_share`` of the object's label votes. A
VLM that names a look-alike as the target in one frame (the blue box called "pink box") thus adds a vote
but never makes that object the target on its own; a second naming confirms it, and the object's own
votes soon outweigh a confusion. A systematic confusion (the Pringles can called "red can" half the time)
keeps its share and still finds the object.

Support completion: boxes are extended down to the surface they rest on
(:mod:`~visograsp_bt.perception.support`); the box fitted to the points alone is kept for association.

Memory: the accumulated points are voxel-downsampled after every merge and capped at ``max_points`` by
an evenly spaced subsample; the box is refitted from them (``fit_box``). Objects out of view stay in the
list; :meth:`ObjectList.remove` takes out an object that was grasped away.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import OrientedBox, SceneObject
from visograsp_bt.perception.box_metrics import (
    BoxGrids,
    intersection_volume_m3,
    overlap_of_smaller,
    vector_norm,
)
from visograsp_bt.perception.interfaces import KnownObject, ObjectDescription
from visograsp_bt.perception.labels import is_container_label, label_similarity, query_similarity
from visograsp_bt.perception.lifting import LiftingParams, fit_box, voxel_downsample
from visograsp_bt.perception.near_points import NearPointIndex
from visograsp_bt.perception.support import SupportParams, complete_to_support


@dataclass(frozen=True)
class ObjectListParams:
    """Association, voting and memory settings of O'.

    Attributes:
        merge_center_distance_m: box centres closer than this count as the same place (m).
        merge_min_overlap: minimum box overlap (of the smaller) or near-point fraction for geometry to agree.
        point_near_m: a new point within this distance of an accumulated point re-sees the object (m).
        label_min_similarity: minimum label similarity for semantics to agree.
        strong_overlap: overlap above which a merge ignores the labels (label confusion).
        strong_volume_ratio: ... provided the smaller box has at least this fraction of the larger volume.
        vote_full_points: an observation with this many points casts a full-weight label vote.
        max_points: cap on the accumulated points per object.
        target_min_similarity: minimum :func:`~visograsp_bt.perception.labels.query_similarity` for
            :meth:`ObjectList.find_target`.
        alternative_label_discount: factor on the score of a target that matches only a minority label.
        target_min_frames: a label names the object for a target only after this many frames voted it.
        target_min_vote_share: ... and only while it holds at least this share of the label votes.
        support: support completion of the boxes (``SupportParams(table_z_m=None)`` disables it).
        fuse_min_label_similarity: label similarity above which touching objects are one object.
        fuse_gap_m: boxes closer than this touch, for fusing duplicates (m).
        lifting: box fit and voxel size for the accumulated points.

    """

    merge_center_distance_m: float = 0.03
    merge_min_overlap: float = 0.3
    point_near_m: float = 0.008
    label_min_similarity: float = 0.5
    strong_overlap: float = 0.6
    strong_volume_ratio: float = 0.3
    vote_full_points: int = 200
    max_points: int = 4000
    target_min_similarity: float = 0.6
    alternative_label_discount: float = 0.9
    target_min_frames: int = 2
    target_min_vote_share: float = 0.3
    support: SupportParams = field(default_factory=SupportParams)
    fuse_min_label_similarity: float = 0.8
    fuse_gap_m: float = 0.01
    lifting: LiftingParams = field(default_factory=LiftingParams)


@dataclass(frozen=True)
class Observation:
    """One lifted detection of the current view (O_i^t).

    Attributes:
        description: label and attributes from the VLM.
        points_world: (N, 3) world points of the object in this view.
        score: detector confidence in [0, 1].
        visible_px: mask pixels in this view.

    """

    description: ObjectDescription
    points_world: NDArray[np.float64]
    score: float = 1.0
    visible_px: int = 0


@dataclass(frozen=True)
class MergeResult:
    """Outcome of integrating one observation: the object id and whether it was added or merged."""

    object_id: int
    merged: bool


@dataclass
class _Track:
    obj: SceneObject
    raw_box: OrientedBox
    label_votes: dict[str, float]
    color_votes: dict[str, float]
    pattern_votes: dict[str, float]
    frames: set[int]
    label_frames: dict[str, int]
    """Label -> number of frames that voted it."""
    index: NearPointIndex | None = None
    """Near-point index of ``obj.points_world``, built on first use after the points changed."""

    def near_index(self, params: ObjectListParams) -> NearPointIndex:
        """The near-point index of the accumulated points (cached until they change)."""
        if self.index is None:
            self.index = NearPointIndex(
                self.obj.points_world, radius_m=params.point_near_m, voxel_m=params.lifting.voxel_size_m
            )
        return self.index


def _vote(votes: dict[str, float], key: str, weight: float) -> str:
    """Add a vote and return the winner (largest weight; ties to the earliest key, dict order)."""
    votes[key] = votes.get(key, 0.0) + weight
    return _winner(votes)


def _winner(votes: dict[str, float]) -> str:
    best = max(votes.values())
    return next(k for k, w in votes.items() if w >= best - 1e-12)


class ObjectList:
    """O': objects with stable ids, merged across views (see module docstring for the rules)."""

    def __init__(self, *, params: ObjectListParams | None = None) -> None:
        self.params = params or ObjectListParams()
        self._tracks: dict[int, _Track] = {}
        self._next_id = 0
        self._frame = 0
        self.absorbed: dict[int, int] = {}
        """Ids fused into another object (duplicate -> surviving id), over the whole run."""

    def __len__(self) -> int:
        return len(self._tracks)

    def objects(self) -> list[SceneObject]:
        """Snapshot of every object (copies; the point arrays are shared and must not be mutated)."""
        return [replace(t.obj) for t in self._tracks.values()]

    def get(self, object_id: int) -> SceneObject | None:
        """The object with ``object_id`` (a copy), or None."""
        t = self._tracks.get(object_id)
        return replace(t.obj) if t else None

    def label_votes(self, object_id: int) -> dict[str, float]:
        """Label -> accumulated vote weight of one object (empty for an unknown id)."""
        t = self._tracks.get(object_id)
        return dict(t.label_votes) if t else {}

    def remove(self, object_id: int) -> bool:
        """Forget an object (grasped away); returns whether it was in the list."""
        return self._tracks.pop(object_id, None) is not None

    def clear(self) -> None:
        """Forget every object (ids keep counting up, so old ids are never reused)."""
        self._tracks.clear()

    def integrate(self, observations: list[Observation], stamp_s: float) -> list[MergeResult]:
        """Merge or add each observation of one view (Eq. 3–4); results are in input order.

        Object ids in the results already account for duplicates fused after this frame.
        """
        self._frame += 1
        boxes = [fit_box(o.points_world, params=self.params.lifting) for o in observations]
        grids = BoxGrids()
        candidates: list[tuple[float, int, int]] = []
        for i, (obs, box) in enumerate(zip(observations, boxes, strict=True)):
            for oid, track in self._tracks.items():
                if not self._may_touch(box, track.raw_box):
                    continue
                score = self._association_score(obs, box, track, grids)
                if score is not None:
                    candidates.append((score, i, oid))
        assigned: dict[int, int] = {}
        taken: set[int] = set()
        for _, i, oid in sorted(candidates, key=lambda c: (-c[0], c[1], c[2])):
            if i not in assigned and oid not in taken:
                assigned[i] = oid
                taken.add(oid)
        results = []
        for i, (obs, box) in enumerate(zip(observations, boxes, strict=True)):
            if i in assigned:
                self._merge(self._tracks[assigned[i]], obs, stamp_s)
                results.append(MergeResult(assigned[i], merged=True))
            else:
                results.append(MergeResult(self._add(obs, box, stamp_s), merged=False))
        fused = self._fuse_duplicates(grids)
        self._complete_supports()
        return [
            MergeResult(fused.get(r.object_id, r.object_id), r.merged or r.object_id in fused)
            for r in results
        ]

    def _fuse_duplicates(self, grids: BoxGrids) -> dict[int, int]:
        """Fuse objects that pass the association test and never shared a frame (older id survives)."""
        fused: dict[int, int] = {}
        ids = sorted(self._tracks)
        for i, keep_id in enumerate(ids):
            for gone_id in ids[i + 1 :]:
                if keep_id in fused or gone_id in fused:
                    continue
                keep, gone = self._tracks[keep_id], self._tracks[gone_id]
                if keep.frames & gone.frames or not self._may_touch(keep.raw_box, gone.raw_box):
                    continue
                as_obs = Observation(
                    ObjectDescription(gone.obj.label, gone.obj.color, gone.obj.pattern), gone.obj.points_world
                )
                same = self._association_score(as_obs, gone.raw_box, keep, grids) is not None
                if not same and not self._touching_namesakes(keep, gone):
                    continue
                self._absorb(keep, gone)
                del self._tracks[gone_id]
                fused[gone_id] = keep_id
        self.absorbed.update(fused)
        return fused

    def _touching_namesakes(self, a: _Track, b: _Track) -> bool:
        """Near-identical labels and boxes within ``fuse_gap_m`` of each other."""
        p = self.params
        if label_similarity(a.obj.label, b.obj.label) < p.fuse_min_label_similarity:
            return False
        box = a.raw_box
        grown = OrientedBox(box.center_world, box.R_world_box, box.extent_m + 2.0 * p.fuse_gap_m)
        return intersection_volume_m3(grown, b.raw_box) > 0.0

    def _absorb(self, keep: _Track, gone: _Track) -> None:
        for dst, src in (
            (keep.label_votes, gone.label_votes),
            (keep.color_votes, gone.color_votes),
            (keep.pattern_votes, gone.pattern_votes),
        ):
            for key, w in src.items():
                dst[key] = dst.get(key, 0.0) + w
        for key, n in gone.label_frames.items():
            keep.label_frames[key] = keep.label_frames.get(key, 0) + n
        keep.obj.label = _winner(keep.label_votes)
        keep.obj.color = _winner(keep.color_votes)
        keep.obj.pattern = _winner(keep.pattern_votes)
        keep.frames |= gone.frames
        keep.obj.n_views = len(keep.frames)
        keep.obj.last_seen_s = max(keep.obj.last_seen_s, gone.obj.last_seen_s)
        self._set_points(keep, np.vstack([keep.obj.points_world, gone.obj.points_world]))

    def _set_points(self, track: _Track, points: NDArray[np.float64]) -> None:
        """Voxel-downsample, cap and store the accumulated points; refit the raw box."""
        pts = voxel_downsample(points, self.params.lifting.voxel_size_m)
        if len(pts) > self.params.max_points:
            pts = pts[np.linspace(0, len(pts) - 1, self.params.max_points).astype(int)]
        track.obj.points_world = pts
        track.index = None
        track.raw_box = fit_box(pts, params=self.params.lifting)
        track.obj.box = track.raw_box

    def _complete_supports(self) -> None:
        """Extend every upright box down to its support (:mod:`~visograsp_bt.perception.support`)."""
        raws = {oid: t.raw_box for oid, t in self._tracks.items()}
        labels = {oid: t.obj.label for oid, t in self._tracks.items()}
        for oid, box in complete_to_support(raws, labels, self.params.support).items():
            self._tracks[oid].obj.box = box

    def find_target(self, target: str) -> SceneObject | None:
        """The object that best matches the target prompt, or None when nothing matches well enough.

        The prompt is compared with each object's "colour label" (voted label and colour); a minority
        label voted for the object counts with ``alternative_label_discount``; only labels with enough
        evidence count (module docstring, "Target evidence"). Ties: more views, lower id.
        """
        best: tuple[float, int, int] | None = None
        for oid, t in self._tracks.items():
            s = self.target_similarity(target, oid)
            if s >= self.params.target_min_similarity and (best is None or (s, t.obj.n_views, -oid) > best):
                best = (s, t.obj.n_views, -oid)
        return self.get(-best[2]) if best else None

    def target_similarity(self, target: str, object_id: int) -> float:
        """How well ``target`` names the object ``object_id`` by labels with enough evidence (0: none)."""
        t = self._tracks.get(object_id)
        if t is None:
            return 0.0
        p = self.params
        total = sum(t.label_votes.values())
        scores = [0.0]
        for lbl, w in t.label_votes.items():
            if t.label_frames.get(lbl, 0) < p.target_min_frames or w < p.target_min_vote_share * total:
                continue
            if lbl == t.obj.label:
                scores.append(query_similarity(target, _with_color(lbl, t.obj.color)))
            else:
                scores.append(p.alternative_label_discount * query_similarity(target, lbl))
        return max(scores)

    def known_objects(self, visible_px: dict[int, int] | None = None) -> list[KnownObject]:
        """What a VLM may be told about O' (perception only), with pixels visible now per object id."""
        visible_px = visible_px or {}
        out = []
        for oid, t in self._tracks.items():
            b = t.obj.box
            out.append(
                KnownObject(
                    label=t.obj.label,
                    color=t.obj.color,
                    center_world=_triple(b.center_world),
                    extent_m=_triple(b.extent_m),
                    top_z_m=b.max_z,
                    visible_px=int(visible_px.get(oid, 0)),
                    is_container=is_container_label(t.obj.label),
                    seen_bottom_z_m=t.raw_box.min_z,
                )
            )
        return out

    def _may_touch(self, a: OrientedBox, b: OrientedBox) -> bool:
        """Cheap pre-test: the bounding spheres (grown by the near distance) intersect."""
        reach = 0.5 * (vector_norm(a.extent_m) + vector_norm(b.extent_m))
        return vector_norm(a.center_world - b.center_world) <= reach + self.params.point_near_m

    def _association_score(
        self, obs: Observation, box: OrientedBox, track: _Track, grids: BoxGrids
    ) -> float | None:
        p = self.params
        old = track.raw_box
        label = _with_color(obs.description.label, obs.description.color)
        semantic = max(
            label_similarity(label, _with_color(lbl, track.obj.color)) for lbl in track.label_votes
        )
        volumes = sorted([box.volume_m3, old.volume_m3])
        comparable = volumes[0] >= p.strong_volume_ratio * volumes[1]
        if semantic < p.label_min_similarity and not comparable:
            return None
        # Cheap tests first: the box overlap is sampled, the near-point test queries a KD-tree (skipped
        # when the boxes already nest).
        overlap = overlap_of_smaller(box, old, grids=grids)
        if semantic < p.label_min_similarity and overlap < p.strong_overlap:
            return None
        near = track.near_index(p).near_fraction(obs.points_world) if overlap < 1.0 else 0.0
        geometry = max(overlap, near)
        close = vector_norm(box.center_world - old.center_world) <= p.merge_center_distance_m
        if geometry < p.merge_min_overlap and not close:
            return None
        return geometry + semantic

    def _weight(self, obs: Observation) -> float:
        return obs.score * min(1.0, len(obs.points_world) / self.params.vote_full_points)

    def _add(self, obs: Observation, box: OrientedBox, stamp_s: float) -> int:
        oid = self._next_id
        self._next_id += 1
        w = self._weight(obs)
        d = obs.description
        obj = SceneObject(oid, d.label, d.color, d.pattern, d.relation, box, obs.points_world, 1, stamp_s)
        self._tracks[oid] = _Track(
            obj, box, {d.label: w}, {d.color: w}, {d.pattern: w}, {self._frame}, {d.label: 1}
        )
        return oid

    def _merge(self, track: _Track, obs: Observation, stamp_s: float) -> None:
        w = self._weight(obs)
        d = obs.description
        obj = track.obj
        obj.label = _vote(track.label_votes, d.label, w)
        track.label_frames[d.label] = track.label_frames.get(d.label, 0) + 1
        obj.color = _vote(track.color_votes, d.color, w)
        obj.pattern = _vote(track.pattern_votes, d.pattern, w)
        obj.relation = d.relation or obj.relation
        self._set_points(track, np.vstack([obj.points_world, obs.points_world]))
        track.frames.add(self._frame)
        obj.n_views += 1
        obj.last_seen_s = stamp_s


def _triple(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _with_color(label: str, color: str) -> str:
    """``"red cup"`` from label "cup" and colour "red" (the label alone if it already names a colour)."""
    if not color or color == "unknown" or color.lower() in label.lower():
        return label
    return f"{color} {label}"
