"""Recovery leaves: remember what failed, choose what to try next, and say when everything was tried.

The tree's recovery branches (``trees/common.yaml``, subtree ``Recover``) are built from these; the
memory itself is :mod:`visograsp_bt.planning.failure_memory`. Each leaf answers one question or makes
one choice; none of them changes what another leaf decided: a choice is a blackboard value that the
tree's own branches read (``removal_id`` is read by the ``GraspRemovalTarget`` branch of the grasp
target choice).

Blackboard memory: ``no_grasp_at`` (list of :class:`NoGraspAt`), ``failed_grasps`` (list of
:class:`FailedGrasp`, written by ReleaseObject), ``gave_up`` (None, or the reason once everything was
tried).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from visograsp_bt.core.types import RGBDFrame, SceneObject
from visograsp_bt.planning.failure_memory import (
    NoGraspAt,
    recorded,
    summary,
    tried_anywhere,
    tried_from_view,
    tried_here,
)


def _attempt(leaf: Leaf) -> int:
    return int((leaf.read("grasp_attempt", None) or {}).get("number", 0))


def _camera_position(leaf: Leaf) -> np.ndarray:
    frame: RGBDFrame | None = leaf.read("frame", None)
    return np.zeros(3) if frame is None else np.asarray(frame.T_world_camera[:3, 3], dtype=float)


def _label(objects: list[SceneObject], object_id: int | None) -> str:
    return next((o.label for o in objects if o.object_id == object_id), str(object_id))


_MEMORY_READS = {
    "objects": Port(list, "the object list O'"),
    "no_grasp_at": Port(list, "objects without an executable grasp, by view (NoGraspAt)"),
    "frame": Port(RGBDFrame, "latest frame (its camera pose is the current view)"),
    "grasp_attempt": Port(dict, "the latest grasp attempt (records older than it are stale)"),
}


def _untried_here(leaf: Leaf, object_id: int) -> bool:
    return not tried_here(leaf.read("no_grasp_at", []), object_id, _camera_position(leaf), _attempt(leaf))


class RecordNoGraspHere(Leaf):
    """Remember that the object to grasp now has no executable grasp at the current view. SUCCESS.

    Usage in YAML: ``- RecordNoGraspHere: {name: RememberNoGraspHere}``
    """

    READS = {
        **_MEMORY_READS,
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "current_view": Port(str, "name of the fixed view the camera moved to last"),
    }
    WRITES = {"no_grasp_at": Port(list, "the memory with this view added")}

    def update(self) -> Status:
        """Append a record (once per object, camera position and fixed-view name)."""
        target = self.read("current_target_id", None)
        objects: list[SceneObject] = self.read("objects", [])
        if target is None:
            return self.succeed("no object to remember")
        records: list[NoGraspAt] = list(self.read("no_grasp_at", []))
        label = _label(objects, target)
        x = _camera_position(self)
        view = str(self.read("current_view", "initial"))
        if not recorded(records, int(target), view, x, _attempt(self)):
            records.append(
                NoGraspAt(int(target), label, view, (float(x[0]), float(x[1]), float(x[2])), _attempt(self))
            )
            self.write("no_grasp_at", records)
        return self.succeed(f"no executable grasp on {label} here")


class ChooseBlockingObject(Leaf):
    """Choose the object that blocks the best approach of the object to grasp now (the fingers of its best
    grasps would enter that object's box, see SelectGrasp's ``approach_blockers``) as ``removal_id``.
    SUCCESS; FAILURE (NO_GRASP) when nothing blocks it or every blocker already had no grasp here.

    Usage in YAML: ``- ChooseBlockingObject: {name: RemoveWhatBlocksTheApproach}``
    """

    READS = {
        **_MEMORY_READS,
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "approach_blockers": Port(
            dict, "{'object_id', 'blockers': ids, most-blocking first} from SelectGrasp"
        ),
        "target_id": Port(object, "id of the prompted target in O' (never removed)"),
    }
    WRITES = {"removal_id": Port(object, "id in O' of the object to remove next")}

    def update(self) -> Status:
        """First untried blocker."""
        current = self.read("current_target_id", None)
        blockers = self.read("approach_blockers", {}) or {}
        objects: list[SceneObject] = self.read("objects", [])
        known = {o.object_id for o in objects}
        if blockers.get("object_id") != current or current is None:
            return self.fail(ErrorCode.NO_GRASP, "no blocked approach known for the object to grasp now")
        for object_id in blockers.get("blockers", ()):
            if (
                object_id in known
                and object_id != self.read("target_id", None)
                and _untried_here(self, object_id)
            ):
                self.write("removal_id", object_id)
                return self.succeed(
                    f"remove {_label(objects, object_id)}: it blocks {_label(objects, current)}"
                )
        return self.fail(ErrorCode.NO_GRASP, "every object blocking the approach was tried here")


class ChooseNextRemoval(Leaf):
    """Choose the first object of the VLM's ranked removal order (``removal_order``) that has not yet been
    tried at this view as ``removal_id``. SUCCESS; FAILURE (NO_OCCLUDER) when every ranked object was.

    Usage in YAML: ``- ChooseNextRemoval: {name: NextInRemovalOrder}``
    """

    READS = {
        **_MEMORY_READS,
        "removal_order": Port(list, "ids in O', first to remove first (AskRemovalOrder)"),
        "target_id": Port(object, "id of the prompted target in O' (never removed)"),
    }
    WRITES = {"removal_id": Port(object, "id in O' of the object to remove next")}

    def update(self) -> Status:
        """First untried object of the ranking."""
        objects: list[SceneObject] = self.read("objects", [])
        known = {o.object_id for o in objects}
        target = self.read("target_id", None)
        for object_id in self.read("removal_order", []):
            if object_id in known and object_id != target and _untried_here(self, object_id):
                self.write("removal_id", object_id)
                return self.succeed(f"remove next: {_label(objects, object_id)}")
        return self.fail(ErrorCode.NO_OCCLUDER, "every object of the removal order was tried at this view")


class ViewUntried(Leaf):
    """Condition: the object to grasp now has not yet been tried from the named fixed view (or a V-NBV
    view reached from it) since the last grasp attempt. SUCCESS or FAILURE.

    Usage in YAML: ``- ViewUntried: {name: TopDownUntried, view: top_down}``
    """

    READS = {
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "no_grasp_at": Port(list, "objects without an executable grasp, by view (NoGraspAt)"),
        "grasp_attempt": Port(dict, "the latest grasp attempt (records older than it are stale)"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of ViewUntried."""

        view: str = "top_down"
        """The fixed view: "initial" or "top_down"."""

    def update(self) -> Status:
        """Look the view up in the memory."""
        target = self.read("current_target_id", None)
        if target is not None and tried_from_view(
            self.read("no_grasp_at", []), target, self.params.view, _attempt(self)
        ):
            self.feedback_message = f"already tried from the {self.params.view} view"
            return Status.FAILURE
        return self.succeed(f"not yet tried from the {self.params.view} view")


