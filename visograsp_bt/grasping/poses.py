"""From a contact grasp to a 6-DoF gripper pose (paper §IV-D): x = baseline, z = approach, y = z x x."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import GraspPose, GraspSet, OrientedBox, approach_directions
from visograsp_bt.grasping.gripper import GripperModel

DEFAULT_GRIPPER = GripperModel()
"""The gripper model used when none is given."""

Reachable = Callable[[Mat4], bool]
"""Answers whether the arm can put its TCP at ``T_world_grasp`` (e.g. an IK check)."""


@dataclass(frozen=True)
class PoseParams:
    """Which approach bins are acceptable.

    Attributes:
        min_bin_score: smallest mean approach-bin score (collision-free fraction) to consider a bin.
        max_tilt_deg: largest angle between the approach and world "down" (90 = horizontal approach).
        table_z_m: height of the table top (m).
        table_clearance_m: the gripper stays this high above the table; near it the TCP backs off
            against the approach by up to the gripper's ``max_tcp_rise_m`` (m).
        obstacle_shrink_m: the fingers must stay out of the other objects' estimated boxes shrunk by
            this on every side (m): a box from a few views is a little larger than the object.
        point_clearance_m: ... and this far from every surface point seen of the other objects (m): a
            box shrunk for its own uncertainty lets a finger graze a rim the camera saw.
        finger_floor_z_m: no part of the fingers may reach below this height (m); -inf (the default)
            sets no floor beyond the table. A grasp on an object whose lower part was never seen keeps
            its fingers out of the unseen space below it (what hides there may be the target).

    """

    min_bin_score: float = 0.5
    max_tilt_deg: float = 80.0
    table_z_m: float = 0.0
    table_clearance_m: float = 0.003
    obstacle_shrink_m: float = 0.005
    point_clearance_m: float = 0.002
    finger_floor_z_m: float = -np.inf


def grasp_pose(
    grasps: GraspSet,
    index: int,
    bin_index: int,
    *,
    params: PoseParams = PoseParams(),
    gripper: GripperModel = DEFAULT_GRIPPER,
    object_id: int = -1,
) -> GraspPose:
    """The gripper pose of grasp ``index`` approached along bin ``bin_index``.

    The grasp centre is t = c + (w/2) mu; the TCP (between the fingers, in the middle of the pads)
    sits ``gripper.tcp_depth_m`` beyond it along the approach, backed off against the approach where the
    fingertips would otherwise come closer to the table than ``params.table_clearance_m``.

    Args:
        grasps: the grasp set (world frame).
        index: row of the grasp.
        bin_index: approach bin, see :func:`approach_directions`.
        params: table height and clearance.
        gripper: the gripper model.
        object_id: object of O' the grasp belongs to.

    Returns:
        The pose with the estimated object width w (the grasp primitive adds its opening margin),
        q and kappa.

    """
    x = grasps.baseline_mu[index] / np.linalg.norm(grasps.baseline_mu[index])
    z = approach_directions(x[None, :], grasps.approach_scores.shape[1])[0, bin_index]
    y = np.cross(z, x)
    center = grasps.contacts[index] + 0.5 * grasps.widths[index] * x
    half_open = 0.5 * gripper.opening_m(float(grasps.widths[index]))
    low = gripper.lowest_z_m(
        np.array(center[2]), np.array(half_open), np.array(x[2]), np.array(y[2]), np.array(z[2])
    )
    rise = gripper.tcp_rise_m(low, np.array(z[2]), params.table_z_m + params.table_clearance_m)
    tcp = center + (gripper.tcp_depth_m - float(np.where(np.isfinite(rise), rise, 0.0))) * z
    return GraspPose(
        T_world_grasp=make_transform(np.column_stack([x, y, z]), tcp),
        width_m=float(grasps.widths[index]),
        quality=float(grasps.quality[index]),
        kappa=float(grasps.kappa[index]),
        object_id=object_id,
    )


def ranked_bins(grasps: GraspSet, index: int, *, params: PoseParams = PoseParams()) -> NDArray[np.int64]:
    """Acceptable approach bins of grasp ``index``, best first (score, then closeness to top-down)."""
    K = grasps.approach_scores.shape[1]
    scores = grasps.approach_scores[index]
    down_cos = -approach_directions(grasps.baseline_mu[index][None, :], K)[0, :, 2]
    ok = (scores >= params.min_bin_score) & (down_cos >= np.cos(np.radians(params.max_tilt_deg)))
    bins = np.flatnonzero(ok)
    return bins[np.lexsort((-down_cos[bins], -scores[bins]))]


def select_pose(
    grasps: GraspSet,
    index: int,
    *,
    params: PoseParams = PoseParams(),
    gripper: GripperModel = DEFAULT_GRIPPER,
    reachable: Reachable | None = None,
    object_id: int = -1,
    obstacles: Sequence[OrientedBox] = (),
    obstacle_points: NDArray[np.float64] | None = None,
) -> GraspPose | None:
    """The best acceptable, reachable approach of grasp ``index`` as a pose, or None if there is none.

    Args:
        grasps: the grasp set (world frame).
        index: row of the grasp.
        params: acceptable bins, table and obstacle margins.
        gripper: the gripper model.
        reachable: IK check of a TCP pose; every pose is reachable when None.
        object_id: object of O' the grasp belongs to.
        obstacles: estimated boxes of the other objects: an approach whose fingers enter one (shrunk by
            ``params.obstacle_shrink_m``) is skipped. The grasp's collision check saw only the frame's
            surfaces; a neighbour's far side, hidden in that frame, is known from the object list.
        obstacle_points: (M, 3) surface points seen of the other objects (world, m): an approach whose
            fingers come within ``params.point_clearance_m`` of one is skipped. The only check for a
            container of the grasped object, whose box holds the object itself.

    Returns:
        The pose, or None.

    """
    for k in ranked_bins(grasps, index, params=params):
        pose = grasp_pose(grasps, index, int(k), params=params, gripper=gripper, object_id=object_id)
        if fingers_enter(pose, obstacles, gripper=gripper, shrink_m=params.obstacle_shrink_m):
            continue
        if obstacle_points is not None and fingers_near(
            pose, obstacle_points, gripper=gripper, clearance_m=params.point_clearance_m
        ):
            continue
        if fingers_below(pose, params.finger_floor_z_m, gripper=gripper):
            continue
        if reachable is None or reachable(pose.T_world_grasp):
            return pose
    return None


def fingers_enter(
    pose: GraspPose,
    boxes: Sequence[OrientedBox],
    *,
    gripper: GripperModel = DEFAULT_GRIPPER,
    shrink_m: float = 0.0,
) -> bool:
    """Whether the fingers of ``pose`` enter any of ``boxes`` shrunk by ``shrink_m`` on every side."""
    if not boxes:
        return False
    points = gripper.finger_points(pose.T_world_grasp, pose.width_m)
    return any(bool(box.contains(points, margin_m=-shrink_m).any()) for box in boxes)


def fingers_below(pose: GraspPose, floor_z_m: float, *, gripper: GripperModel = DEFAULT_GRIPPER) -> bool:
    """Whether any part of the space the fingers of ``pose`` sweep lies below ``floor_z_m``."""
    if not np.isfinite(floor_z_m):
        return False
    return bool(gripper.finger_points(pose.T_world_grasp, pose.width_m)[:, 2].min() < floor_z_m)


def fingers_near(
    pose: GraspPose,
    points_world: NDArray[np.float64],
    *,
    gripper: GripperModel = DEFAULT_GRIPPER,
    clearance_m: float = 0.0,
) -> bool:
    """Whether any of ``points_world`` (M, 3) lies within ``clearance_m`` of the space the fingers of
    ``pose`` sweep when closing (the boxes :meth:`GripperModel.finger_points` fills).
    """
    if len(points_world) == 0:
        return False
    T = pose.T_world_grasp
    local = (np.asarray(points_world, dtype=float) - T[:3, 3]) @ T[:3, :3]
    half_open = 0.5 * gripper.opening_m(pose.width_m)
    inner = min(0.5 * pose.width_m, half_open) - clearance_m
    outer = half_open + gripper.finger_thickness_m + clearance_m
    x = np.abs(local[:, 0])
    hit = (
        (x >= inner)
        & (x <= outer)
        & (np.abs(local[:, 1]) <= 0.5 * gripper.finger_width_m + clearance_m)
        & (local[:, 2] >= gripper.palm_face_m - clearance_m)
        & (local[:, 2] <= gripper.tip_m + clearance_m)
    )
    return bool(hit.any())
