"""Spatial relations (paper §IV-C) and grasp-order rules on constructed box layouts."""

from __future__ import annotations

import numpy as np

from visograsp_bt.core.transforms import rpy_deg_to_matrix
from visograsp_bt.core.types import OrientedBox, SceneObject
from visograsp_bt.planning.relations import (
    RelationParams,
    boxes_intersect,
    compute_relations,
    convex_polygon_intersection,
    footprint,
    footprint_overlap_fraction,
    height_difference_m,
    is_below,
    is_proximal,
    polygon_area,
)
from visograsp_bt.planning.rules import DecisionKind, decide


def box(
    center: tuple[float, float, float], extent: tuple[float, float, float], yaw_deg: float = 0.0
) -> OrientedBox:
    return OrientedBox(
        np.array(center, float), rpy_deg_to_matrix([0.0, 0.0, yaw_deg]), np.array(extent, float)
    )


def obj(object_id: int, b: OrientedBox, label: str = "") -> SceneObject:
    return SceneObject(object_id, label or f"obj{object_id}", "red", "plain", "", b, np.zeros((0, 3)))


def aabb_overlap(a: OrientedBox, b: OrientedBox) -> bool:
    ca, cb = a.corners(), b.corners()
    return bool(np.all(ca.min(0) <= cb.max(0)) and np.all(cb.min(0) <= ca.max(0)))


CUBE = box((0.0, 0.0, 0.05), (0.1, 0.1, 0.1))
# A thin plank at 45 deg whose centre line x + y = 0.13 passes 21 mm outside the cube's corner (0.05, 0.05).
PLANK = box((0.065, 0.065, 0.05), (0.3, 0.01, 0.05), yaw_deg=-45.0)


def test_separated_axis_aligned_boxes_need_the_margin_to_be_proximal() -> None:
    other = box((0.11, 0.0, 0.05), (0.1, 0.1, 0.1))  # 10 mm gap along x
    assert not boxes_intersect(CUBE, other)
    assert not boxes_intersect(CUBE, other, margin_m=0.004)
    assert boxes_intersect(CUBE, other, margin_m=0.006)
    assert is_proximal(CUBE, other, params=RelationParams(proximity_margin_m=0.01))


def test_rotated_thin_box_whose_aabb_overlaps_does_not_intersect() -> None:
    assert aabb_overlap(CUBE, PLANK)
    assert not boxes_intersect(CUBE, PLANK)
    # Both boxes grow: separated while (0.03 - 2 m) / sqrt(2) > 0.005 + m, i.e. m < 6.7 mm.
    assert not boxes_intersect(CUBE, PLANK, margin_m=0.006)
    assert boxes_intersect(CUBE, PLANK, margin_m=0.0075)


def test_rotated_box_crossing_the_cube_intersects() -> None:
    crossing = box((0.04, 0.04, 0.05), (0.3, 0.01, 0.05), yaw_deg=-45.0)
    assert boxes_intersect(CUBE, crossing)


def test_boxes_touching_only_across_an_edge_edge_axis() -> None:
    # Two cubes rotated about different axes: only an edge x edge axis can separate them.
    a = OrientedBox(np.zeros(3), rpy_deg_to_matrix([45.0, 0.0, 0.0]), np.full(3, 0.1))
    b_far = OrientedBox(np.array([0.0, 0.0, 0.1415]), rpy_deg_to_matrix([0.0, 45.0, 0.0]), np.full(3, 0.1))
    b_near = OrientedBox(np.array([0.0, 0.0, 0.14]), rpy_deg_to_matrix([0.0, 45.0, 0.0]), np.full(3, 0.1))
    assert not boxes_intersect(a, b_far)
    assert boxes_intersect(a, b_near)


def test_polygon_intersection_of_squares_and_rotated_square() -> None:
    sq = footprint(box((0.0, 0.0, 0.0), (1.0, 1.0, 0.1)))
    shifted = footprint(box((0.5, 0.0, 0.0), (1.0, 1.0, 0.1)))
    assert np.isclose(polygon_area(sq), 1.0)
    assert np.isclose(polygon_area(convex_polygon_intersection(sq, shifted)), 0.5)
    diamond = footprint(box((0.0, 0.0, 0.0), (1.0, 1.0, 0.1), yaw_deg=45.0))
    # An octagon: the square minus four corner triangles with legs 1 - 1/sqrt(2).
    leg = 1.0 - 1.0 / np.sqrt(2.0)
    expected = 1.0 - 4 * 0.5 * leg**2
    assert np.isclose(polygon_area(convex_polygon_intersection(sq, diamond)), expected)
    far = footprint(box((3.0, 0.0, 0.0), (1.0, 1.0, 0.1)))
    assert polygon_area(convex_polygon_intersection(sq, far)) == 0.0


