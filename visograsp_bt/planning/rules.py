"""Grasp-order rules of the TGV-Planner (paper §IV-C, rules i–iv) as a typed decision.

i) target Below something → that object is grasped first; ii) a High object in Proximity → grasp the
target if it is graspable, otherwise the occluder must go (after the view has been optimised);
iii) Low objects are ignored; iv) High occluders trigger V-NBV. When the field has stagnated and the
target is still not graspable, the High occluder nearest to the target (a proximal one first) is named
for removal (paper §IV-D, criterion iii; the tree may ask the VLM for the order instead).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from visograsp_bt.core.types import SceneObject
from visograsp_bt.planning.relations import RelationParams, SpatialRelations, compute_relations


class DecisionKind(enum.Enum):
    """What the tree should do next for the current target."""

    GRASP_TARGET = "grasp_target"
    """Nothing on top and either no High occluder or the target is graspable: grasp it."""
    REMOVE_OBJECT_ABOVE = "remove_object_above"
    """The target is Below ``object_id`` (rule i): grasp that object first."""
    REMOVE_OCCLUDER = "remove_occluder"
    """A High occluder must go: the view is already optimised (stagnation) and the target is still
    not graspable."""
    VIEW_PLAN = "view_plan"
    """High occluders hide the target: follow the V-NBV field (rule iv)."""
    TARGET_UNKNOWN = "target_unknown"
    """The target is not in the object list: occlusion reasoning has to name a likely occluder."""


@dataclass(frozen=True)
class PlanningDecision:
    """The outcome of the rules for one target.

    Attributes:
        kind: what to do.
        object_id: the object to grasp (the target for GRASP_TARGET / VIEW_PLAN, the object to remove
            for REMOVE_*); None for TARGET_UNKNOWN.
        high_occluder_ids: every object High relative to the target: the V-NBV occluders.
        proximal_high_ids: the High occluders in Proximity to the target (rule ii).
        reason: one line for logs and ``feedback_message``.

    """

    kind: DecisionKind
    object_id: int | None
    high_occluder_ids: tuple[int, ...] = ()
    proximal_high_ids: tuple[int, ...] = ()
    reason: str = ""


def _topmost_above(relations: SpatialRelations, object_id: int) -> int:
    """Follow Below links upward (the highest top first, ties by id) to an object with nothing on it."""
    current, seen = object_id, {object_id}
    while True:
        above = [j for j in relations.objects_above(current) if j not in seen]
        if not above:
            return current
        ref = relations.index(object_id)
        current = max(above, key=lambda j: (relations.height_diff_m[relations.index(j), ref], -j))
        seen.add(current)


def decide(
    objects: Sequence[SceneObject],
    target_id: int | None,
    *,
    target_graspable: bool | None = None,
    at_stagnation: bool = False,
    params: RelationParams | None = None,
) -> PlanningDecision:
    """Apply rules i–iv to the object list O' for the current target.

    Args:
        objects: the object list O' (boxes in the world frame).
        target_id: id of the current target in ``objects``, or None when it has not been found.
        target_graspable: the grasp criterion's verdict for the target (the tree passes it, e.g.
            ``q* > q_max``); None when no grasp has been evaluated yet.
        at_stagnation: the V-NBV field has stagnated at the current view (paper §IV-D, criterion iii).
        params: relation thresholds (defaults of :class:`RelationParams` when None).

    Returns:
        The decision with the occluders the V-NBV field needs.

    """
    by_id = {o.object_id: o for o in objects}
    if target_id is None or target_id not in by_id:
        return PlanningDecision(DecisionKind.TARGET_UNKNOWN, None, reason="target not in the object list")
    ids = [o.object_id for o in objects]
    relations = compute_relations(ids, [o.box for o in objects], params=params or RelationParams())
    labels = {o.object_id: o.label for o in objects}
    target = by_id[target_id]
    high = relations.high_relative_to(target_id)
    proximal = set(relations.proximal_to(target_id))
    proximal_high = tuple(i for i in high if i in proximal)
    if relations.objects_above(target_id):
        first = _topmost_above(relations, target_id)
        return PlanningDecision(
            DecisionKind.REMOVE_OBJECT_ABOVE,
            first,
            high,
            proximal_high,
            reason=f"target '{target.label}' is below '{labels[first]}': grasp that first (rule i)",
        )
    if not high:
        return PlanningDecision(
            DecisionKind.GRASP_TARGET, target_id, reason="no High occluder (Low neighbours ignored, rule iii)"
        )
    if target_graspable:
        return PlanningDecision(
            DecisionKind.GRASP_TARGET,
            target_id,
            high,
            proximal_high,
            reason="target graspable despite High occluders",
        )
    if at_stagnation:
        centre = np.asarray(target.box.center_world)
        nearest = min(
            proximal_high or high,
            key=lambda i: (float(np.linalg.norm(np.asarray(by_id[i].box.center_world) - centre)), i),
        )
        return PlanningDecision(
            DecisionKind.REMOVE_OCCLUDER,
            nearest,
            high,
            proximal_high,
            reason=f"view optimised, target not graspable: remove High occluder '{labels[nearest]}'",
        )
    return PlanningDecision(
        DecisionKind.VIEW_PLAN,
        target_id,
        high,
        proximal_high,
        reason=f"{len(high)} High occluder(s) ({len(proximal_high)} in proximity): follow V-NBV (rule iv)",
    )


def _relations(objects: Sequence[SceneObject], params: RelationParams | None) -> SpatialRelations:
    return compute_relations(
        [o.object_id for o in objects], [o.box for o in objects], params=params or RelationParams()
    )


def objects_on(
    objects: Sequence[SceneObject], object_id: int, params: RelationParams | None = None
) -> tuple[int, ...]:
    """Ids of the objects lying on ``object_id`` (it is Below them: rule i); empty when it is not in O'."""
    if object_id not in {o.object_id for o in objects}:
        return ()
    return tuple(_relations(objects, params).objects_above(object_id))


def topmost_above(
    objects: Sequence[SceneObject], object_id: int, params: RelationParams | None = None
) -> int | None:
    """The object to grasp first when ``object_id`` lies below others (rule i): follow the Below links
    up to an object with nothing on it; None when nothing lies on ``object_id``.
    """
    if not objects_on(objects, object_id, params):
        return None
    return _topmost_above(_relations(objects, params), object_id)


def high_occluders(
    objects: Sequence[SceneObject],
    object_id: int,
    params: RelationParams | None = None,
    *,
    proximal_only: bool = False,
) -> tuple[int, ...]:
    """The objects High relative to ``object_id`` (the V-NBV occluders of rule iv); with
    ``proximal_only``, only those also in Proximity (rule ii). Empty when it is not in O'.
    """
    if object_id not in {o.object_id for o in objects}:
        return ()
    relations = _relations(objects, params)
    high = relations.high_relative_to(object_id)
    if not proximal_only:
        return tuple(high)
    proximal = set(relations.proximal_to(object_id))
    return tuple(i for i in high if i in proximal)
