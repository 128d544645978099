"""The geometric antipodal generator on analytic depth images of boxes and cylinders."""

from __future__ import annotations

import numpy as np
import pytest

from visograsp_bt.core.types import CameraIntrinsics, OrientedBox, RGBDFrame
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.grasping.geometric_generator import (
    GeometricGraspGenerator,
    GeometricParams,
    profile_circles,
)
from visograsp_bt.grasping.synthetic import Box, Cup, Cylinder, Sphere, render_depth

INTR = CameraIntrinsics.femto_mega()
VIEW = view_on_sphere([0.0, 0.0, 0.03], 0.45, 45.0, 180.0)
BOX = Box((0.0, 0.0), (0.05, 0.07, 0.06), yaw_rad=np.pi / 4)


def box_axes(box: Box) -> np.ndarray:
    c, s = np.cos(box.yaw_rad), np.sin(box.yaw_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0]])


@pytest.fixture(scope="module")
def box_grasps():
    return GeometricGraspGenerator().generate(render_depth([BOX], INTR, VIEW))


def inferred_box_widths() -> np.ndarray:
    """BOX's x and y extents as one view infers them: plus the safety extra, within the near clearance."""
    p = GeometricParams()
    widest = p.gripper.stroke_m - 2.0 * p.min_near_clearance_m
    return np.minimum(np.array(BOX.size_m[:2]) + p.inferred_width_extra_m, widest)


def test_box_yields_grasps_across_both_visible_faces_with_matching_widths(box_grasps) -> None:
    g = box_grasps
    assert len(g) > 10
    axes = box_axes(BOX)
    along = np.abs(g.baseline_mu @ axes.T)  # |cos| to the box's x and y axes
    on_x = along[:, 0] > 0.95
    on_y = along[:, 1] > 0.95
    assert on_x.sum() >= 3 and on_y.sum() >= 3
    assert (on_x | on_y).mean() > 0.9
    # From one view the far faces are hidden: widths are the measured extent plus the safety extra,
    # but not so wide that the near finger loses its clearance within the stroke.
    expected = inferred_box_widths()
    np.testing.assert_allclose(np.median(g.widths[on_x]), expected[0], atol=0.004)
    np.testing.assert_allclose(np.median(g.widths[on_y]), expected[1], atol=0.004)


def test_outputs_are_well_formed(box_grasps) -> None:
    g = box_grasps
    np.testing.assert_allclose(np.linalg.norm(g.baseline_mu, axis=1), 1.0)
    assert g.approach_scores.shape == (len(g), GeometricParams().num_bins)
    assert np.all((g.quality >= 0.0) & (g.quality <= 1.0))
    assert np.all(g.kappa > 0.0) and np.all(g.kappa <= GeometricParams().kappa_cap)
    assert np.all((g.widths > 0.0) & (g.widths <= GeometricParams().gripper.stroke_m))
    # Grasp centres lie inside the box (grown a little).
    half = np.array(BOX.size_m) / 2.0 + GeometricParams().inferred_width_extra_m
    local = (g.centers[:, :2] - np.array(BOX.center_xy)) @ box_axes(BOX)[:, :2].T
    assert np.all(np.abs(local) <= half[:2]) and np.all(g.centers[:, 2] < BOX.size_m[2] + 0.005)


