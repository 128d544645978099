"""The embedded default grasp generator: antipodal contact grasps on one frame's cloud, no weights.

For each sampled contact c with outward normal n the baseline is searched along d, the horizontal
part of -n (objects rest on the table, so the fingers close parallel to it; a contact whose normal is
tilted beyond the friction cone from horizontal gets zero antipodality):

* *observed* opposite: a cloud point within ``ray_radius_m`` of the ray whose normal points along d
  (inside the friction cone) — both contacts were seen;
* *inferred* opposite: otherwise the object's extent along d is read from the points in a band above
  the ray (top faces seen from above, the 2.5-D assumption of tabletop objects), up to the first gap,
  provided the frame saw past that far edge (not an image border or an occluder).

Contacts come from sides seen in the frame and, for views from above where the sides are not seen,
from under the rims of flat tops (the side is taken to drop vertically below a rim).

Where the band's profile (in the vertical plane along d) is an arc — a cylinder lying down, a sphere —
a circle fitted to it gives the far side at the contact's height, beyond the view's horizon. Where the
near part is a thin wall facing a far rim across a cavity (a cup seen over its rim), the width spans
the cavity to the far rim, so both fingers stay outside. Otherwise
the width w is the measured extent plus ``inferred_width_extra_m`` when the far side was only inferred
(the grasp centre c + w/2 mu then sits a little deeper on the hidden side; near the stroke, only as far
as the near finger keeps ``min_near_clearance_m``).
Approach bins are scored by a box model of the gripper against the cloud and the table; quality is
antipodality x grasp depth (how far the face rises above the contact) x clearance x
width margin; kappa is the vMF concentration implied by the normals'
local consistency, scaled down for grazing views, little support and an inferred opposite side.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from visograsp_bt.core.transforms import apply, invert
from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame
from visograsp_bt.grasping.approach_bins import ApproachCheck, free_approach_bins
from visograsp_bt.grasping.generator import NUM_APPROACH_BINS
from visograsp_bt.grasping.gripper import GripperModel
from visograsp_bt.grasping.pointcloud import CloudParams, SurfaceCloud, in_roi, surface_cloud, voxel_subsample

WORLD_UP = np.array([0.0, 0.0, 1.0])

SLAB_PREFILTER_MARGIN_M = 1e-9
"""Margin of the opposite search's cheap lateral prefilter over its rounding error (m)."""

STRAIGHT_RIM_OFFSET = 4.0 / (3.0 * np.pi)
"""Distance of a half disc's centroid from its straight edge, in units of the disc's radius (0.42); a
quarter disc's (a right-angled corner) lies at 0.60."""


