"""Planning leaves: the TGV-Planner's grasp-order rules and camera motion (§IV-C).

Services (``setup`` kwargs): ``world`` (arm). The view centre of the fixed views is a run setting
(``view_center``: the workspace centre the robot was set up for, never the target's true position).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from drivers.protocols import MotionError
from visograsp_bt.core.types import SceneObject
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, TOP_DOWN_ELEVATION_DEG, view_on_sphere
from visograsp_bt.planning.relations import RelationParams
from visograsp_bt.planning.rules import high_occluders, objects_on, topmost_above
from visograsp_bt.planning.velocity_field import FieldParams, VelocityField
from visograsp_bt.planning.view_motion import (
    MotionParams,
    StepOutcome,
    camera_to_tcp,
)
from visograsp_bt.planning.vnbv_loop import VnbvLoop, camera_pose, vnbv_field

FIELD_SAMPLE_GRID = (6, 16)
"""Elevations x azimuths at which the field is sampled for the recording (``field_samples``)."""


@dataclass(frozen=True)
class RelationFields:
    """Thresholds of the spatial relations (§IV-C) shared by the planning leaves' parameters."""

    proximity_margin_m: float = RelationParams.proximity_margin_m
    """Isotropic box expansion of the Proximity relation (m)."""
    gamma_below_m: float = RelationParams.below_overlap_tolerance_m
    """Below: tolerated overlap of the lower object's top and the upper one's bottom (m)."""
    gamma_hl_m: float = RelationParams.high_low_threshold_m
    """High/Low: top-height difference threshold gamma_HL (m)."""

    def relations(self) -> RelationParams:
        """As :class:`RelationParams`."""
        return RelationParams(
            proximity_margin_m=self.proximity_margin_m,
            below_overlap_tolerance_m=self.gamma_below_m,
            high_low_threshold_m=self.gamma_hl_m,
        )


def _known(leaf: Leaf, port: str) -> int | None:
    """The object id of ``port`` when that object is in O', else None."""
    object_id = leaf.read(port, None)
    objects: list[SceneObject] = leaf.read("objects", [])
    return object_id if object_id is not None and any(o.object_id == object_id for o in objects) else None


def _label(objects: list[SceneObject], object_id: int | None) -> str:
    return next((o.label for o in objects if o.object_id == object_id), str(object_id))


class TargetKnown(Leaf):
    """Condition: the prompted target is in the object list O' (§IV-B). SUCCESS or FAILURE.

    Usage in YAML: ``- TargetKnown: {name: TargetKnown}``
    """

    READS = {
        "objects": Port(list, "the object list O'"),
        "target_id": Port(object, "id of the prompted target in O', or None"),
    }

    def update(self) -> Status:
        """Look the target up."""
        if _known(self, "target_id") is None:
            self.feedback_message = "target not in O'"
            return Status.FAILURE
        return self.succeed("target in O'")


class SetFocus(Leaf):
    """Make an object of O' the focus the grasp-order rules work on (the target, or the occluder the VLM
    named). SUCCESS; FAILURE (TARGET_NOT_FOUND) when the input names no object of O'.

    Usage in YAML: ``- SetFocus: {name: FocusOnTarget, inputs: {object_id: target_id}}``
    """

    READS = {
        "objects": Port(list, "the object list O'"),
        "object_id": Port(object, "id of the object to focus on (remap it)"),
    }
    WRITES = {"focus_id": Port(object, "id in O' of the focus object")}

    def update(self) -> Status:
        """Copy a known id."""
        object_id = _known(self, "object_id")
        if object_id is None:
            return self.fail(ErrorCode.TARGET_NOT_FOUND, f"{self.keys['object_id']} names no object of O'")
        self.write("focus_id", object_id)
        return self.succeed(f"focus: {_label(self.read('objects', []), object_id)}")


