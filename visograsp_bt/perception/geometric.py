"""Model-free perception for a real camera: table plane + clustering + colour names (no foundation model).

:class:`GeometricPerception` plays all three AMOV3D roles (VLM ``describe``, detector, segmenter) and
reasons with the heuristic MoRE of :mod:`~visograsp_bt.perception.occlusion_reasoning`. Per frame
(:meth:`GeometricPerception.observe`):

1. back-project every valid depth pixel (Eq. 2);
2. fit the table plane by RANSAC (normal within ``max_plane_tilt_deg`` of world z), then least squares
   on its inliers;
3. keep points higher than ``min_height_m`` above it (and closer than ``max_range_m``);
4. cluster them: voxel-downsample, Euclidean clustering of the voxel centres (connected components of
   the ``cluster_radius_m`` neighbour graph, as PCL's Euclidean cluster extraction; open3d's DBSCAN with
   one point per core), each pixel takes its voxel's cluster;
5. name each cluster by the colour of its median pixel: the nearest entry of :data:`PALETTE_HSV` in HSV
   (hue is circular; low saturation maps to white/gray/black by value).

Labels are "<colour> object"; a target prompt like "red cup" matches them by colour word
(:func:`~visograsp_bt.perception.labels.query_similarity`).
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import apply
from visograsp_bt.core.types import RGBDFrame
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

PALETTE_HSV: dict[str, tuple[float, float, float]] = {
    "red": (0.0, 0.85, 0.8),
    "orange": (0.08, 0.85, 0.9),
    "yellow": (0.16, 0.85, 0.9),
    "green": (0.33, 0.75, 0.6),
    "cyan": (0.5, 0.75, 0.8),
    "blue": (0.62, 0.8, 0.75),
    "purple": (0.78, 0.6, 0.6),
    "pink": (0.92, 0.5, 0.9),
    "brown": (0.07, 0.65, 0.45),
}
"""Chromatic colour prototypes (hue, saturation, value in [0, 1])."""

ACHROMATIC_SATURATION = 0.22
"""Below this saturation a colour is white, gray or black, by value."""

WHITE_VALUE = 0.75
BLACK_VALUE = 0.25
SOURCE_NAME = "geometric"


def color_name(rgb: NDArray[np.float64]) -> str:
    """Nearest palette name of an RGB colour (0–255)."""
    r, g, b = (float(c) for c in np.clip(np.asarray(rgb, dtype=float) / 255.0, 0.0, 1.0))
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    if s < ACHROMATIC_SATURATION:
        return "white" if v >= WHITE_VALUE else ("black" if v <= BLACK_VALUE else "gray")
    best, best_d = "red", np.inf
    for name, (ph, ps, pv) in PALETTE_HSV.items():
        dh = min(abs(h - ph), 1.0 - abs(h - ph))
        d = (2.0 * dh) ** 2 + (0.5 * (s - ps)) ** 2 + (v - pv) ** 2
        if d < best_d:
            best, best_d = name, d
    return best


@dataclass(frozen=True)
class GeometricParams:
    """Settings of the model-free backend.

    Attributes:
        plane_distance_m: RANSAC inlier distance to the table plane (m).
        ransac_iterations: RANSAC hypotheses.
        ransac_sample_points: points sampled for RANSAC scoring.
        max_plane_tilt_deg: the table normal lies within this angle of world z (deg).
        min_height_m: points at least this high above the plane belong to objects (m).
        max_range_m: points farther from the camera are ignored (m).
        voxel_size_m: voxel edge for clustering (m).
        cluster_radius_m: voxels closer than this belong to the same cluster (m).
        min_cluster_px: clusters with fewer pixels are dropped.
        box_min_iou: segmenter: minimum 2D box IoU between a detection and a cluster.
        match_min_similarity: detector: minimum label similarity between a prompt and a cluster.
        seed: RANSAC seed.
        reasoning: thresholds of the occlusion reasoner.

    """

    plane_distance_m: float = 0.005
    ransac_iterations: int = 200
    ransac_sample_points: int = 3000
    max_plane_tilt_deg: float = 20.0
    min_height_m: float = 0.008
    max_range_m: float = 1.5
    voxel_size_m: float = 0.005
    cluster_radius_m: float = 0.011
    min_cluster_px: int = 80
    box_min_iou: float = 0.5
    match_min_similarity: float = 0.5
    seed: int = 0
    reasoning: ReasoningParams = field(default_factory=ReasoningParams)


@dataclass(frozen=True)
class Cluster:
    """One object hypothesis of the current frame: its mask, image box and description."""

    mask: NDArray[np.bool_]
    pixels: int
    box_xyxy: tuple[float, float, float, float]
    description: ObjectDescription


def dbscan_clusters(points: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
    """Euclidean clustering of a whole frame's voxel centres: open3d's ``cluster_dbscan(min_points=1)``.

    With ``min_points=1`` DBSCAN is the connected components of the radius graph, the same partition as
    :func:`~visograsp_bt.perception.lifting.euclidean_clusters` (identical on all 12 frames of
    ``python -m benchmarks.geometric``) at 11 ms CPU median against 24 ms for these frame-sized sets.
    open3d is imported on first use.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    import open3d

    cloud = open3d.geometry.PointCloud(open3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    return np.asarray(cloud.cluster_dbscan(eps=radius_m, min_points=1), dtype=np.int64)


def fit_table_plane(
    points: NDArray[np.float64], *, params: GeometricParams
) -> tuple[NDArray[np.float64], float] | None:
    """RANSAC plane ``n·p + d = 0`` with ``n`` near world +z (unit, pointing up), or None if none fits.

    Kept rather than open3d's ``segment_plane``: ``python -m benchmarks.geometric`` (paper-3-pringles,
    12 views, shared machine) found the same plane (0.000 deg, 0.001 mm apart) in 27 ms CPU median
    against 45 ms, and ``segment_plane`` cannot require the normal to be near world z (a large box face
    could win).
    """
    if len(points) < 3:
        return None
    rng = np.random.default_rng(params.seed)
    sample = points[rng.choice(len(points), min(len(points), params.ransac_sample_points), replace=False)]
    cos_tilt = np.cos(np.radians(params.max_plane_tilt_deg))
    best_n, best_d, best_count = None, 0.0, 0
    for _ in range(params.ransac_iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        n = n if n[2] >= 0 else -n
        if n[2] < cos_tilt:
            continue
        d = -float(n @ a)
        count = int(np.sum(np.abs(sample @ n + d) < params.plane_distance_m))
        if count > best_count:
            best_n, best_d, best_count = n, d, count
    if best_n is None:
        return None
    inliers = points[np.abs(points @ best_n + best_d) < params.plane_distance_m]
    centroid = inliers.mean(axis=0)
    _, _, vt = np.linalg.svd(inliers - centroid, full_matrices=False)
    n = vt[2] if vt[2, 2] >= 0 else -vt[2]
    return n, -float(n @ centroid)


class GeometricPerception:
    """Describe + detect + segment from depth geometry and colour; reasons with the heuristic MoRE."""

    def __init__(self, *, params: GeometricParams | None = None) -> None:
        self.params = params or GeometricParams()
        self.clusters: list[Cluster] = []

    def observe(self, frame: RGBDFrame) -> None:
        """Segment ``frame`` into table and object clusters (see module docstring)."""
        p = self.params
        d = frame.depth_m.astype(np.float64)
        valid = np.isfinite(d) & (d > 0) & (d < p.max_range_m)
        v, u = np.nonzero(valid)
        z = d[v, u]
        intr = frame.intrinsics
        cam = np.column_stack([(u + 0.5 - intr.cx) * z / intr.fx, (v + 0.5 - intr.cy) * z / intr.fy, z])
        pts = apply(frame.T_world_camera, cam)
        plane = fit_table_plane(pts, params=p)
        self.clusters = []
        if plane is None:
            return
        n, off = plane
        above = pts @ n + off > p.min_height_m
        pts, u, v = pts[above], u[above], v[above]
        if len(pts) == 0:
            return
        keys = np.floor(pts / p.voxel_size_m).astype(np.int64)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        centres = (uniq + 0.5).astype(np.float64) * p.voxel_size_m
        voxel_labels = dbscan_clusters(centres, p.cluster_radius_m)
        labels = voxel_labels[inverse.ravel()]
        shape = frame.depth_m.shape
        found = []
        for k in np.unique(labels):
            sel = labels == k
            if int(sel.sum()) < p.min_cluster_px:
                continue
            mask = np.zeros(shape, dtype=bool)
            mask[v[sel], u[sel]] = True
            colour = color_name(np.median(frame.color[mask].astype(float), axis=0))
            box = (float(u[sel].min()), float(v[sel].min()), float(u[sel].max() + 1), float(v[sel].max() + 1))
            found.append(
                Cluster(
                    mask,
                    int(sel.sum()),
                    box,
                    ObjectDescription(f"{colour} object", colour, "plain", "on the table"),
                )
            )
        self.clusters = sorted(found, key=lambda c: (-c.pixels, c.box_xyxy))

    def describe(self, image: NDArray[np.uint8], target: str) -> list[ObjectDescription]:
        """The clusters of the observed frame, largest first, the best colour match of the target first."""
        descs = [c.description for c in self.clusters]
        scores = [query_similarity(target, dsc.label) for dsc in descs]
        if descs and max(scores) >= self.params.match_min_similarity:
            descs.insert(0, descs.pop(int(np.argmax(scores))))
        return descs

    def detect(
        self, image: NDArray[np.uint8], descriptions: Sequence[ObjectDescription]
    ) -> list[Detection2D]:
        """One cluster box per description (best label match among unused clusters, larger first)."""
        used: set[int] = set()
        out = []
        for dsc in descriptions:
            scored = [
                (query_similarity(dsc.prompt(), c.description.label), -i)
                for i, c in enumerate(self.clusters)
                if i not in used
            ]
            if not scored:
                continue
            score, neg_i = max(scored)
            if score >= self.params.match_min_similarity:
                used.add(-neg_i)
                out.append(Detection2D(self.clusters[-neg_i].box_xyxy, float(score), dsc))
        return out

    def segment(self, image: NDArray[np.uint8], detections: Sequence[Detection2D]) -> list[InstanceMask]:
        """The cluster mask that best fills each detection box (empty mask when none does)."""
        out = []
        for det in detections:
            scored = [
                (box_iou_2d(det.box_xyxy, c.box_xyxy), c.pixels, i) for i, c in enumerate(self.clusters)
            ]
            iou, _, i = max(scored, default=(0.0, 0, -1))
            if i >= 0 and iou >= self.params.box_min_iou:
                out.append(InstanceMask(det, self.clusters[i].mask))
            else:
                out.append(InstanceMask(det, np.zeros(image.shape[:2], dtype=bool)))
        return out

    def find_occluder(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> OccluderAnswer:
        """Heuristic MoRE vote over ``objects``."""
        return find_occluder(target, objects, params=self.params.reasoning, source=SOURCE_NAME)

    def removal_order(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> RemovalOrder:
        """Heuristic removal order over ``objects``."""
        return removal_order(target, objects, params=self.params.reasoning, source=SOURCE_NAME)
