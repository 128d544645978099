"""Contact grasp -> 6-DoF gripper pose (x = baseline, z = approach, y = z x x)."""

from __future__ import annotations

import numpy as np
import pytest

from visograsp_bt.core.types import GraspSet, OrientedBox, approach_directions
from visograsp_bt.grasping.gripper import GripperModel
from visograsp_bt.grasping.poses import (
    PoseParams,
    fingers_below,
    fingers_enter,
    fingers_near,
    grasp_pose,
    ranked_bins,
    select_pose,
)

K = 8


def one_grasp(mu=(1.0, 0.0, 0.0), scores=None, width=0.04) -> GraspSet:
    s = np.ones((1, K)) if scores is None else np.atleast_2d(scores).astype(float)
    return GraspSet(
        np.array([[0.1, 0.2, 0.08]]),
        np.array([mu], dtype=float),
        np.array([30.0]),
        s,
        np.array([width]),
        np.array([0.7]),
    )


@pytest.mark.parametrize("mu", [(1.0, 0.0, 0.0), (0.0, 0.6, 0.8), (0.3, -0.4, 0.2), (0.0, 0.0, 1.0)])
@pytest.mark.parametrize("bin_index", [0, 3, 5])
def test_pose_is_orthonormal_right_handed_and_centred(mu, bin_index) -> None:
    g = one_grasp(mu=tuple(np.asarray(mu) / np.linalg.norm(mu)))
    gripper = GripperModel(tcp_depth_m=0.01)
    pose = grasp_pose(g, 0, bin_index, gripper=gripper)
    R = pose.T_world_grasp[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], g.baseline_mu[0], atol=1e-12)
    approach = approach_directions(g.baseline_mu, K)[0, bin_index]
    np.testing.assert_allclose(R[:, 2], approach, atol=1e-12)
    np.testing.assert_allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]), atol=1e-12)
    center = g.contacts[0] + 0.5 * g.widths[0] * g.baseline_mu[0]
    np.testing.assert_allclose(pose.T_world_grasp[:3, 3], center + gripper.tcp_depth_m * approach, atol=1e-12)
    assert pose.width_m == pytest.approx(0.04)
    assert pose.quality == pytest.approx(0.7) and pose.kappa == pytest.approx(30.0)


