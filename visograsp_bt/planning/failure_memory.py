"""What the robot already tried without success, so that a recovery never repeats a failing step.

Two records, both kept on the blackboard by the tree's leaves:

* :class:`NoGraspAt`: an object that had no executable grasp meeting the execution criteria (§IV-D) at
  a view. Valid only until the next grasp attempt (an attempt may change the scene). A recovery never
  chooses an object again at a view where it had no grasp since the last attempt.
* :class:`FailedGrasp`: an executed grasp that did not hold its object: its centre and approach. A
  later grasp on the same object must lie elsewhere or come from another side. After an attempt
  that a protective stop ended on the way to the grasp (the arm's path, not the grasp, was blocked)
  the object is not grasped again until another object was removed (the path may be free then).
  After :data:`MAX_FAILED_PER_OBJECT` failed attempts on one object since the last removal, it is not
  grasped again until another object was removed either: what defeats two different grasps on it (a
  neighbour the fingers hit, a ball that rolls away) is likely to defeat a third, and the trial's
  failures are better spent on another object.

Plain values and functions (no py_trees): the leaves in ``behaviours/`` read and write them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

SAME_VIEW_M = 0.05
"""Two camera positions closer than this are the same view for the memory (m)."""

SAME_REGION_M = 0.02
"""A grasp centre closer than this to a failed one lies in the failed grasp's region (m)..."""

SAME_APPROACH_DEG = 30.0
"""... and an approach within this angle of the failed one comes from the same side (deg)."""

MAX_FAILED_PER_OBJECT = 2
"""Failed attempts on one object since the last removal after which it waits for another removal."""


@dataclass(frozen=True)
class NoGraspAt:
    """An object without an executable grasp at a view.

    Attributes:
        object_id: the object's id in O'.
        label: its label (for the give-up reason).
        view: name of the fixed view the camera last moved to ("initial", "top_down"); the V-NBV views
            reached from it carry the same name.
        position_m: (3,) camera position when it happened (world, m).
        attempt: number of grasp attempts made before (the record is stale after another one).

    """

    object_id: int
    label: str
    view: str
    position_m: tuple[float, float, float]
    attempt: int


@dataclass(frozen=True)
class FailedGrasp:
    """An executed grasp that held nothing (or the wrong thing).

    Attributes:
        object_id: the grasped object's id in O'.
        center_m: (3,) the TCP position at the grasp (world, m).
        approach: (3,) unit approach direction (world).
        on_the_way: the arm stopped on a contact before the fingers reached the grasp (hover or
            pre-grasp move): every grasp on the object repeats it, until another object is removed.
        before_removal: made before the last removal of an object: its region and side still count,
            not towards :data:`MAX_FAILED_PER_OBJECT`.

    """

    object_id: int
    center_m: tuple[float, float, float]
    approach: tuple[float, float, float]
    on_the_way: bool = False
    before_removal: bool = False


def current(records: Sequence[NoGraspAt], attempt: int) -> list[NoGraspAt]:
    """The records made since the last grasp attempt."""
    return [r for r in records if r.attempt == attempt]


def tried_here(
    records: Sequence[NoGraspAt], object_id: int, position_m: NDArray[np.float64], attempt: int
) -> bool:
    """Whether ``object_id`` already had no grasp at this camera position since the last attempt."""
    p = np.asarray(position_m, dtype=float)
    return any(
        r.object_id == object_id and float(np.linalg.norm(np.asarray(r.position_m) - p)) < SAME_VIEW_M
        for r in current(records, attempt)
    )


def recorded(
    records: Sequence[NoGraspAt], object_id: int, view: str, position_m: NDArray[np.float64], attempt: int
) -> bool:
    """Whether this object already has a record for this camera position under this view name since the
    last attempt. A V-NBV view reached from another fixed view may lie where an earlier one did: it
    gets a record under the new name too, so that the fixed view counts as tried.
    """
    p = np.asarray(position_m, dtype=float)
    return any(
        r.object_id == object_id
        and r.view == view
        and float(np.linalg.norm(np.asarray(r.position_m) - p)) < SAME_VIEW_M
        for r in current(records, attempt)
    )


def tried_from_view(records: Sequence[NoGraspAt], object_id: int, view: str, attempt: int) -> bool:
    """Whether ``object_id`` already had no grasp from the named view (or a V-NBV view reached from it)."""
    return any(r.object_id == object_id and r.view == view for r in current(records, attempt))


def tried_anywhere(records: Sequence[NoGraspAt], object_id: int, attempt: int) -> bool:
    """Whether ``object_id`` already had no grasp at some final view since the last attempt."""
    return any(r.object_id == object_id for r in current(records, attempt))


def like_failed(
    failures: Sequence[FailedGrasp],
    object_id: int,
    center_m: NDArray[np.float64],
    approach: NDArray[np.float64],
) -> bool:
    """Whether a grasp at ``center_m`` approaching along ``approach`` repeats a failed one on the object:
    the same region and side, or any grasp after a stop on the way (:attr:`FailedGrasp.on_the_way`) or
    after :data:`MAX_FAILED_PER_OBJECT` failures on it since the last removal.
    """
    c, a = np.asarray(center_m, dtype=float), np.asarray(approach, dtype=float)
    a = a / max(float(np.linalg.norm(a)), 1e-12)
    cos_max = float(np.cos(np.radians(SAME_APPROACH_DEG)))
    recent = sum(1 for f in failures if f.object_id == object_id and not f.before_removal)
    if recent >= MAX_FAILED_PER_OBJECT:
        return True
    for f in failures:
        if f.object_id != object_id:
            continue
        if f.on_the_way:
            return True
        if (
            float(np.linalg.norm(np.asarray(f.center_m) - c)) < SAME_REGION_M
            and float(np.dot(f.approach, a)) > cos_max
        ):
            return True
    return False


def after_removal(failures: Sequence[FailedGrasp]) -> list[FailedGrasp]:
    """The failures that still hold once an object was removed: a blocked path may be free now, and an
    object that failed repeatedly may be graspable (only the regions and sides of its failures stay).
    """
    return [replace(f, before_removal=True) for f in failures if not f.on_the_way]


def repeated_failures(failures: Sequence[FailedGrasp]) -> int:
    """How many failed attempts repeated the one before: the same object, the same region, the same side."""
    return sum(
        1
        for before, after in zip(failures, failures[1:], strict=False)
        if like_failed([before], after.object_id, np.asarray(after.center_m), np.asarray(after.approach))
    )


def summary(records: Sequence[NoGraspAt], failures: Sequence[FailedGrasp]) -> str:
    """One line naming what was tried: objects without a grasp by view, and the failed grasps."""
    by_view: dict[str, list[str]] = {}
    for r in records:
        labels = by_view.setdefault(r.view, [])
        if r.label not in labels:
            labels.append(r.label)
    parts = [
        f"no executable grasp on {', '.join(labels)} from the {view} view" for view, labels in by_view.items()
    ]
    if failures:
        parts.append(f"{len(failures)} failed grasp attempt(s)")
    return "; ".join(parts) if parts else "nothing recorded"
