"""The persistent object list O': merge across views, keep out-of-view objects, removal, label votes."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_rgbd import Prim, render

from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.perception.box_metrics import box_iou
from visograsp_bt.perception.interfaces import ObjectDescription
from visograsp_bt.perception.lifting import LiftingParams, lift_mask
from visograsp_bt.perception.object_list import ObjectList, ObjectListParams, Observation
from visograsp_bt.perception.support import SupportParams

INTR = CameraIntrinsics.femto_mega(320, 240)
BOX = Prim("jello box", (200, 30, 30), (0.0, 0.0, 0.0), (0.10, 0.07, 0.05), yaw_rad=0.3)
BALL_IN_BOWL = Prim("baseball", (240, 240, 240), (0.0, 0.0, 0.005), (0.04, 0.04, 0.04))
CENTER = (0.0, 0.0, 0.03)


def observe(prim: Prim, azimuth_deg: float, label: str, elevation_deg: float = 30.0) -> Observation:
    T = view_on_sphere(CENTER, 0.45, elevation_deg, azimuth_deg)
    frame, seg = render([prim], INTR, T)
    mask = seg.instance_ids == 0
    pts = lift_mask(mask, frame.depth_m, INTR, T, params=LiftingParams())
    return Observation(ObjectDescription(label), pts, 1.0, int(mask.sum()))


def test_two_partial_views_merge_into_one_object_with_a_better_box() -> None:
    objects = ObjectList()
    first = observe(BOX, 180.0, "jello box")
    [r0] = objects.integrate([first], stamp_s=0.0)
    iou_one = box_iou(objects.get(r0.object_id).box, BOX.box())
    [r1] = objects.integrate([observe(BOX, 0.0, "jello box")], stamp_s=1.0)
    assert not r0.merged and r1.merged and r1.object_id == r0.object_id
    assert len(objects) == 1
    merged = objects.get(r0.object_id)
    assert merged.n_views == 2 and merged.last_seen_s == 1.0
    assert box_iou(merged.box, BOX.box()) > iou_one + 0.05
    assert box_iou(merged.box, BOX.box()) > 0.8


def test_synonyms_merge_but_different_objects_at_other_places_are_added() -> None:
    objects = ObjectList()
    objects.integrate([observe(BOX, 180.0, "red box")], 0.0)
    [r] = objects.integrate([observe(BOX, 150.0, "red package")], 1.0)
    assert r.merged
    other = Prim("cup", (0, 0, 255), (0.3, 0.2, 0.0), radius=0.04, size=(0, 0, 0.1))
    [r2] = objects.integrate([observe(other, 180.0, "blue cup")], 2.0)
    assert not r2.merged and len(objects) == 2


def test_a_small_object_inside_a_big_one_is_not_merged_despite_full_overlap() -> None:
    objects = ObjectList()
    objects.integrate([observe(BOX, 180.0, "bowl")], 0.0)
    [r] = objects.integrate([observe(BALL_IN_BOWL, 180.0, "baseball")], 1.0)
    assert not r.merged and len(objects) == 2


def test_label_confusion_with_strong_overlap_merges_and_votes_decide_the_label() -> None:
    objects = ObjectList()
    [r] = objects.integrate([observe(BOX, 180.0, "pringles")], 0.0)
    objects.integrate([observe(BOX, 160.0, "red box")], 1.0)
    objects.integrate([observe(BOX, 200.0, "pringles")], 2.0)
    assert len(objects) == 1
    votes = objects.label_votes(r.object_id)
    assert set(votes) == {"pringles", "red box"}
    assert objects.get(r.object_id).label == "pringles"
    assert objects.find_target("red box") is None  # named so in one frame only: not yet evidence
    objects.integrate([observe(BOX, 170.0, "red box")], 3.0)
    assert objects.find_target("red box").object_id == r.object_id  # a minority label still finds it


def test_a_look_alike_named_as_the_target_in_one_frame_is_not_the_target() -> None:
    objects = ObjectList()
    [r] = objects.integrate([observe(BOX, 180.0, "pink box")], 0.0)
    assert objects.find_target("pink box") is None
    assert objects.target_similarity("pink box", r.object_id) == 0.0
    objects.integrate([observe(BOX, 170.0, "blue box")], 1.0)
    assert objects.find_target("pink box") is None
    objects.integrate([observe(BOX, 190.0, "pink box")], 2.0)
    assert objects.find_target("pink box").object_id == r.object_id  # named twice, half the votes
    for k in range(4):
        objects.integrate([observe(BOX, 160.0 + 10 * k, "blue box")], 3.0 + k)
    assert objects.find_target("pink box") is None  # outvoted: 2 of 7 frames is under the share
    assert objects.find_target("blue box").object_id == r.object_id


def test_out_of_view_objects_stay_and_removal_takes_them_out_with_stable_ids() -> None:
    objects = ObjectList()
    other = Prim("cup", (0, 0, 255), (0.3, 0.2, 0.0), radius=0.04, size=(0, 0, 0.1))
    a, b = objects.integrate([observe(BOX, 180.0, "jello box"), observe(other, 180.0, "blue cup")], 0.0)
    for k in range(3):
        objects.integrate([observe(BOX, 170.0 + 10 * k, "jello box")], 1.0 + k)
    assert {o.object_id for o in objects.objects()} == {a.object_id, b.object_id}
    assert objects.remove(b.object_id)
    assert not objects.remove(b.object_id)
    [c] = objects.integrate([observe(other, 180.0, "blue cup")], 9.0)
    assert not c.merged and c.object_id not in (a.object_id, b.object_id)


def test_target_lookup_is_fuzzy_and_attribute_aware() -> None:
    objects = ObjectList()
    red = Prim("cup", (255, 0, 0), (0.0, 0.0, 0.0), radius=0.04, size=(0, 0, 0.1))
    blue = Prim("cup", (0, 0, 255), (0.3, 0.2, 0.0), radius=0.04, size=(0, 0, 0.1))
    obs_red = observe(red, 180.0, "mug")
    obs_blue = observe(blue, 180.0, "mug")
    for stamp_s in (0.0, 1.0):  # two frames: the evidence a target needs
        r_red, r_blue = objects.integrate(
            [
                Observation(ObjectDescription("mug", "red"), obs_red.points_world),
                Observation(ObjectDescription("mug", "blue"), obs_blue.points_world),
            ],
            stamp_s,
        )
    assert objects.find_target("red cup").object_id == r_red.object_id
    assert objects.find_target("blue mug").object_id == r_blue.object_id
    assert objects.find_target("tennis ball") is None


def test_accumulated_points_are_bounded() -> None:
    objects = ObjectList(params=ObjectListParams(max_points=300))
    for k in range(4):
        objects.integrate([observe(BOX, 90.0 * k, "jello box")], float(k))
    [obj] = objects.objects()
    assert len(obj.points_world) <= 300
    assert obj.n_views == 4
    assert np.linalg.norm(obj.box.center_world - BOX.box().center_world) == pytest.approx(0.0, abs=0.01)


@pytest.mark.parametrize(
    ("a", "b", "low", "high"),
    [
        ("red cup", "red mug", 0.75, 0.85),
        ("pringles can", "red can", 0.75, 0.85),
        ("tennis ball", "baseball", 0.45, 0.55),
        ("red cup", "blue cup", 0.45, 0.55),
        ("red cup", "red object", 0.55, 0.65),
        ("baseball", "bowl", 0.0, 0.01),
        ("Red Cups", "red cup", 1.0, 1.0),
    ],
)
def test_label_similarity(a: str, b: str, low: float, high: float) -> None:
    from visograsp_bt.perception.labels import label_similarity

    assert low <= label_similarity(a, b) <= high
    assert label_similarity(a, b) == label_similarity(b, a)


def _block_points(
    lo: tuple[float, float, float], hi: tuple[float, float, float], step: float = 0.005
) -> np.ndarray:
    axes = [np.arange(a, b + 1e-9, step) for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_support_completion_extends_boxes_down_to_what_they_rest_on() -> None:
    objects = ObjectList()
    table_only = Observation(ObjectDescription("orange"), _block_points((0.2, 0.2, 0.03), (0.26, 0.26, 0.06)))
    base = Observation(ObjectDescription("wooden block"), _block_points((0.0, 0.0, 0.0), (0.1, 0.1, 0.05)))
    on_top = Observation(ObjectDescription("sponge"), _block_points((0.02, 0.02, 0.07), (0.08, 0.08, 0.09)))
    cup = Observation(ObjectDescription("red cup"), _block_points((-0.3, 0.0, 0.0), (-0.2, 0.1, 0.1)))
    ball = Observation(
        ObjectDescription("tennis ball"), _block_points((-0.28, 0.02, 0.06), (-0.22, 0.08, 0.09))
    )
    r = objects.integrate([table_only, base, on_top, cup, ball], 0.0)
    z = {o.label: (o.box.min_z, o.box.max_z) for o in objects.objects()}
    assert z["orange"] == pytest.approx((0.0, 0.06), abs=1e-6)  # hidden bottom: down to the table
    assert z["sponge"] == pytest.approx((0.05, 0.09), abs=1e-6)  # rests on the block, not on the table
    assert z["tennis ball"] == pytest.approx((0.0, 0.09), abs=1e-6)  # fits through the cup's opening
    assert z["wooden block"] == pytest.approx((0.0, 0.05), abs=1e-6)
    no_support = ObjectList(params=ObjectListParams(support=SupportParams(table_z_m=None)))
    no_support.integrate([table_only], 0.0)
    assert no_support.objects()[0].box.min_z == pytest.approx(0.03, abs=1e-6)
    assert len(r) == 5


def test_touching_namesakes_seen_apart_are_fused_but_not_when_seen_together() -> None:
    front = Observation(ObjectDescription("red cup"), _block_points((0.0, 0.0, 0.0), (0.015, 0.07, 0.09)))
    back = Observation(ObjectDescription("red cup"), _block_points((0.02, 0.0, 0.0), (0.07, 0.07, 0.09)))
    objects = ObjectList()
    [a] = objects.integrate([front], 0.0)
    [b] = objects.integrate([back], 1.0)
    assert len(objects) == 1 and b.object_id == a.object_id and b.merged
    [obj] = objects.objects()
    assert obj.box.extent_m[0] == pytest.approx(0.07, abs=1e-6) and obj.n_views == 2
    twins = ObjectList()
    r = twins.integrate([front, back], 0.0)
    assert len(twins) == 2 and r[0].object_id != r[1].object_id
    twins.integrate([back], 1.0)
    assert len(twins) == 2  # detected side by side once: two cups, never fused


def test_a_generic_look_alike_does_not_confirm_a_specific_target() -> None:
    from visograsp_bt.perception.labels import query_similarity

    assert query_similarity("pringles can", "red can") < 0.6 <= query_similarity("red can", "pringles can")
    assert query_similarity("red cup", "red mug") == pytest.approx(0.8)
    objects = ObjectList()
    soda = Prim("red can", (200, 0, 0), (0.0, 0.0, 0.0), radius=0.033, size=(0, 0, 0.12))
    objects.integrate([observe(soda, 180.0, "red can")], 0.0)
    [r] = objects.integrate([observe(soda, 170.0, "red can")], 1.0)
    assert objects.find_target("pringles can") is None  # the paper's look-alike: not the target
    assert objects.find_target("red can").object_id == r.object_id