@dataclass(frozen=True)
class GeometricParams:
    """Tuning of :class:`GeometricGraspGenerator`.

    Attributes:
        num_bins: K approach bins.
        search_cell_m: voxel size of the cloud in which opposite contacts are searched (m).
        collision_cell_m: voxel size of the cloud the gripper model is checked against (m).
        contact_cell_m: at most one sampled contact per voxel of this size (m).
        max_contacts: contacts sampled per frame.
        max_contact_normal_z: contacts whose normal is steeper than this (tops, bottoms) are skipped:
            their baseline runs into the table or the sky.
        min_consistency: contacts with less local normal consistency are skipped.
        friction_coefficient: Coulomb friction assumed at the fingers (friction cone half-angle atan).
        ray_radius_m: radius of the ray cylinder in which an observed opposite point is searched (m).
        band_half_width_m: half width of the band above the ray used to infer the extent (m).
        band_height_m: height of that band above the ray (m).
        band_bin_m: resolution of the extent along the ray (m).
        band_gap_bins: that many empty bins end the object along the ray.
        max_rim_contacts: rim contacts (under the rims of tops seen from above) sampled per frame.
        rim_radius_m: neighbourhood radius that tells a rim point of a top face from an inner one (m).
        rim_level_m: neighbours within this height of a top point belong to its face (m).
        rim_offset_tolerance: a top point is on a straight rim when its face neighbours' centroid lies
            within this fraction of ``rim_radius_m`` of a half disc's (:data:`STRAIGHT_RIM_OFFSET`):
            inner points lie nearer, corners (whose outward direction is ambiguous) farther.
        rim_min_drop_m: the surface beyond a rim must lie at least this much lower (m).
        rim_free_margin_m: tolerance of the free-space test beyond a rim (m).
        rim_grasp_depths_m: each rim point gives a contact this far below the rim, for each depth: deep
            ones hold better, shallow ones keep the fingertips above what the object stands on (m).
        rim_min_depth_m: rim contacts raised (to clear the surface beyond) above this depth below the
            rim are dropped (m).
        rim_kappa_factor: the view cosine credited to a rim contact, as a fraction of its top point's
            (the side is not seen; its direction comes from the rim's shape), scaling its kappa.
        edge_probe_m: an inferred far edge is confirmed at this distance beyond its last point (m).
        occlusion_margin_m: a surface seen this much nearer than the probe beyond an edge hides it (m);
            large enough that a curved object's own horizon, just in front of the probe, does not.
        inferred_width_extra_m: added to an inferred width: a curved object's hidden far side extends
            beyond the part a view from above shows (m).
        curved_extension: an inferred width grows by this fraction times the mean tilt (n . d) of the
            normals at the far visible edge (0.24 recovers a sphere's diameter from its part visible at
            45 deg elevation: 1.71 R, edge normals at 45 deg).
        wall_max_thickness_m: a near part at most this deep along d is a wall; a far rim as well (m).
        cavity_min_facing: the surface between a wall and a far rim faces back along -d by at least this
            on average (mean n . d <= -this) when it is the inside of a cavity.
        arc_max_rms_frac: a contact's profile (the band points up to the gap, in the plane of d and up)
            is an arc when its circle fit's RMS residual is at most this fraction of the radius...
        arc_min_radius_m: ... its radius at least this (m) ...
        arc_min_span_deg: ... and its points span at least this angle around the centre (deg).
        curved_edge_min_tilt: a far edge whose mean normal has at least this horizontal part is curved;
            its horizontal direction then stands in for the hidden far normal in the antipodality.
        min_near_clearance_m: where the stroke clips the pre-shape, an inferred width is cut (not below
            the measured extent) so that the finger on the seen side keeps this much clearance (m).
        full_spare_stroke_m: a grasp whose measured width leaves this much of the stroke spare earns the
            full width score; less spare scores linearly less (m).
        full_depth_m: a face rising this far above the contact earns the full grasp-depth score (m).
        depth_weight: share of the quality that the grasp-depth score can take away.
        inferred_antipodality: antipodality credited to an opposite side that was not observed.
        inferred_kappa_factor: kappa multiplier for an inferred opposite side.
        kappa_cap: largest kappa one view can give a grasp.
        support_half_points: band points at which the support factor of kappa reaches 1/2.
        min_free_bins: collision-free approach bins needed for full clearance quality.
        table_clearance_m: fingers and palm must stay this high above the table (m).
        collision_margin_m: the gripper boxes are grown by this on their outer sides for the cloud check:
            the collision cloud keeps one point per ``collision_cell_m`` voxel, which may lie up to half
            a cell inside the obstacle's surface (m).
        roi_margin_m: growth of a region of interest (m).
        seed: seed of the contact sampling.
        cloud: depth-image to cloud settings.
        gripper: the gripper model.

    """

    num_bins: int = NUM_APPROACH_BINS
    search_cell_m: float = 0.004
    collision_cell_m: float = 0.007
    contact_cell_m: float = 0.01
    max_contacts: int = 160
    max_contact_normal_z: float = 0.7
    min_consistency: float = 0.9
    friction_coefficient: float = 0.5
    ray_radius_m: float = 0.004
    band_half_width_m: float = 0.006
    band_height_m: float = 0.08
    band_bin_m: float = 0.005
    band_gap_bins: int = 2
    max_rim_contacts: int = 80
    rim_radius_m: float = 0.012
    rim_level_m: float = 0.005
    rim_offset_tolerance: float = 0.12
    rim_min_drop_m: float = 0.015
    rim_free_margin_m: float = 0.003
    rim_grasp_depths_m: tuple[float, ...] = (0.02, 0.0)
    rim_min_depth_m: float = 0.0
    rim_kappa_factor: float = 0.5
    edge_probe_m: float = 0.008
    occlusion_margin_m: float = 0.025
    inferred_width_extra_m: float = 0.01
    curved_extension: float = 0.24
    wall_max_thickness_m: float = 0.012
    cavity_min_facing: float = 0.3
    arc_max_rms_frac: float = 0.03
    arc_min_radius_m: float = 0.015
    arc_min_span_deg: float = 60.0
    curved_edge_min_tilt: float = 0.3
    min_near_clearance_m: float = 0.006
    full_spare_stroke_m: float = 0.01
    full_depth_m: float = 0.03
    depth_weight: float = 0.2
    inferred_antipodality: float = 0.7
    inferred_kappa_factor: float = 0.3
    kappa_cap: float = 200.0
    support_half_points: float = 10.0
    min_free_bins: int = 3
    table_clearance_m: float = 0.003
    collision_margin_m: float = 0.005
    roi_margin_m: float = 0.02
    seed: int = 0
    cloud: CloudParams = field(default_factory=CloudParams)
    gripper: GripperModel = field(default_factory=GripperModel)