def test_object_resting_on_the_target_is_above_it_even_with_interpenetrating_boxes() -> None:
    on_top = box((0.02, 0.0, 0.115), (0.08, 0.08, 0.03))  # bottom at 0.1 = cube top: gap 0
    sunk = box((0.02, 0.0, 0.105), (0.08, 0.08, 0.03))  # bottom 10 mm inside the cube's box
    assert is_below(CUBE, on_top)
    assert is_below(CUBE, sunk)
    assert not is_below(on_top, CUBE)
    assert not is_below(
        CUBE, on_top, params=RelationParams(below_overlap_tolerance_m=0.0, proximity_margin_m=0.0)
    )


def test_side_by_side_objects_are_never_below_each_other() -> None:
    short = box((0.0, 0.0, 0.01), (0.1, 0.1, 0.02))
    neighbour = box((0.09, 0.0, 0.05), (0.1, 0.1, 0.1))  # overlaps in xy by noise, same bottom
    assert footprint_overlap_fraction(short, neighbour) > 0.05
    assert not is_below(short, neighbour)
    assert not is_below(neighbour, short)


def test_below_uses_oriented_footprints_not_aabbs() -> None:
    hovering_plank = box((0.065, 0.065, 0.12), (0.3, 0.01, 0.02), yaw_deg=-45.0)
    assert aabb_overlap(box((0.0, 0.0, 0.12), (0.1, 0.1, 0.02)), hovering_plank)  # the xy AABBs overlap
    assert footprint_overlap_fraction(CUBE, hovering_plank) == 0.0
    assert not is_below(CUBE, hovering_plank)
    crossing_plank = box((0.0, 0.0, 0.12), (0.3, 0.01, 0.02), yaw_deg=-45.0)
    assert is_below(CUBE, crossing_plank)


def test_high_low_and_relation_matrices() -> None:
    tall = box((0.12, 0.0, 0.1), (0.1, 0.1, 0.2))
    low = box((-0.12, 0.0, 0.01), (0.1, 0.1, 0.02))
    similar = box((0.0, 0.12, 0.07), (0.1, 0.1, 0.14))  # top 0.14: 40 mm above the cube, not High
    rel = compute_relations([1, 2, 3, 4], [CUBE, tall, low, similar])
    assert np.isclose(height_difference_m(tall, CUBE), 0.1)
    assert rel.high_relative_to(1) == (2,)
    assert rel.low[2, 0] and not rel.low[3, 0]
    assert set(rel.proximal_to(1)) == {2, 3, 4}
    assert not rel.proximity.diagonal().any()
    assert (rel.proximity == rel.proximity.T).all()
    assert rel.objects_above(1) == ()


def test_rules_object_above_stack_grasps_the_topmost_first() -> None:
    lid = box((0.0, 0.0, 0.115), (0.08, 0.08, 0.03))
    ball = box((0.0, 0.0, 0.16), (0.06, 0.06, 0.06))
    d = decide([obj(1, CUBE, "target"), obj(2, lid, "lid"), obj(3, ball, "ball")], 1)
    assert d.kind is DecisionKind.REMOVE_OBJECT_ABOVE
    assert d.object_id == 3
    assert d.high_occluder_ids == (3,)  # reported for the tree even when removal comes first
    assert "below" in d.reason


def test_rules_high_occluder_in_proximity() -> None:
    tall = box((0.11, 0.0, 0.15), (0.1, 0.1, 0.3))
    objects = [obj(1, CUBE, "target"), obj(2, tall, "tall box")]
    unknown = decide(objects, 1)
    assert unknown.kind is DecisionKind.VIEW_PLAN
    assert unknown.high_occluder_ids == (2,) and unknown.proximal_high_ids == (2,)
    assert decide(objects, 1, target_graspable=True).kind is DecisionKind.GRASP_TARGET
    assert decide(objects, 1, target_graspable=False).kind is DecisionKind.VIEW_PLAN
    removal = decide(objects, 1, target_graspable=False, at_stagnation=True)
    assert removal.kind is DecisionKind.REMOVE_OCCLUDER and removal.object_id == 2


def test_rules_low_neighbours_are_ignored_and_unknown_target() -> None:
    low = box((0.11, 0.0, 0.01), (0.1, 0.1, 0.02))
    objects = [obj(1, CUBE, "target"), obj(2, low, "plate")]
    assert decide(objects, 1).kind is DecisionKind.GRASP_TARGET
    assert decide(objects, 7).kind is DecisionKind.TARGET_UNKNOWN
    assert decide(objects, None).object_id is None


def test_rules_target_inside_a_tall_container_views_first_then_removes_it() -> None:
    target = box((0.0, 0.0, 0.02), (0.04, 0.04, 0.04))
    cup = box((0.0, 0.0, 0.06), (0.1, 0.1, 0.12))
    far_tall = box((0.3, 0.0, 0.1), (0.05, 0.05, 0.2))
    objects = [obj(1, target, "target"), obj(2, cup, "cup"), obj(3, far_tall, "bottle")]
    d = decide(objects, 1)
    assert d.kind is DecisionKind.VIEW_PLAN and set(d.high_occluder_ids) == {2, 3}
    assert d.proximal_high_ids == (2,)
    removal = decide(objects, 1, target_graspable=False, at_stagnation=True)
    assert removal.kind is DecisionKind.REMOVE_OCCLUDER and removal.object_id == 2
