"""RT-UMGF fusion algebra (paper §IV-D, Eqs. 7-11) and the fixes of the public code's defects."""

from __future__ import annotations

import numpy as np
import pytest

from visograsp_bt.core.transforms import look_at
from visograsp_bt.core.types import CameraIntrinsics, GraspSet, OrientedBox, RGBDFrame, SceneObject, flip_bins
from visograsp_bt.grasping.criteria import ExecutionCriteria, should_execute
from visograsp_bt.grasping.fusion import FusionParams, GraspBuffer

K = 6


def grasps(contacts, mus, *, kappa=10.0, width=0.05, quality=0.8, bins=None) -> GraspSet:
    c = np.atleast_2d(np.asarray(contacts, dtype=float))
    mu = np.atleast_2d(np.asarray(mus, dtype=float))
    mu = mu / np.linalg.norm(mu, axis=1, keepdims=True)
    n = len(c)
    delta = (
        np.tile(np.arange(K, dtype=float) / K, (n, 1)) if bins is None else np.atleast_2d(bins).astype(float)
    )
    return GraspSet(c, mu, np.full(n, kappa), delta, np.full(n, width), np.full(n, quality))


def test_two_views_of_the_same_grasp_fuse_into_one_with_kappa_summed() -> None:
    buf = GraspBuffer(K)
    buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0], kappa=10.0, quality=0.6), 0.0)
    stats = buf.update(grasps([0.004, 0.0, 0.05], [1.0, 0.1, 0.0], kappa=30.0, quality=0.9), 0.1)
    assert stats.proximal == 1 and stats.appended == 0 and len(buf) == 1
    g = buf.grasps()
    assert g.kappa[0] == pytest.approx(40.0)
    expected_mu = 10.0 * np.array([1.0, 0.0, 0.0]) + 30.0 * np.array([1.0, 0.1, 0.0]) / np.linalg.norm(
        [1.0, 0.1, 0.0]
    )
    np.testing.assert_allclose(g.baseline_mu[0], expected_mu / np.linalg.norm(expected_mu))
    assert np.linalg.norm(g.baseline_mu[0]) == pytest.approx(1.0)
    # Eq. (8): quality-weighted contact.
    assert g.contacts[0, 0] == pytest.approx((0.6 * 0.0 + 0.9 * 0.004) / 1.5)
    assert g.quality[0] == pytest.approx(0.75)
    assert buf.views[0] == 2 and buf.observations[0] == 2
    # Eq. (11): summed bins, reported as the mean per observation.
    np.testing.assert_allclose(g.approach_scores[0], np.arange(K) / K)


def test_antiparallel_duplicate_is_aligned_before_fusing() -> None:
    buf = GraspBuffer(K)
    bins = np.array([[1.0, 0.9, 0.0, 0.0, 0.0, 0.2]])
    c = np.array([0.0, 0.0, 0.05])
    buf.update(grasps(c, [1.0, 0.0, 0.0], width=0.05, bins=bins), 0.0)
    # The same grasp seen from its other contact: c' = c + w mu, mu' = -mu, bins re-indexed.
    other = grasps(c + [0.05, 0.0, 0.0], [-1.0, 0.0, 0.0], width=0.05, bins=flip_bins(bins))
    stats = buf.update(other, 0.1)
    assert stats.proximal == 1 and len(buf) == 1
    g = buf.grasps()
    np.testing.assert_allclose(g.baseline_mu[0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g.contacts[0], c, atol=1e-12)
    np.testing.assert_allclose(g.approach_scores[0], bins[0])
    assert g.kappa[0] == pytest.approx(20.0)


def test_opposite_baseline_from_the_same_contact_is_a_different_grasp() -> None:
    buf = GraspBuffer(K)
    buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0]), 0.0)
    stats = buf.update(grasps([0.0, 0.0, 0.05], [-1.0, 0.0, 0.0]), 0.1)
    assert stats.proximal == 0 and len(buf) == 2


def test_far_grasp_with_a_similar_baseline_is_kept() -> None:
    buf = GraspBuffer(K)
    buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0]), 0.0)
    stats = buf.update(grasps([0.2, 0.1, 0.05], [1.0, 0.0, 0.0]), 0.1)
    assert stats.proximal == 0 and stats.appended == 1 and len(buf) == 2


def _proximal_count(contact, mu, params: FusionParams) -> int:
    buf = GraspBuffer(K, params=params)
    buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0]), 0.0)
    return buf.update(grasps(contact, mu), 0.1).proximal


