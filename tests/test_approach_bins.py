"""The approach-bin collision test both generators share: finger, palm and table, bin by bin."""

from __future__ import annotations

import numpy as np

from visograsp_bt.grasping.approach_bins import (
    ApproachCheck,
    acceptable_bins,
    bins_freed_by_removal,
    free_approach_bins,
)
from visograsp_bt.grasping.gripper import GripperModel

K = 8
GRIPPER = GripperModel()
CHECK = ApproachCheck(num_bins=K, margin_m=0.005, table_min_z_m=0.003, gripper=GRIPPER)
# One grasp closing along world x on a 4 cm object centred 10 cm above the table: bin 0 approaches
# straight down (approach_reference), bin K/2 from below, bins K/4 and 3K/4 horizontally along -+y.
C = np.array([[-0.02, 0.0, 0.10]])
MU = np.array([[1.0, 0.0, 0.0]])
WIDTH = np.array([0.04])
FINGER_X = 0.5 * (0.04 + GRIPPER.width_margin_m) + 0.5 * GRIPPER.finger_thickness_m


def bins(points: list[tuple[float, float, float]]) -> np.ndarray:
    cloud = np.array(points, dtype=float).reshape(-1, 3)
    return free_approach_bins(C, MU, WIDTH, cloud, CHECK)[0]


def test_open_space_frees_the_top_and_the_table_blocks_from_below() -> None:
    free = bins([])
    assert free.shape == (K,)
    assert free[0] == 1.0 and free[K // 4] == 1.0 and free[3 * K // 4] == 1.0
    assert free[K // 2] == 0.0  # from below the palm would be under the table


def test_the_object_between_the_fingers_blocks_nothing() -> None:
    inside = [(x, y, z) for x in (-0.015, 0.0, 0.015) for y in (-0.01, 0.01) for z in (0.09, 0.11)]
    np.testing.assert_array_equal(bins(inside), bins([]))


def test_a_point_where_a_finger_descends_blocks_the_top_approach_only() -> None:
    above_finger = (FINGER_X, 0.0, 0.10 + 0.03)  # on the finger's path from above, 3 cm over the TCP
    free = bins([above_finger])
    assert free[0] == 0.0
    assert free[K // 4] == 1.0 and free[3 * K // 4] == 1.0


def test_a_point_beyond_the_finger_and_its_margin_blocks_nothing() -> None:
    beside = (FINGER_X + 0.5 * GRIPPER.finger_thickness_m + CHECK.margin_m + 0.002, 0.0, 0.13)
    np.testing.assert_array_equal(bins([beside]), bins([]))


def test_removal_frees_the_bins_only_the_removed_neighbour_blocked() -> None:
    over_finger = np.array([[FINGER_X, 0.0, 0.13]])  # blocks the top approach
    far_away = np.array([[0.3, 0.3, 0.05]])
    own = np.array([[-0.02, 0.0, 0.1], [0.02, 0.0, 0.1]])
    freed = bins_freed_by_removal(C, MU, WIDTH, own, {7: over_finger, 8: far_away}, CHECK, max_tilt_deg=80.0)
    assert freed[7] >= 1 and freed[8] == 0
    # two neighbours blocking the same bin: removing either alone frees nothing
    both = bins_freed_by_removal(C, MU, WIDTH, own, {7: over_finger, 9: over_finger + 0.001}, CHECK)
    assert both == {7: 0, 9: 0}


def test_only_bins_near_world_down_count() -> None:
    ok = acceptable_bins(MU, K, 80.0)[0]
    assert ok[0] and not ok[K // 2] and not ok[K // 4]  # down yes; from below and horizontal no