class SetGraspTarget(Leaf):
    """Make an object of O' the one to grasp now. SUCCESS; FAILURE (TARGET_NOT_FOUND) when the input
    names no object of O' (e.g. no removal target was chosen, or it was removed).

    Usage in YAML: ``- SetGraspTarget: {name: GraspFocus, inputs: {object_id: focus_id}}``
    """

    READS = {
        "objects": Port(list, "the object list O'"),
        "object_id": Port(object, "id of the object to grasp (remap it)"),
    }
    WRITES = {"current_target_id": Port(object, "id in O' of the object to grasp now")}

    def update(self) -> Status:
        """Copy a known id."""
        object_id = _known(self, "object_id")
        if object_id is None:
            return self.fail(ErrorCode.TARGET_NOT_FOUND, f"{self.keys['object_id']} names no object of O'")
        self.write("current_target_id", object_id)
        return self.succeed(f"grasp target: {_label(self.read('objects', []), object_id)}")


class FocusBelowObject(Leaf):
    """Condition, rule i (§IV-C): the focus lies Below another object of O'. SUCCESS or FAILURE.

    Usage in YAML: ``- FocusBelowObject: {name: FocusBelowObject}``
    """

    READS = {"objects": Port(list, "the object list O'"), "focus_id": Port(object, "id of the focus in O'")}

    @dataclass(frozen=True)
    class Params(RelationFields):
        """Parameters of FocusBelowObject (the relation thresholds)."""

    def update(self) -> Status:
        """Check the Below relation."""
        focus = _known(self, "focus_id")
        above = () if focus is None else objects_on(self.read("objects"), focus, self.params.relations())
        if not above:
            self.feedback_message = "nothing lies on the focus"
            return Status.FAILURE
        return self.succeed(f"the focus lies below {len(above)} object(s)")


class TargetObjectAbove(Leaf):
    """Rule i: make the top-most object lying on the focus the one to grasp now. SUCCESS; FAILURE
    (TARGET_NOT_FOUND) when nothing lies on the focus.

    Usage in YAML: ``- TargetObjectAbove: {name: GraspWhatLiesOnFocus}``
    """

    READS = {"objects": Port(list, "the object list O'"), "focus_id": Port(object, "id of the focus in O'")}
    WRITES = {"current_target_id": Port(object, "id in O' of the object to grasp now")}

    @dataclass(frozen=True)
    class Params(RelationFields):
        """Parameters of TargetObjectAbove (the relation thresholds)."""

    def update(self) -> Status:
        """Follow the Below links up."""
        focus = _known(self, "focus_id")
        objects: list[SceneObject] = self.read("objects", [])
        top = None if focus is None else topmost_above(objects, focus, self.params.relations())
        if top is None:
            return self.fail(ErrorCode.TARGET_NOT_FOUND, "nothing lies on the focus")
        self.write("current_target_id", top)
        return self.succeed(f"grasp first: {_label(objects, top)} (rule i)")


class HighOccluderNear(Leaf):
    """Condition, rules ii/iv (§IV-C): an object of O' is High relative to the object to grasp now
    (with ``proximal_only``: High and in Proximity). SUCCESS or FAILURE.

    Usage in YAML: ``- HighOccluderNear: {name: HighOccluderNear}``
    """

    READS = {
        "objects": Port(list, "the object list O'"),
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
    }

    @dataclass(frozen=True)
    class Params(RelationFields):
        """Parameters of HighOccluderNear."""

        proximal_only: bool = False
        """Count only the High objects in Proximity (rule ii) instead of every High object (rule iv)."""

    def update(self) -> Status:
        """Check the High (and Proximity) relations."""
        target = _known(self, "current_target_id")
        high = () if target is None else high_occluders(
            self.read("objects"), target, self.params.relations(), proximal_only=self.params.proximal_only
        )
        if not high:
            self.feedback_message = "no High occluder"
            return Status.FAILURE
        return self.succeed(f"{len(high)} High occluder(s)")


class ViewFinal(Leaf):
    """Condition: the current view is final: the V-NBV field stagnated here, or there was nothing to plan
    (``at_stagnation``; reset by MoveToView). SUCCESS or FAILURE.

    Usage in YAML: ``- ViewFinal: {name: ViewFinal}``
    """

    READS = {"at_stagnation": Port(bool, "the view is final")}

    def update(self) -> Status:
        """Read the flag."""
        if self.read("at_stagnation", False):
            return self.succeed("view is final")
        self.feedback_message = "view not final"
        return Status.FAILURE