class ObjectUntried(Leaf):
    """Condition: the object to grasp now has had no final view without a grasp since the last grasp
    attempt (no record in ``no_grasp_at``). SUCCESS or FAILURE.

    The tree asks it before following V-NBV: once the field about an object stagnated without a grasp,
    a look from another fixed view is final there instead of following the same field again.
    Usage in YAML: ``- ObjectUntried: {name: FieldNotFollowedYet}``
    """

    READS = {
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "no_grasp_at": Port(list, "objects without an executable grasp, by view (NoGraspAt)"),
        "grasp_attempt": Port(dict, "the latest grasp attempt (records older than it are stale)"),
    }

    def update(self) -> Status:
        """Look the object up in the memory."""
        target = self.read("current_target_id", None)
        if target is not None and tried_anywhere(self.read("no_grasp_at", []), target, _attempt(self)):
            self.feedback_message = "already had no grasp at a final view since the last attempt"
            return Status.FAILURE
        return self.succeed("not yet tried since the last attempt")


class ReportEverythingTried(Leaf):
    """Everything was tried: write the reason into ``gave_up`` and FAILURE (NOTHING_LEFT), so that the
    tree stops instead of repeating a failing cycle (see SomethingLeftToTry).

    Usage in YAML: ``- ReportEverythingTried: {name: EverythingTried}``
    """

    READS = {
        "no_grasp_at": Port(list, "objects without an executable grasp, by view (NoGraspAt)"),
        "failed_grasps": Port(list, "executed grasps that held nothing (FailedGrasp)"),
        "grasp_attempt": Port(dict, "the latest grasp attempt"),
    }
    WRITES = {"gave_up": Port(object, "why the tree stops: what was tried")}

    def update(self) -> Status:
        """Summarise the memory."""
        records = [r for r in self.read("no_grasp_at", []) if r.attempt == _attempt(self)]
        reason = "everything tried: " + summary(records, self.read("failed_grasps", []))
        self.write("gave_up", reason)
        return self.fail(ErrorCode.NOTHING_LEFT, reason)


class SomethingLeftToTry(Leaf):
    """Condition: no recovery has reported that everything was tried (``gave_up`` is None). FAILURE
    carries the reason, which becomes the run's end reason.

    Usage in YAML: ``- SomethingLeftToTry: {name: SomethingLeftToTry}``
    """

    READS = {"gave_up": Port(object, "None, or why the tree stops")}

    def update(self) -> Status:
        """Read the flag."""
        reason = self.read("gave_up", None)
        if reason:
            self.feedback_message = str(reason)
            return Status.FAILURE
        return self.succeed("something left to try")


LEAVES: tuple[type[Leaf], ...] = (
    RecordNoGraspHere,
    ChooseBlockingObject,
    ChooseNextRemoval,
    ViewUntried,
    ObjectUntried,
    ReportEverythingTried,
    SomethingLeftToTry,
)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