def test_bin_zero_approaches_from_above_and_is_preferred() -> None:
    g = one_grasp()
    pose = grasp_pose(g, 0, 0)
    np.testing.assert_allclose(pose.T_world_grasp[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    assert ranked_bins(g, 0)[0] == 0


def test_ranked_bins_drop_blocked_and_upward_approaches() -> None:
    scores = np.ones(K)
    scores[0] = 0.0
    bins = ranked_bins(one_grasp(scores=scores), 0, params=PoseParams(max_tilt_deg=80.0))
    assert 0 not in bins
    down = -approach_directions(np.array([[1.0, 0.0, 0.0]]), K)[0, :, 2]
    assert np.all(down[bins] >= np.cos(np.radians(80.0)))
    assert list(bins) == sorted(bins, key=lambda k: -down[k])


def test_select_pose_skips_unreachable_approaches() -> None:
    g = one_grasp()
    first = ranked_bins(g, 0)[0]
    blocked = grasp_pose(g, 0, int(first)).T_world_grasp
    pose = select_pose(g, 0, reachable=lambda T: not np.allclose(T, blocked))
    assert pose is not None and not np.allclose(pose.T_world_grasp, blocked)
    assert select_pose(g, 0, reachable=lambda T: False) is None


def _low_grasp() -> GraspSet:
    """One horizontal 4 cm grasp whose centre lies 12 mm above the table."""
    return GraspSet(
        np.array([[0.0, 0.0, 0.012]]),
        np.array([[1.0, 0.0, 0.0]]),
        np.array([5.0]),
        np.ones((1, K)),
        np.array([0.04]),
        np.array([0.8]),
    )


def test_low_grasps_back_off_to_clear_the_table() -> None:
    g = _low_grasp()
    gripper = GripperModel(max_tcp_rise_m=0.015)
    params = PoseParams()
    pose = grasp_pose(g, 0, 0, params=params, gripper=gripper)
    tcp_z = pose.T_world_grasp[2, 3]
    # Top-down: the fingertips (tip_m ahead of the TCP) end exactly at the clearance height.
    assert tcp_z - gripper.tip_m == pytest.approx(params.table_z_m + params.table_clearance_m)
    assert 0.0 < tcp_z - 0.012 <= gripper.max_tcp_rise_m


def test_without_allowed_back_off_a_low_grasp_keeps_its_centre() -> None:
    g = _low_grasp()
    pose = grasp_pose(g, 0, 0, gripper=GripperModel(max_tcp_rise_m=0.0))
    np.testing.assert_allclose(pose.T_world_grasp[:3, 3], [0.02, 0.0, 0.012])


def test_fingers_stay_out_of_the_neighbours_boxes() -> None:
    # A grasp closing along x from a contact at (0.1, 0.2, 0.08), 4 cm wide: centred at x = 0.12.
    g = one_grasp()
    pose = grasp_pose(g, 0, 0)
    gripper = GripperModel()
    half_open = 0.5 * gripper.opening_m(0.04)
    points = gripper.finger_points(pose.T_world_grasp, 0.04)
    offsets = np.abs(points[:, 0] - 0.12)
    # The fingers sweep from the pre-shape in to the estimated contacts.
    assert offsets.min() == pytest.approx(0.02) and offsets.max() == pytest.approx(
        half_open + gripper.finger_thickness_m
    )
    # A neighbour whose box reaches into the far finger's slab blocks this approach, not one beside it.
    identity = np.eye(3)
    x_box = 0.12 + half_open + gripper.finger_thickness_m - 0.004 + 0.03  # 4 mm into the finger
    neighbour = OrientedBox(np.array([x_box, 0.2, 0.05]), identity, np.array([0.06, 0.06, 0.10]))
    assert fingers_enter(pose, [neighbour], shrink_m=0.0)
    assert not fingers_enter(pose, [neighbour], shrink_m=0.006)  # within the box's own uncertainty
    aside = OrientedBox(np.array([0.12, 0.2 + 0.06, 0.05]), identity, np.array([0.06, 0.06, 0.10]))
    assert not fingers_enter(pose, [aside])
    # Every approach along x hits a neighbour on both sides: the grasp has no pose; along y it has.
    both = [
        neighbour,
        OrientedBox(np.array([0.24 - x_box, 0.2, 0.05]), identity, np.array([0.06, 0.06, 0.10])),
    ]
    exact = PoseParams(obstacle_shrink_m=0.0)
    assert select_pose(g, 0, obstacles=both, params=exact) is None
    assert select_pose(one_grasp(mu=(0.0, 1.0, 0.0)), 0, obstacles=both, params=exact) is not None


def test_fingers_keep_clear_of_the_surface_points_seen_of_neighbours() -> None:
    # The grasp of the test above, centred at x = 0.12, closing along x; its far finger's outer face
    # lies at half the opening plus the finger's thickness.
    g = one_grasp()
    pose = grasp_pose(g, 0, 0)
    gripper = GripperModel()
    outer = 0.12 + 0.5 * gripper.opening_m(0.04) + gripper.finger_thickness_m
    rim = np.array([[outer + 0.001, 0.2, 0.08]])  # a rim point 1 mm outside the finger
    assert fingers_near(pose, rim, clearance_m=0.002)
    assert not fingers_near(pose, rim, clearance_m=0.0)
    assert not fingers_near(pose, np.array([[outer + 0.02, 0.2, 0.08]]), clearance_m=0.002)
    assert not fingers_near(pose, np.zeros((0, 3)), clearance_m=0.002)
    # Between the fingers lies the grasped object itself: a point there is no collision
    assert not fingers_near(pose, np.array([[0.12, 0.2, 0.08]]), clearance_m=0.002)
    # Every approach of this grasp passes the rim point: no pose; without the points there is one
    assert select_pose(g, 0, obstacle_points=rim) is None
    assert select_pose(g, 0) is not None


def test_a_finger_floor_keeps_every_finger_above_it() -> None:
    g = one_grasp()  # contact at z 0.08, 40 mm wide: from above the fingertips reach 20 mm lower
    gripper = GripperModel()
    free = select_pose(g, 0)
    assert free is not None and free.T_world_grasp[2, 2] == pytest.approx(-1.0)
    assert fingers_below(free, 0.065, gripper=gripper) and not fingers_below(free, 0.055, gripper=gripper)
    assert not fingers_below(free, -np.inf, gripper=gripper)
    low_floor = select_pose(g, 0, params=PoseParams(finger_floor_z_m=0.055))
    assert low_floor is not None and np.allclose(low_floor.T_world_grasp, free.T_world_grasp)
    # 15 mm below the contact: every acceptable approach (within 80 deg of down) reaches lower
    assert select_pose(g, 0, params=PoseParams(finger_floor_z_m=0.065)) is None