class MoveAlongField(Leaf):
    """Follow the V-NBV field around the High occluders of the object to grasp now until it stagnates
    (§IV-C, :class:`~visograsp_bt.planning.vnbv_loop.VnbvLoop`).

    RUNNING while moving (and for ``dwell_s`` at the stagnation point, so fusion sees a few frames
    there); SUCCESS at the next-best view, with ``at_stagnation`` set; FAILURE (MOTION_FAILED) on a
    protective stop, (INVALID_INPUT) when there is no field (no High occluder: use HighOccluderNear
    first). The field is rebuilt every tick from the refined object list. Stops the arm when pre-empted.
    Usage in YAML: ``- MoveAlongField: {name: FollowField, radius_m: 0.3}``
    """

    MOVES_ARM = True
    READS = {
        "objects": Port(list, "the object list O'"),
        "current_target_id": Port(object, "id in O' of the object to grasp now (the sphere's centre)"),
        "camera_path": Port(object, "(N, 3) camera positions visited so far (m)"),
    }
    WRITES = {
        "at_stagnation": Port(bool, "the field has stagnated: the next-best view is reached"),
        "field_samples": Port(object, "(N, 6) hemisphere positions and field vectors, for the recording"),
        "camera_path": Port(object, "(N, 3) camera positions visited so far (m)"),
        "camera_path_m": Port(float, "length of the camera path so far (m)"),
    }

    @dataclass(frozen=True)
    class Params(RelationFields):
        """Parameters of MoveAlongField."""

        radius_m: float = 0.30
        """Hemisphere radius R_s around the focus object (m; public code 0.3)."""
        max_speed_mps: float = MotionParams.max_speed_mps
        """Camera speed along the sphere when the field is strong (m/s)."""
        stagnation_speed: float = FieldParams.stagnation_speed
        """Stagnation threshold on ||x_dot|| / M."""
        dwell_s: float = 0.5
        """Time to stay at the stagnation point before SUCCESS, so fusion sees a few frames there (s)."""
        period_s: float = 0.1
        """Control period: the commanded twist reaches the next step in this time (s; the tick period)."""

    def initialise(self) -> None:
        """Start following with fresh history."""
        self._loop: VnbvLoop | None = None
        self._stagnant_since: float | None = None

    def _record(self, field: VelocityField, x_world: NDArray[np.float64]) -> None:
        path = self.read("camera_path", None)
        path = x_world[None, :] if path is None else np.vstack([path, x_world])
        self.write("camera_path", path)
        self.write("camera_path_m", float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))
        if self._loop is not None and len(self._loop.follower.steps) % 10 != 1:
            return
        el = np.linspace(field.sphere.min_elevation_rad, np.radians(85.0), FIELD_SAMPLE_GRID[0])
        az = np.linspace(0.0, 2.0 * np.pi, FIELD_SAMPLE_GRID[1], endpoint=False)
        X = np.array([field.sphere.point(e, a) for e in el for a in az])
        self.write("field_samples", np.hstack([X, field.velocity_batch(X)]))

    def update(self) -> Status:
        """One step along the field."""
        assert self.world is not None
        arm = self.world.arm
        if self._stagnant_since is not None:
            if self.now_s() - self._stagnant_since >= self.params.dwell_s:
                self.write("at_stagnation", True)
                return self.succeed("next-best view reached")
            return self.running("dwelling at the next-best view")
        field = vnbv_field(
            self.read("objects", []),
            self.read("current_target_id", None),
            self.params.radius_m,
            relation_params=self.params.relations(),
            field_params=FieldParams(stagnation_speed=self.params.stagnation_speed),
        )
        if field is None:
            arm.stop()
            return self.fail(ErrorCode.INVALID_INPUT, "no High occluder around the object to grasp: no field")
        if arm.motion_state().error is MotionError.COLLISION:
            return self.fail(ErrorCode.MOTION_FAILED, f"protective stop: {arm.motion_state().message}")
        if self._loop is None:
            motion = MotionParams(max_speed_mps=self.params.max_speed_mps)
            self._loop = VnbvLoop(arm, field, motion=motion, dt_s=self.params.period_s)
        self._loop.set_field(field)
        x_now = camera_pose(arm)[:3, 3]
        step = self._loop.step()
        self._record(field, x_now)
        if step.done:
            self._stagnant_since = self.now_s()
            kind = "next-best view" if step.outcome is StepOutcome.STAGNANT else "reach-limited view"
            return self.running(f"{kind}: {step.reason}; dwelling")
        return self.running("detour around reach limit" if step.projected else "moving along the V-NBV field")