def test_categorisation_uses_distance_and_angle_of_the_same_nearest_grasp() -> None:
    p = FusionParams()
    assert _proximal_count([0.0, 0.9 * p.gamma_d_m, 0.05], [1.0, 0.0, 0.0], p) == 1
    assert _proximal_count([0.0, 1.1 * p.gamma_d_m, 0.05], [1.0, 0.0, 0.0], p) == 0
    angle_in, angle_out = 0.9 * np.arccos(p.min_cos), 1.1 * np.arccos(p.min_cos)
    assert _proximal_count([0.0, 0.0, 0.051], [np.cos(angle_in), 0.0, np.sin(angle_in)], p) == 1
    assert _proximal_count([0.0, 0.0, 0.051], [np.cos(angle_out), 0.0, np.sin(angle_out)], p) == 0


def test_nearest_grasp_decides_even_when_another_buffered_grasp_would_match() -> None:
    buf = GraspBuffer(K)
    # Nearest buffered grasp has a perpendicular baseline; a farther one (8 mm) is aligned.
    buf.update(grasps([[0.0, 0.0, 0.05], [0.0, 0.008, 0.05]], [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), 0.0)
    stats = buf.update(grasps([0.0, 0.001, 0.05], [1.0, 0.0, 0.0]), 0.1)
    assert stats.proximal == 0 and len(buf) == 3


def test_zero_kappa_grasps_keep_a_unit_baseline() -> None:
    buf = GraspBuffer(K)
    buf.update(grasps([0.0, 0.0, 0.05], [0.0, 1.0, 0.0], kappa=0.0), 0.0)
    buf.update(grasps([0.0, 0.001, 0.05], [0.0, 1.0, 0.1], kappa=0.0), 0.1)
    g = buf.grasps()
    assert len(buf) == 1
    np.testing.assert_allclose(g.baseline_mu[0], [0.0, 1.0, 0.0])
    assert g.kappa[0] == 0.0


def test_quality_follows_the_later_views() -> None:
    # Three poor views (0.4) then three good ones (0.6): a plain mean sits at q_max = 0.5, the moving
    # average with rate 1/2 reaches 0.4 + 0.2 * (1 - 1/8) = 0.575.
    buf = GraspBuffer(K)
    for i, q in enumerate([0.4, 0.4, 0.4, 0.6, 0.6, 0.6]):
        buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0], quality=q), 0.1 * i)
    assert len(buf) == 1
    assert buf.grasps().quality[0] == pytest.approx(0.575)
    # Several matches in one view count as that view's mean q, once.
    buf.update(grasps([[0.0, 0.0, 0.05], [0.002, 0.0, 0.05]], [[1.0, 0.0, 0.0]] * 2, quality=0.2), 1.0)
    assert buf.grasps().quality[0] == pytest.approx(0.5 * 0.575 + 0.5 * 0.2)


@pytest.mark.parametrize("rate", [0.0, -0.5, 1.5])
def test_a_quality_rate_outside_the_unit_interval_is_refused(rate: float) -> None:
    with pytest.raises(ValueError, match="quality_rate"):
        FusionParams(quality_rate=rate)


def test_quality_stays_bounded_while_evidence_grows() -> None:
    buf = GraspBuffer(K)
    for i in range(20):
        buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0], quality=0.9, kappa=5.0), 0.1 * i)
    g = buf.grasps()
    assert len(buf) == 1
    assert g.quality[0] == pytest.approx(0.9)
    assert g.kappa[0] == pytest.approx(100.0)
    assert buf.views[0] == 20
    assert np.all(g.approach_scores <= 1.0)


def test_self_fusion_merges_duplicates_within_a_frame_and_keeps_distinct_grasps() -> None:
    buf = GraspBuffer(K)
    c = np.array([0.0021, 0.0021, 0.0521])
    batch = grasps(
        [c, c + [0.001, 0.0, 0.0], c + [0.05, 0.0, 0.0], [0.2, 0.0, 0.05]],
        [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    )
    stats = buf.update(batch, 0.0)
    # The first three are one grasp (the third seen from the other contact); the fourth is far away.
    assert stats.appended == 2 and len(buf) == 2
    assert sorted(buf.observations.tolist()) == [1, 3]


def test_buffer_grows_past_its_initial_capacity() -> None:
    buf = GraspBuffer(K, params=FusionParams(initial_capacity=4))
    xs = np.linspace(-0.3, 0.3, 50)
    batch = grasps(np.column_stack([xs, np.zeros(50), np.full(50, 0.05)]), np.tile([0.0, 1.0, 0.0], (50, 1)))
    buf.update(batch, 0.0)
    assert len(buf) == 50
    np.testing.assert_allclose(np.sort(buf.grasps().contacts[:, 0]), xs, atol=1e-12)


def _frame(depth_value: float) -> RGBDFrame:
    intr = CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    T = look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0], up_world=[1.0, 0.0, 0.0])
    return RGBDFrame(
        np.zeros((48, 64, 3), np.uint8), np.full((48, 64), depth_value, np.float32), intr, T, 1.0
    )