def vmf_kappa_from_resultant(rbar: NDArray[np.float64], cap: float) -> NDArray[np.float64]:
    """VMF concentration on S^2 from a mean resultant length (Banerjee et al.'s approximation)."""
    r = np.clip(rbar, 0.0, 1.0 - 1e-9)
    return np.minimum(r * (3.0 - r * r) / (1.0 - r * r), cap)


def _cone_score(cos_angle: NDArray[np.float64], cos_cone: float) -> NDArray[np.float64]:
    """1 for a normal along the baseline, falling linearly to 0 at the friction cone's edge."""
    return np.clip((cos_angle - cos_cone) / (1.0 - cos_cone), 0.0, 1.0)


def observed_along_rays(
    frame: RGBDFrame, points_world: NDArray[np.float64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Where the frame looked for each world point: (in view with valid depth, the point's depth, the
    depth observed on its pixel); depths along the optical axis (m).
    """
    k = frame.intrinsics
    p_cam = apply(invert(frame.T_world_camera), points_world)
    z = p_cam[:, 2]
    u, v, inside = k.pixels_of(p_cam)
    depth = np.nan_to_num(frame.depth_m[np.clip(v, 0, k.height - 1), np.clip(u, 0, k.width - 1)], nan=0.0)
    return inside & (depth > 0.0), z, depth.astype(np.float64)


def seen_through(frame: RGBDFrame, points_world: NDArray[np.float64], margin_m: float) -> NDArray[np.bool_]:
    """(N,) whether the frame saw each point as free or as surface: in view, and no surface nearer than
    the point by more than ``margin_m`` on its pixel's ray.
    """
    valid, z, depth = observed_along_rays(frame, points_world)
    return valid & (depth >= z - margin_m)


def _group_sum(index: NDArray[np.int64], values: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    """Per-group sums of the rows of ``values`` (N, D)."""
    return np.column_stack(
        [np.bincount(index, weights=values[:, j], minlength=size) for j in range(values.shape[1])]
    )


def profile_circles(
    group: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64], size: int
) -> tuple[NDArray[np.float64], ...]:
    """Least-squares circle through each group's profile points (Kasa's algebraic fit).

    Minimises sum (x^2 + y^2 - 2 a x - 2 b y - c)^2 per group, with r^2 = c + a^2 + b^2.

    Args:
        group: (N,) group index of each point, in [0, size).
        x: (N,) point coordinates along the profile plane's horizontal axis (m).
        y: (N,) point coordinates along its vertical axis (m).
        size: number of groups.

    Returns:
        Per group: centre a, b, radius r (nan where fewer than 3 points or degenerate), RMS distance of
        the points from the circle, and the angle the points span around the centre (rad), measured from
        the direction of the origin (the contact) so that the span does not wrap there.

    """
    z = x * x + y * y
    cols = (x, y, np.ones_like(x))
    normal = np.empty((size, 3, 3))
    rhs = np.empty((size, 3))
    for i, u in enumerate(cols):
        rhs[:, i] = np.bincount(group, weights=u * z, minlength=size)
        for j, v in enumerate(cols):
            normal[:, i, j] = np.bincount(group, weights=u * v, minlength=size)
    ok = (normal[:, 2, 2] >= 3) & (np.abs(np.linalg.det(normal)) > 1e-18)
    sol = np.full((size, 3), np.nan)
    if ok.any():
        sol[ok] = np.linalg.solve(normal[ok], rhs[ok][..., None])[..., 0]
    a, b = 0.5 * sol[:, 0], 0.5 * sol[:, 1]
    r = np.sqrt(np.maximum(sol[:, 2] + a * a + b * b, 0.0))
    dx, dy = x - a[group], y - b[group]
    off = np.hypot(dx, dy) - r[group]
    n = np.maximum(normal[:, 2, 2], 1.0)
    rms = np.sqrt(np.bincount(group, weights=np.nan_to_num(off * off, nan=np.inf), minlength=size) / n)
    angle = np.angle(np.exp(1j * (np.arctan2(dy, dx) - np.arctan2(-b, -a)[group])))
    lo = np.full(size, np.inf)
    hi = np.full(size, -np.inf)
    np.minimum.at(lo, group, np.nan_to_num(angle))
    np.maximum.at(hi, group, np.nan_to_num(angle))
    return a, b, r, rms, np.maximum(hi - lo, 0.0)


def _pairs(
    tree: cKDTree, centers: NDArray[np.float64] | cKDTree, radius: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(query index, point index) of every point of ``tree`` within ``radius`` of each centre (``centers``
    may be a tree already: ``tree`` itself for the pairs of a cloud with itself).
    """
    queries = centers if isinstance(centers, cKDTree) else cKDTree(centers)
    found = queries.sparse_distance_matrix(tree, radius, output_type="ndarray")
    return found["i"].astype(np.int64), found["j"].astype(np.int64)


class GeometricGraspGenerator:
    """Antipodal contact grasps with approach bins, quality and kappa from one frame (no weights)."""

    def __init__(self, *, params: GeometricParams = GeometricParams()) -> None:
        """Create the generator with its tuning."""
        self.params = params
        self.approach_check = ApproachCheck(
            num_bins=params.num_bins,
            margin_m=params.collision_margin_m,
            table_min_z_m=params.cloud.table_z_m + params.table_clearance_m,
            gripper=params.gripper,
        )

    @property
    def num_bins(self) -> int:
        """K approach bins."""
        return self.params.num_bins

    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        """Grasps on the frame's surface cloud (see the ``GraspGenerator`` protocol)."""
        p = self.params
        cloud = surface_cloud(frame, params=p.cloud)
        if len(cloud) == 0:
            return GraspSet.empty(p.num_bins)
        search = cloud.take(voxel_subsample(cloud.points, p.search_cell_m))
        contacts = self._sample_contacts(cloud, roi)
        rims = self._rim_contacts(cloud, search, frame, roi)
        contacts = SurfaceCloud(
            np.vstack([contacts.points, rims.points]),
            np.vstack([contacts.normals, rims.normals]),
            np.concatenate([contacts.consistency, rims.consistency]),
            np.concatenate([contacts.view_cos, rims.view_cos]),
            contacts.camera_world,
        )
        if len(contacts) == 0:
            return GraspSet.empty(p.num_bins)
        tree = cKDTree(search.points)
        c, mu, width, nominal_width, antipodal, kappa = self._opposites(contacts, search, tree, frame)
        if len(c) == 0:
            return GraspSet.empty(p.num_bins)
        g = p.gripper
        # Near the stroke the pre-shape opening is clipped, and an inferred width's safety extra would
        # move the centre to the hidden side until the near finger, beside a face that was seen, grazes
        # it: keep that finger's clearance and give the hidden side what is left, down to the measured
        # extent (a 74 mm lid: 2 mm near and 9 mm far before, 6 and 5 mm now).
        width = np.maximum(nominal_width, np.minimum(width, g.stroke_m - 2.0 * p.min_near_clearance_m))
        obstacles = search.points[voxel_subsample(search.points, p.collision_cell_m)]
        scores = free_approach_bins(c, mu, width, obstacles, self.approach_check)
        clearance = np.minimum(1.0, scores.sum(axis=1) / p.min_free_bins)
        # The safety extra of inferred widths is not the object's: judge the stroke on the measured width.
        width_margin = np.clip((g.stroke_m - nominal_width) / p.full_spare_stroke_m, 0.0, 1.0)
        quality = antipodal * clearance * width_margin
        return GraspSet(c, mu, kappa, scores, width, quality)

    def _sample_contacts(self, cloud: SurfaceCloud, roi: OrientedBox | None) -> SurfaceCloud:
        p = self.params
        ok = (
            (np.abs(cloud.normals[:, 2]) < p.max_contact_normal_z)
            & (cloud.consistency > p.min_consistency)
            & in_roi(cloud.points, roi, p.roi_margin_m)
        )
        cand = cloud.take(np.flatnonzero(ok))
        if len(cand) == 0:
            return cand
        idx = voxel_subsample(cand.points, p.contact_cell_m)
        rng = np.random.default_rng(p.seed)
        if len(idx) > p.max_contacts:
            idx = rng.choice(idx, size=p.max_contacts, replace=False)
        return cand.take(idx)

    def _rim_contacts(
        self, cloud: SurfaceCloud, search: SurfaceCloud, frame: RGBDFrame, roi: OrientedBox | None
    ) -> SurfaceCloud:
        """Contacts under the rims of flat tops seen from above, where the side itself is not seen.

        A top-face point is on a straight rim when its neighbours within ``rim_radius_m`` (at its
        height) fill a half disc: the outward direction is from their centroid to the point. Rims are
        found on the search cloud and their direction is refined on the full cloud. The rim is a real
        drop when the frame sees free space ``edge_probe_m`` beyond it and ``rim_min_drop_m`` lower
        (image borders and occluders say nothing). The contact is placed on the unseen vertical side
        (the 2.5-D assumption of tabletop objects) at each of ``rim_grasp_depths_m`` below the rim, raised
        so the fingertips of a vertical approach clear the surface seen beyond, and dropped when that
        leaves less than ``rim_min_depth_m`` (or repeats a deeper contact). Its normal is the outward
        direction.
        """
        p = self.params
        g = p.gripper

        def tops_of(c: SurfaceCloud) -> SurfaceCloud:
            up = (
                (c.normals[:, 2] > p.max_contact_normal_z)
                & (c.consistency > p.min_consistency)
                & (c.points[:, 2] > p.cloud.table_z_m + p.rim_min_depth_m)
            )
            return c.take(np.flatnonzero(up))

        tops = tops_of(search)
        empty = tops.take(np.zeros(0, dtype=np.int64))
        if len(tops) < 3:
            return empty
        out, straight = self._rim_offsets(tops.points)
        idx = np.flatnonzero(straight & in_roi(tops.points, roi, p.roi_margin_m))
        if len(idx) == 0:
            return empty
        idx = idx[voxel_subsample(tops.points[idx], p.contact_cell_m)]
        rng = np.random.default_rng(p.seed + 1)
        if len(idx) > p.max_rim_contacts:
            idx = rng.choice(idx, size=p.max_rim_contacts, replace=False)
        rims = tops.take(idx)
        out, straight = self._rim_offsets(tops_of(cloud).points, rims.points)
        outward = out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)
        beyond = rims.points + p.edge_probe_m * outward
        drop = seen_through(frame, beyond - np.array([0.0, 0.0, p.rim_min_drop_m]), p.rim_free_margin_m)
        # The surface seen beyond the rim: the fingertips of a vertical approach must stay above it.
        valid, _, depth = observed_along_rays(frame, beyond)
        ray = beyond - frame.T_world_camera[:3, 3]
        ray_z = ray @ frame.T_world_camera[:3, 2]
        floor_z = np.where(
            valid, frame.T_world_camera[2, 3] + ray[:, 2] * depth / np.maximum(ray_z, 1e-9), np.inf
        )
        floor_z = np.maximum(floor_z, p.cloud.table_z_m)
        rim_z = rims.points[:, 2]
        low = floor_z + g.tip_m + p.table_clearance_m + p.collision_margin_m
        keep, heights = [], []
        previous = np.full(len(rims), -np.inf)
        for below_rim_m in sorted(p.rim_grasp_depths_m, reverse=True):
            z = np.maximum(rim_z - below_rim_m, low)
            ok = straight & drop & (z <= rim_z - p.rim_min_depth_m) & (z > previous + 0.5 * p.search_cell_m)
            previous = np.where(ok, z, previous)
            keep.append(np.flatnonzero(ok))
            heights.append(z[ok])
        idx = np.concatenate(keep)
        points = np.column_stack([rims.points[idx, :2], np.concatenate(heights)])
        view_cos = p.rim_kappa_factor * rims.view_cos[idx]
        return SurfaceCloud(points, outward[idx], rims.consistency[idx], view_cos, rims.camera_world)

    def _rim_offsets(
        self, face_points: NDArray[np.float64], queries: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Horizontal offsets of each query (every face point when None) from the centroid of its face
        neighbours, and whether they fill a half disc (see :data:`STRAIGHT_RIM_OFFSET`).
        """
        p = self.params
        faces = cKDTree(face_points)
        qi, pj = _pairs(faces, faces if queries is None else queries, p.rim_radius_m)
        if queries is None:
            queries = face_points
        level = np.abs(face_points[pj, 2] - queries[qi, 2]) < p.rim_level_m
        qi, pj = qi[level], pj[level]
        count = np.bincount(qi, minlength=len(queries)).astype(np.float64)
        centroid = _group_sum(qi, face_points[pj], len(queries)) / np.maximum(count, 1.0)[:, None]
        out = (queries - centroid) * np.array([1.0, 1.0, 0.0])
        off = np.linalg.norm(out, axis=1) / p.rim_radius_m
        return out, (np.abs(off - STRAIGHT_RIM_OFFSET) < p.rim_offset_tolerance) & (count >= 3)

    def _opposites(
        self, contacts: SurfaceCloud, search: SurfaceCloud, tree: cKDTree, frame: RGBDFrame
    ) -> tuple[NDArray[np.float64], ...]:
        """Contacts, baselines, widths (with and without the safety extra), antipodality x depth, kappa.

        An inferred far edge counts only where the frame saw past it: the point just beyond the edge, at
        the edge's height, lies inside the image and nothing nearer than it (by more than
        ``occlusion_margin_m``) hides it. An edge where the image ends or an occluder begins says
        nothing about the object's extent.
        """
        p = self.params
        g = p.gripper
        cos_cone = 1.0 / np.sqrt(1.0 + p.friction_coefficient**2)
        inward = -contacts.normals
        d = inward * np.array([1.0, 1.0, 0.0])
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        e = np.cross(d, WORLD_UP)
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)
        up = np.cross(e, d)
        half = 0.5 * (g.stroke_m + p.band_bin_m * p.band_gap_bins)
        mid = contacts.points + half * d + 0.5 * p.band_height_m * up
        qi, pj = _pairs(tree, mid, float(np.hypot(half + p.band_half_width_m, 0.5 * p.band_height_m)))
        # Every test below needs the point within the band's half width (or the ray's radius) of the
        # vertical plane through the contact along d: about 1 in 8 of the sphere's points. They are found
        # from per-point and per-contact dot products first (e is horizontal; the rounding differs from
        # the offset's by ~1e-16 m, far inside the margin), the offset itself then on those only.
        half_slab = max(p.band_half_width_m, p.ray_radius_m)
        ex, ey = e[:, 0], e[:, 1]
        along_e = contacts.points[:, 0] * ex + contacts.points[:, 1] * ey
        sx, sy = search.points[:, 0], search.points[:, 1]
        rough = sx[pj] * ex[qi] + sy[pj] * ey[qi] - along_e[qi]
        near = np.flatnonzero(np.abs(rough) < half_slab + SLAB_PREFILTER_MARGIN_M)
        qi, pj = qi[near], pj[near]
        rel = search.points[pj] - contacts.points[qi]
        lat = np.einsum("ij,ij->i", rel, e[qi])
        slab = np.flatnonzero(np.abs(lat) < half_slab)
        qi, pj, rel, lat = qi[slab], pj[slab], rel[slab], lat[slab]
        t = np.einsum("ij,ij->i", rel, d[qi])
        vert = np.einsum("ij,ij->i", rel, up[qi])
        m = len(contacts)
        # Observed opposite: nearest point on the ray cylinder whose normal leaves along d.
        n_dot_d = np.einsum("ij,ij->i", search.normals[pj], d[qi])
        on_ray = (
            (lat**2 + vert**2 < p.ray_radius_m**2)
            & (t > g.min_width_m)
            & (t < g.stroke_m)
            & (n_dot_d > cos_cone)
        )
        t_obs = np.full(m, np.inf)
        np.minimum.at(t_obs, qi[on_ray], t[on_ray])
        first = np.full(m, -1, dtype=np.int64)
        order = np.flatnonzero(on_ray)
        hit = t[order] <= t_obs[qi[order]]
        first[qi[order[hit]]] = pj[order[hit]]
        observed = first >= 0
        # Inferred opposite: extent of the band occupancy along d up to the first gap.
        n_bins = int(np.ceil(g.stroke_m / p.band_bin_m)) + p.band_gap_bins + 1
        in_band = (
            (np.abs(lat) < p.band_half_width_m)
            & (vert > -p.ray_radius_m)
            & (vert < p.band_height_m)
            & (t >= 0.0)
        )
        b = np.minimum((t[in_band] / p.band_bin_m).astype(np.int64), n_bins - 1)
        occ = np.zeros((m, n_bins), dtype=bool)
        occ[qi[in_band], b] = True
        occ[:, 0] = True
        support = np.bincount(qi[in_band], minlength=m).astype(np.float64)
        # Grasp depth: how far the near face rises above the contact (deep grasps hold, shallow ones tip).
        near_face = in_band & (t < p.band_bin_m * p.band_gap_bins)
        above = np.zeros(m)
        np.maximum.at(above, qi[near_face], vert[near_face])
        depth_score = np.clip(above / p.full_depth_m, 0.0, 1.0)
        empty = ~occ
        gap = np.ones((m, n_bins - p.band_gap_bins), dtype=bool)
        for k in range(p.band_gap_bins):
            gap &= empty[:, k : n_bins - p.band_gap_bins + k]
        t_gap = np.argmax(gap, axis=1) * p.band_bin_m
        t_inf = np.zeros(m)
        before_gap = in_band & (t < t_gap[qi])
        np.maximum.at(t_inf, qi[before_gap], t[before_gap])
        # A thin near wall facing a far wall across a cavity (a cup's rim) spans the cavity.
        hollow, t_far_wall = self._far_walls(qi, t, vert, n_dot_d, in_band, before_gap, t_gap, t_inf)
        t_inf = np.where(hollow, t_far_wall, t_inf)
        before_gap = in_band & (t <= t_inf[qi])
        # A far edge whose normals already turn away along d (a sphere's horizon seen from above) continues
        # beyond the visible extent; a flat top ending in a sharp edge does not.
        edge = before_gap & (t >= t_inf[qi] - p.band_bin_m)
        n_edge = np.bincount(qi[edge], minlength=m)
        turn = np.bincount(qi[edge], weights=np.clip(n_dot_d[edge], 0.0, 1.0), minlength=m) / np.maximum(
            n_edge, 1
        )
        edge_top = np.full(m, -np.inf)
        np.maximum.at(edge_top, qi[edge], vert[edge])
        beyond = (
            contacts.points + (t_inf + p.edge_probe_m)[:, None] * d + np.maximum(edge_top, 0.0)[:, None] * up
        )
        seen_past_edge = seen_through(frame, beyond, p.occlusion_margin_m)
        # A profile that is an arc (a cylinder lying down, a sphere) continues along its circle beyond
        # the horizon of the view: its far side at the contact's height is where the circle comes back
        # down. Other profiles (a box's face and top) keep the visible extent, stretched by the turn
        # of the normals at its far edge.
        a, b, r, rms, span = profile_circles(qi[before_gap], t[before_gap], vert[before_gap], m)
        with np.errstate(invalid="ignore"):
            circular = (
                (rms <= p.arc_max_rms_frac * r)
                & (r >= p.arc_min_radius_m)
                & (span >= np.radians(p.arc_min_span_deg))
                & (a > 0.0)
                & (r > np.abs(b))
                & ~hollow
            )
        t_arc = np.where(circular, a + np.sqrt(np.maximum(r * r - b * b, 0.0)), 0.0)
        # Otherwise the true edge lies on average half a sampling cell beyond the last point, and the
        # fingers clear the safety extra beyond it (the arc's far side is estimated, not assumed).
        measured = np.where(
            circular,
            np.maximum(t_arc, t_inf),
            t_inf * (1.0 + p.curved_extension * turn) + 0.5 * p.search_cell_m,
        )
        t_inf = measured + np.where(circular, 0.0, p.inferred_width_extra_m)
        inferable = gap.any(axis=1) & seen_past_edge & (measured > g.min_width_m) & (t_inf < g.stroke_m)
        keep = observed | inferable
        n_far = np.where(observed[:, None], search.normals[np.maximum(first, 0)], 0.0)
        mu = np.where(observed[:, None], d + n_far, d)
        mu /= np.linalg.norm(mu, axis=1, keepdims=True)
        width = np.where(observed, t_obs, t_inf)
        s_near = _cone_score(np.einsum("ij,ij->i", inward, mu), cos_cone)
        # A curved far edge hints at the hidden far normal: the horizontal part of its mean normal.
        edge_mean = _group_sum(qi[edge], search.normals[pj[edge]], m) / np.maximum(n_edge, 1)[:, None]
        edge_h = edge_mean * np.array([1.0, 1.0, 0.0])
        edge_h_norm = np.linalg.norm(edge_h, axis=1)
        hint = np.einsum("ij,ij->i", edge_h, d) / np.maximum(edge_h_norm, 1e-12)
        s_hint = np.where((edge_h_norm > p.curved_edge_min_tilt) & ~hollow, _cone_score(hint, cos_cone), 1.0)
        s_far = np.where(
            observed,
            _cone_score(np.einsum("ij,ij->i", n_far, mu), cos_cone),
            p.inferred_antipodality * s_hint,
        )
        antipodal = np.sqrt(s_near * s_far)
        k_near = vmf_kappa_from_resultant(contacts.consistency, p.kappa_cap) * contacts.view_cos
        k_far = np.where(
            observed,
            vmf_kappa_from_resultant(search.consistency[np.maximum(first, 0)], p.kappa_cap)
            * search.view_cos[np.maximum(first, 0)],
            p.inferred_kappa_factor * k_near,
        )
        kappa = np.minimum(k_near, k_far) * support / (support + p.support_half_points)
        keep &= antipodal > 0.0
        nominal = np.where(observed, t_obs, measured)
        grip = antipodal * (1.0 - p.depth_weight + p.depth_weight * depth_score)
        return contacts.points[keep], mu[keep], width[keep], nominal[keep], grip[keep], kappa[keep]

    def _far_walls(
        self,
        qi: NDArray[np.int64],
        t: NDArray[np.float64],
        vert: NDArray[np.float64],
        n_dot_d: NDArray[np.float64],
        in_band: NDArray[np.bool_],
        before_gap: NDArray[np.bool_],
        t_gap: NDArray[np.float64],
        t_near: NDArray[np.float64],
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Whether each contact's near part is a thin wall with a far wall across a cavity, and where
        that far wall ends along d (m): a cup or bowl seen over its rim.

        The near part (the band up to the first gap) must be at most ``wall_max_thickness_m`` deep; beyond
        the gap, points at the near rim's height (within ``rim_level_m``) form a rim at most that deep,
        and the surface between the gap and that rim faces back towards the contact on average (the
        inside of the far wall). Two thin objects standing close, of the same height, look the same
        from one view.

        Args:
            qi: per (contact, search point) pair: the contact's index.
            t: per pair: the point's coordinate along the contact's d (m).
            vert: per pair: its coordinate along up (m).
            n_dot_d: per pair: the point's normal along d.
            in_band: per pair: whether the point lies in the contact's band.
            before_gap: pairs up to the first gap along d.
            t_gap: (M,) where each contact's first gap starts along d (m).
            t_near: (M,) extent of each contact's near part (m).

        Returns:
            (M,) whether the contact faces a cavity, and (M,) the far end of the far wall's rim (m).

        """
        p = self.params
        m = len(t_near)
        near_top = np.full(m, -np.inf)
        np.maximum.at(near_top, qi[before_gap], vert[before_gap])
        far = in_band & (t >= t_gap[qi]) & (t < p.gripper.stroke_m)
        rim = far & (np.abs(vert - near_top[qi]) <= p.rim_level_m)
        lo = np.full(m, np.inf)
        hi = np.full(m, -np.inf)
        np.minimum.at(lo, qi[rim], t[rim])
        np.maximum.at(hi, qi[rim], t[rim])
        inside = far & (t <= hi[qi])
        n_inside = np.bincount(qi[inside], minlength=m)
        facing = np.bincount(qi[inside], weights=n_dot_d[inside], minlength=m) / np.maximum(n_inside, 1)
        hollow = (
            (t_near <= p.wall_max_thickness_m)
            & (np.bincount(qi[rim], minlength=m) >= 3)
            & (hi - lo <= p.wall_max_thickness_m)
            & (facing <= -p.cavity_min_facing)
        )
        return hollow, np.where(hollow, hi, 0.0)