class MoveToView(Leaf):
    """Move the wrist camera to a fixed view of the workspace: the run's initial (45 deg) view, or a
    top-down view. RUNNING while moving, SUCCESS when there (``at_stagnation`` reset to False),
    FAILURE (NO_IK / MOTION_FAILED) when the view cannot be reached.

    A TCP below ``safe_height_m`` (after a grasp, or a protective stop in the clutter) first retreats
    straight up, so the joint-space move does not sweep through the objects. ``initial`` returns to the
    joint configuration the run started in (the robot's observation pose), which avoids a jump to
    another IK branch. Stops the arm when pre-empted.
    Usage in YAML: ``- MoveToView: {name: ReturnToInitialView, view: initial}``
    """

    MOVES_ARM = True
    READS = {"view_center": Port(object, "(3,) centre of the workspace the fixed views look at (m)")}
    WRITES = {
        "at_stagnation": Port(bool, "reset: a new view starts without stagnation"),
        "current_view": Port(str, "name of the fixed view the camera moved to last"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of MoveToView."""

        view: str = "initial"
        """"initial" (the pose the run started in) or "top_down"."""
        radius_m: float = 0.5
        """Distance of the top-down view from the view centre (m)."""
        safe_height_m: float = 0.30
        """TCP height above the table from which joint-space moves are safe (m)."""

    def __init__(self, name: str, params: Any = None, *, remap: Any = None) -> None:
        super().__init__(name, params, remap=remap)
        if self.params.view not in ("initial", "top_down"):
            raise ValueError(f"view must be 'initial' or 'top_down', got {self.params.view!r}")
        self._q_initial: NDArray[np.float64] | None = None

    def setup(self, **kwargs: Any) -> None:
        """Remember the joint configuration of the run's initial view."""
        super().setup(**kwargs)
        assert self.world is not None
        self._q_initial = self.world.arm.joint_state().positions.copy()

    def initialise(self) -> None:
        """Retreat upward if low, else start the move to the view."""
        assert self.world is not None
        T_world_tcp = self.world.arm.tcp_pose()
        self._retreating = T_world_tcp[2, 3] < self.params.safe_height_m
        if self._retreating:
            T_up = T_world_tcp.copy()
            T_up[2, 3] = self.params.safe_height_m
            self._state = self.world.arm.move_to_pose(T_up, linear=True)
            if self._state.error is not MotionError.NONE:
                self._retreating = False
        if not self._retreating:
            self._start_view_move()

    def _start_view_move(self) -> None:
        assert self.world is not None and self._q_initial is not None
        arm = self.world.arm
        self._retreating = False
        if self.params.view == "initial":
            self._state = arm.move_to_joints(self._q_initial)
        else:
            center = np.asarray(self.read("view_center"), dtype=float)
            T_world_camera = view_on_sphere(
                center, self.params.radius_m, TOP_DOWN_ELEVATION_DEG, INITIAL_AZIMUTH_DEG
            )
            self._state = arm.move_to_pose(camera_to_tcp(T_world_camera, arm.T_tcp_camera))

    def update(self) -> Status:
        """Poll the move (retreat first)."""
        assert self.world is not None
        state = self.world.arm.motion_state() if self._state.error is MotionError.NONE else self._state
        if self._retreating and not state.active:
            self._start_view_move()
            return self.running(f"moving to the {self.params.view} view")
        if state.error is MotionError.UNREACHABLE:
            return self.fail(ErrorCode.NO_IK, f"{self.params.view} view unreachable: {state.message}")
        if state.error is not MotionError.NONE:
            return self.fail(
                ErrorCode.MOTION_FAILED, f"move to {self.params.view} view failed: {state.message}"
            )
        if state.active:
            return self.running(
                "retreating upward" if self._retreating else f"moving to the {self.params.view} view"
            )
        self.write("at_stagnation", False)
        self.write("current_view", self.params.view)
        return self.succeed(f"at the {self.params.view} view")


LEAVES: tuple[type[Leaf], ...] = (
    TargetKnown,
    SetFocus,
    SetGraspTarget,
    FocusBelowObject,
    TargetObjectAbove,
    HighOccluderNear,
    ViewFinal,
    MoveAlongField,
    MoveToView,
)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