def test_contacts_seen_through_are_carved_away() -> None:
    buf = GraspBuffer(K)
    buf.update(grasps([[0.0, 0.0, 0.05], [2.0, 0.0, 0.05]], [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), 0.0)
    assert buf.carve_free_space(_frame(0.45)) == 0  # the surface is where the contact is
    removed = buf.carve_free_space(_frame(0.5))  # the table shows through the first contact
    assert removed == 1 and len(buf) == 1
    assert buf.grasps().contacts[0, 0] == pytest.approx(2.0)  # out of view, kept


def _object(object_id: int, points) -> SceneObject:
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    box = OrientedBox(pts.mean(axis=0), np.eye(3), np.full(3, 0.05))
    return SceneObject(object_id, f"o{object_id}", "red", "plain", "", box, pts)


def test_attribution_best_grasp_and_removal() -> None:
    buf = GraspBuffer(K)
    batch = grasps(
        [[0.0, 0.0, 0.05], [0.0, 0.0, 0.02], [0.3, 0.0, 0.05]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
    )
    batch = GraspSet(
        batch.contacts,
        batch.baseline_mu,
        np.array([5.0, 50.0, 9.0]),
        batch.approach_scores,
        batch.widths,
        np.array([0.6, 0.8, 0.9]),
    )
    buf.update(batch, 0.0)
    a = _object(1, [[0.0, 0.0, 0.05], [0.0, 0.0, 0.02]])
    b = SceneObject(
        2,
        "o2",
        "blue",
        "plain",
        "",
        OrientedBox(np.array([0.3, 0.0, 0.05]), np.eye(3), np.full(3, 0.02)),
        np.zeros((0, 3)),
    )
    buf.attribute([a, b])
    best = buf.best_grasp(1)
    assert best is not None and best.object_id == 1
    assert best.quality == pytest.approx(0.8) and best.kappa == pytest.approx(50.0)
    best_b = buf.best_grasp(2)
    assert best_b is not None and best_b.quality == pytest.approx(0.9)
    assert buf.best_grasp(3) is None
    assert buf.remove_object(1) == 2 and len(buf) == 1


def test_grasps_not_reobserved_age_out() -> None:
    buf = GraspBuffer(K, params=FusionParams(max_age_s=5.0))
    buf.update(grasps([0.0, 0.0, 0.05], [1.0, 0.0, 0.0]), 0.0)
    buf.update(grasps([0.2, 0.0, 0.05], [1.0, 0.0, 0.0]), 4.0)
    assert buf.prune(6.0) == 1 and len(buf) == 1


@pytest.mark.parametrize(
    ("q", "kappa", "stagnation", "expected"),
    [
        (0.9, 100.0, False, True),
        (0.9, 10.0, False, False),
        (0.9, 10.0, True, True),
        (0.3, 100.0, True, False),
    ],
)
def test_execution_criteria(q: float, kappa: float, stagnation: bool, expected: bool) -> None:
    assert (
        should_execute(q, kappa, stagnation, criteria=ExecutionCriteria(q_max=0.5, kappa_max=50.0))
        is expected
    )


def test_a_forbidden_grasp_is_removed_and_kept_out_while_other_grasps_stay() -> None:
    buf = GraspBuffer(K)
    # Two grasps on one object: baselines along x and along y, both centred at (0.025, 0, 0.05).
    both = grasps([[0.0, 0.0, 0.05], [0.025, -0.025, 0.05]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    buf.update(both, 0.0)
    assert len(buf) == 2
    # The x grasp failed; it is given by its centre and its baseline of the other sign.
    assert buf.forbid(np.array([0.025, 0.0, 0.05]), np.array([-1.0, 0.0, 0.0])) == 1
    np.testing.assert_allclose(buf.grasps().baseline_mu[0], [0.0, 1.0, 0.0])
    # Re-observing the same view brings the y grasp's evidence back, not the failed grasp.
    stats = buf.update(both, 0.1)
    assert len(buf) == 1 and stats.proximal == 1
    # A grasp elsewhere with the failed baseline is still welcome.
    buf.update(grasps([0.1, 0.0, 0.05], [1.0, 0.0, 0.0]), 0.2)
    assert len(buf) == 2
