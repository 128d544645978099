"""Which approach bins of a contact grasp are free: the gripper's box model against a cloud and the table.

The approach directions of a grasp (c, mu, w) lie in the plane perpendicular to its baseline mu, at
angles 2 pi k / K from :func:`~visograsp_bt.core.types.approach_reference` (paper §IV-D, the Delta of
each grasp). Bin k is free when, approaching along it, neither finger, the palm nor the wrist camera
(the boxes of :class:`~visograsp_bt.grasping.gripper.GripperModel`, grown by a margin) contains a point
of the observed cloud, and the gripper can stay above the table. Both generators use it: the geometric
one as its collision score, the learned one to veto bins its network, trained without clutter, would
send into a neighbour.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import approach_directions, approach_reference
from visograsp_bt.grasping.gripper import GripperModel

BIN_TEST_GRASPS = 8
"""Grasps whose approach bins are tested together (keeps the per-bin temporaries in cache)."""


@dataclass(frozen=True)
class ApproachCheck:
    """The collision model of the approach-bin test.

    Attributes:
        num_bins: K approach bins.
        margin_m: the gripper boxes are grown by this on their outer sides (not the fingers' inner
            faces): a collision cloud voxelised to one point per cell may lie up to half a cell inside
            the obstacle's surface (m).
        table_min_z_m: fingers and palm must stay above this height (m): the table plus a clearance.
        gripper: the gripper model.

    """

    num_bins: int
    margin_m: float
    table_min_z_m: float
    gripper: GripperModel = field(default_factory=GripperModel)


def free_approach_bins(
    c: NDArray[np.float64],
    mu: NDArray[np.float64],
    width: NDArray[np.float64],
    points: NDArray[np.float64],
    check: ApproachCheck,
) -> NDArray[np.float64]:
    """(N, K) 1 for the approach bins of grasps (c, mu, width) where the gripper boxes touch neither
    ``points`` (M, 3, world) nor the table, else 0.

    The camera is checked on both sides of the palm (the jaws are symmetric, see :class:`GripperModel`).
    """
    g = check.gripper
    e = check.margin_m
    K = check.num_bins
    half_open = 0.5 * np.minimum(g.stroke_m, width + g.width_margin_m)
    center = c + 0.5 * width[:, None] * mu
    r = approach_reference(mu)
    s = np.cross(mu, r)
    theta = 2.0 * np.pi * np.arange(K) / K
    cos_t, sin_t = np.cos(theta).astype(np.float32), np.sin(theta).astype(np.float32)
    # Every (grasp, point) coordinate in the grasp's frame at once: three (N, P) products beat a radius
    # search plus per-pair gathers, as most points near a grasp lie outside its closing slab. Grasp-major
    # rows make each grasp's near points contiguous, so the pairs come from one flat index.
    pts = points.T
    x_all = np.abs(mu @ pts - np.einsum("ij,ij->i", center, mu)[:, None])
    rel_u = r @ pts - np.einsum("ij,ij->i", center, r)[:, None]
    rel_s = s @ pts - np.einsum("ij,ij->i", center, s)[:, None]
    ho_all = half_open[:, None]
    cam_c, cam_h = g.camera_center_m, g.camera_half_extents_m
    reach = g.reach_m() + abs(g.tcp_depth_m) + e
    radial_sq = rel_u * rel_u
    radial_sq += rel_s * rel_s
    # Between the fingers only the palm and the camera, which lie behind the palm face, can be hit.
    face = max(0.0, -(g.palm_face_m + g.tcp_depth_m))
    x_max = max(g.palm_half_x_m, abs(cam_c[0]) + cam_h[0])
    near = x_all <= np.maximum(ho_all + g.finger_thickness_m, x_max) + e
    near &= (x_all >= ho_all) | (radial_sq >= face * face)
    near &= x_all * x_all + radial_sq <= reach * reach
    flat = np.flatnonzero(near)
    qi = flat // near.shape[1]
    hits = np.zeros((len(c), K), dtype=bool)
    tcp = np.float32(g.tcp_depth_m)
    x_near = x_all.ravel()[flat]
    u_near = rel_u.ravel()[flat].astype(np.float32)
    s_near = rel_s.ravel()[flat].astype(np.float32)
    # A few grasps at a time: the (pairs, K) temporaries then stay in cache, and "any point hits bin k"
    # is one OR-reduction per grasp.
    bounds = np.searchsorted(qi, np.arange(0, len(c) + BIN_TEST_GRASPS, BIN_TEST_GRASPS))
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if a == b:
            continue
        q = qi[a:b]
        x, ho = x_near[a:b, None], half_open[q][:, None]
        ru, rs = u_near[a:b, None], s_near[a:b, None]
        z = ru * cos_t
        z += rs * sin_t
        z -= tcp
        y = ru * sin_t
        y -= rs * cos_t
        abs_y = np.abs(y)
        slab = (x >= ho) & (x <= ho + g.finger_thickness_m + e)
        hit = slab & (abs_y <= 0.5 * g.finger_width_m + e) & (z <= g.tip_m + e) & (z >= g.palm_face_m)
        hit |= (  # palm
            (x <= g.palm_half_x_m + e)
            & (abs_y <= g.palm_half_y_m + e)
            & (z < g.palm_face_m)
            & (z >= g.palm_face_m - g.palm_checked_depth_m - e)
        )
        hit |= (  # camera
            (np.abs(x - cam_c[0]) <= cam_h[0] + e)
            & (np.abs(abs_y - abs(cam_c[1])) <= cam_h[1] + e)
            & (np.abs(z - cam_c[2]) <= cam_h[2] + e)
        )
        starts = np.flatnonzero(np.r_[True, q[1:] != q[:-1]])
        hits[q[starts]] = np.logical_or.reduceat(hit, starts, axis=0)
    return (~hits & _above_table(center, mu, r, s, half_open, cos_t, sin_t, check)).astype(np.float64)


def _above_table(
    center: NDArray[np.float64],
    mu: NDArray[np.float64],
    r: NDArray[np.float64],
    s: NDArray[np.float64],
    half_open: NDArray[np.float64],
    cos_t: NDArray[np.float32],
    sin_t: NDArray[np.float32],
    check: ApproachCheck,
) -> NDArray[np.bool_]:
    """(N, K) whether the gripper clears the table for every approach bin (backing off if allowed)."""
    g = check.gripper
    a = cos_t[None, :, None] * r[:, None, :] + sin_t[None, :, None] * s[:, None, :]
    yz = np.cross(a, mu[:, None, :])[..., 2]
    low = g.lowest_z_m(center[:, 2:3], half_open[:, None], mu[:, 2:3], yz, a[..., 2])
    return np.isfinite(g.tcp_rise_m(low, a[..., 2], check.table_min_z_m))


def acceptable_bins(mu: NDArray[np.float64], num_bins: int, max_tilt_deg: float) -> NDArray[np.bool_]:
    """(N, K) whether bin k of each baseline approaches within ``max_tilt_deg`` of world down."""
    down = -approach_directions(mu, num_bins)[..., 2]
    return down >= np.cos(np.radians(max_tilt_deg)) - 1e-12


def bins_freed_by_removal(
    c: NDArray[np.float64],
    mu: NDArray[np.float64],
    width: NDArray[np.float64],
    own_points: NDArray[np.float64],
    neighbour_points: dict[int, NDArray[np.float64]],
    check: ApproachCheck,
    *,
    max_tilt_deg: float = 90.0,
) -> dict[int, int]:
    """For each neighbour, how many acceptable approach bins of the grasps (c, mu, width) would be free
    without its points that are blocked with them (the object's own points and the table stay).

    Args:
        c: (N, 3) contacts of grasps on one object (world frame, m).
        mu: (N, 3) their unit baselines.
        width: (N,) their widths (m).
        own_points: (M, 3) surface points of that object.
        neighbour_points: surface points of each other object, by id.
        check: the collision model.
        max_tilt_deg: only bins within this angle of world down count.

    Returns:
        Bins freed per neighbour id, 0 for those that block nothing.

    """
    if len(c) == 0:
        return dict.fromkeys(neighbour_points, 0)
    ok = acceptable_bins(mu, check.num_bins, max_tilt_deg)
    every = np.vstack([own_points.reshape(-1, 3), *(p.reshape(-1, 3) for p in neighbour_points.values())])
    blocked = (free_approach_bins(c, mu, width, every, check) == 0.0) & ok
    freed: dict[int, int] = {}
    for object_id in neighbour_points:
        rest = [own_points.reshape(-1, 3)] + [
            p.reshape(-1, 3) for j, p in neighbour_points.items() if j != object_id
        ]
        free = free_approach_bins(c, mu, width, np.vstack(rest), check) > 0.0
        freed[object_id] = int((blocked & free).sum())
    return freed