def test_top_down_approach_is_free_for_a_box_but_bottom_approaches_are_not(box_grasps) -> None:
    g = GeometricParams().gripper
    # From above, the palm face stays clear of the box top when the grasp centre is within finger reach.
    reach = BOX.size_m[2] + g.palm_face_m
    high = (box_grasps.quality > 0.0) & (box_grasps.centers[:, 2] > reach)
    low = (box_grasps.quality > 0.0) & (box_grasps.centers[:, 2] < reach - 0.01)
    K = box_grasps.approach_scores.shape[1]
    assert high.sum() > 5 and box_grasps.approach_scores[high, 0].mean() > 0.9  # bin 0: from above
    assert box_grasps.approach_scores[low, 0].max(initial=0.0) == 0.0  # palm would hit the top
    assert box_grasps.approach_scores[:, K // 2].max() == 0.0  # from below: through the table


def test_a_view_from_straight_above_grasps_under_the_rims() -> None:
    # Straight down no side is seen: contacts come from the rims of the top, on the sides below them.
    above = view_on_sphere([0.0, 0.0, 0.03], 0.4, 89.9, 180.0)
    g = GeometricGraspGenerator().generate(render_depth([BOX], INTR, above))
    good = g.quality > 0.5
    assert good.sum() >= 10
    along = np.abs(g.baseline_mu[good] @ box_axes(BOX).T)
    expected = inferred_box_widths()
    for axis in (0, 1):
        on = along[:, axis] > 0.95
        assert on.sum() >= 3
        np.testing.assert_allclose(np.median(g.widths[good][on]), expected[axis], atol=0.005)
    # The contacts sit on the sides, at most the deepest rim depth below the top; a vertical approach is free.
    deepest = max(GeometricParams().rim_grasp_depths_m)
    assert np.all(g.contacts[good, 2] <= BOX.size_m[2] + 0.002)
    assert np.all(g.contacts[good, 2] >= BOX.size_m[2] - deepest - 0.002)
    assert g.approach_scores[good, 0].mean() > 0.9


def test_a_face_cut_off_by_the_image_border_gives_no_width() -> None:
    # A long bar seen from close above: its ends lie outside the image, so its length is unknown and
    # no grasp may close along it (the visible part would pass for a graspable width).
    bar = Box((0.0, 0.0), (0.05, 0.40, 0.06))
    close = view_on_sphere([0.0, 0.0, 0.06], 0.12, 89.9, 180.0)
    frame = render_depth([bar], INTR, close)
    g = GeometricGraspGenerator().generate(frame)
    assert len(g) > 0
    assert np.all(np.abs(g.baseline_mu[:, 1]) < 0.5)  # across the bar only


def test_cylinder_widths_match_its_diameter() -> None:
    cyl = Cylinder((0.02, -0.03), 0.03, 0.1)
    g = GeometricGraspGenerator().generate(render_depth([cyl], INTR, VIEW))
    assert len(g) > 5
    np.testing.assert_allclose(
        np.median(g.widths), 2 * cyl.radius_m + GeometricParams().inferred_width_extra_m, atol=0.004
    )


def test_depth_noise_lowers_kappa() -> None:
    frame = render_depth([BOX], INTR, VIEW)
    rng = np.random.default_rng(3)
    noisy = RGBDFrame(
        frame.color,
        (frame.depth_m + rng.normal(0.0, 0.002, frame.depth_m.shape)).astype(np.float32),
        frame.intrinsics,
        frame.T_world_camera,
        0.0,
    )
    gen = GeometricGraspGenerator(params=GeometricParams(min_consistency=0.0))
    assert np.median(gen.generate(noisy).kappa) < 0.7 * np.median(gen.generate(frame).kappa)


def test_roi_restricts_contacts_and_empty_scene_gives_no_grasps() -> None:
    other = Box((0.0, 0.15), (0.04, 0.04, 0.08))
    frame = render_depth([BOX, other], INTR, VIEW)
    roi = OrientedBox(np.array([0.0, 0.15, 0.04]), np.eye(3), np.array([0.04, 0.04, 0.08]))
    g = GeometricGraspGenerator().generate(frame, roi=roi)
    assert len(g) > 0 and np.all(g.contacts[:, 1] > 0.1)
    assert len(GeometricGraspGenerator().generate(render_depth([], INTR, VIEW))) == 0


def test_objects_wider_than_the_stroke_give_no_grasp_across_them() -> None:
    big = Box((0.0, 0.0), (0.12, 0.12, 0.05))
    g = GeometricGraspGenerator().generate(render_depth([big], INTR, VIEW))
    assert np.all(g.widths < GeometricParams().gripper.stroke_m)
    assert len(g) == 0 or np.all(np.abs(g.baseline_mu[:, 2]) > 0.3)


def test_profile_circles_recover_an_arc_and_reject_a_face_and_top() -> None:
    angle = np.radians(np.linspace(100.0, 200.0, 30))
    arc_x, arc_y = 0.03 + 0.035 * np.cos(angle), 0.01 + 0.035 * np.sin(angle)
    corner_x = np.concatenate([np.zeros(10), np.linspace(0.0, 0.05, 20)])  # a box's near face, then its top
    corner_y = np.concatenate([np.linspace(0.0, 0.03, 10), np.full(20, 0.03)])
    group = np.repeat([0, 1], [30, 30])
    a, b, r, rms, span = profile_circles(
        group, np.concatenate([arc_x, corner_x]), np.concatenate([arc_y, corner_y]), 3
    )
    np.testing.assert_allclose([a[0], b[0], r[0]], [0.03, 0.01, 0.035], atol=1e-9)
    assert rms[0] < 1e-9 and np.degrees(span[0]) == pytest.approx(100.0)
    assert rms[1] > GeometricParams().arc_max_rms_frac * r[1]
    assert np.isnan(r[2])  # a group without points has no circle


@pytest.mark.parametrize("elevation_deg", [45.0, 60.0])
def test_a_spheres_far_side_beyond_the_horizon_comes_from_its_profile_arc(elevation_deg: float) -> None:
    sphere = Sphere((0.0, 0.0), 0.0375)  # a 75 mm ball: 10 mm short of the stroke
    view = view_on_sphere([0.0, 0.0, 0.03], 0.45, elevation_deg, 180.0)
    g = GeometricGraspGenerator().generate(render_depth([sphere], INTR, view))
    good = g.quality > 0.5
    assert good.sum() >= 5
    center = np.array([0.0, 0.0, sphere.radius_m])
    chord = 2.0 * np.sqrt(sphere.radius_m**2 - (g.contacts[good, 2] - center[2]) ** 2)
    np.testing.assert_allclose(g.widths[good], chord, atol=0.004)


def test_a_cup_is_grasped_around_its_cavity_with_both_fingers_outside() -> None:
    cup = Cup((0.0, 0.0), 0.029, 0.09)  # the red cup of paper scene 1: the far outer wall is never seen
    view = view_on_sphere([0.0, 0.0, 0.05], 0.45, 45.0, 180.0)
    frame = render_depth([cup], INTR, view)
    across = GeometricGraspGenerator().generate(frame)
    wide = across.quality > 0.5
    assert wide.sum() >= 3
    assert np.all(across.widths[wide] >= 2 * cup.radius_m)
    assert np.all(across.widths[wide] <= 2 * cup.radius_m + GeometricParams().inferred_width_extra_m + 0.005)
    without = GeometricGraspGenerator(params=GeometricParams(cavity_min_facing=2.0)).generate(frame)
    assert not np.any((without.quality > 0.5) & (without.widths >= 2 * cup.radius_m))
