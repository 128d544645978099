"""Planning leaves: the TGV-Planner's grasp-order rules and camera motion (§IV-C).

Services (``setup`` kwargs): ``world`` (arm). The view centre of the fixed views is a run setting
(``view_center``: the workspace centre the robot was set up for, never the target's true position).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from drivers.protocols import MotionError
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import SceneObject
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, TOP_DOWN_ELEVATION_DEG, view_on_sphere
from visograsp_bt.planning.relations import RelationParams
from visograsp_bt.planning.rules import DecisionKind, PlanningDecision, decide
from visograsp_bt.planning.velocity_field import FieldParams, Hemisphere, VelocityField
from visograsp_bt.planning.view_motion import (
    FieldFollower,
    MotionParams,
    StepOutcome,
    camera_to_tcp,
    ik_reachability,
    tcp_twist,
)

FIELD_SAMPLE_GRID = (6, 16)
"""Elevations x azimuths at which the field is sampled for the recording (``field_samples``)."""


class DecideGraspOrder(Leaf):
    """Apply the grasp-order rules i-iv to O' for the focus object and choose the current grasp target.

    The focus is the prompted target when it is known, else the occluder the VLM named. SUCCESS with
    ``decision`` and ``current_target_id``; FAILURE (TARGET_NOT_FOUND) while there is no focus.
    At a stagnation point with the focus still not graspable (q* <= q_max), the object the VLM wants
    removed first (``removal_id``, §IV-D criterion iii) becomes the current target, unless rule i
    already names an object lying on the focus.
    Usage in YAML: ``- DecideGraspOrder: {name: Decide, q_max: ${q_max}}``
    """

    READS = {
        "objects": Port(list, "the object list O'"),
        "target_id": Port(object, "id of the prompted target in O', or None"),
        "occluder_id": Port(object, "id of the presumed occluder from FindOccluder, or None"),
        "removal_id": Port(object, "id of the object the VLM wants removed next, or None"),
        "at_stagnation": Port(bool, "the V-NBV field has stagnated at the current view"),
        "grasp_quality": Port(dict, "object id -> (q*, kappa*) of its best fused grasp"),
    }
    WRITES = {
        "decision": Port(PlanningDecision, "the rules' decision for the focus object"),
        "current_target_id": Port(object, "id in O' of the object to grasp now, or None"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of DecideGraspOrder."""

        q_max: float = 0.5
        """The focus counts as graspable when its best grasp's quality exceeds this (rule ii)."""
        proximity_margin_m: float = RelationParams.proximity_margin_m
        """Isotropic box expansion of the Proximity relation (m)."""
        gamma_below_m: float = RelationParams.below_overlap_tolerance_m
        """Below: tolerated overlap of the lower object's top and the upper one's bottom (m)."""
        gamma_hl_m: float = RelationParams.high_low_threshold_m
        """High/Low: top-height difference threshold gamma_HL (m)."""
        view_planning: bool = True
        """False: High occluders never trigger V-NBV (fixed-view ablations); the view is final."""

    def update(self) -> Status:
        """Decide for the current focus."""
        objects: list[SceneObject] = self.read("objects", [])
        known = {o.object_id for o in objects}
        focus = self.read("target_id", None)
        if focus not in known:
            focus = self.read("occluder_id", None)
        if focus not in known:
            self.write("current_target_id", None)
            self.write(
                "decision", PlanningDecision(DecisionKind.TARGET_UNKNOWN, None, reason="no focus object")
            )
            return self.fail(ErrorCode.TARGET_NOT_FOUND, "target not found and no presumed occluder")
        quality = self.read("grasp_quality", {}).get(focus)
        params = RelationParams(
            proximity_margin_m=self.params.proximity_margin_m,
            below_overlap_tolerance_m=self.params.gamma_below_m,
            high_low_threshold_m=self.params.gamma_hl_m,
        )
        decision = decide(
            objects,
            focus,
            target_graspable=None if quality is None else quality[0] > self.params.q_max,
            at_stagnation=bool(self.read("at_stagnation", False)),
            params=params,
        )
        if decision.kind is DecisionKind.VIEW_PLAN and not self.params.view_planning:
            decision = dataclasses.replace(
                decision, kind=DecisionKind.GRASP_TARGET, reason="fixed view: V-NBV disabled, view is final"
            )
        current = decision.object_id
        removal = self.read("removal_id", None)
        stagnant_without_grasp = bool(self.read("at_stagnation", False)) and not (
            quality is not None and quality[0] > self.params.q_max
        )
        if (
            stagnant_without_grasp
            and removal in known
            and decision.kind is not DecisionKind.REMOVE_OBJECT_ABOVE
        ):
            current = removal
        self.write("decision", decision)
        self.write("current_target_id", current)
        return self.succeed(f"{decision.kind.value}: {decision.reason}")


def _camera_pose_now(world: Any) -> Mat4:
    return world.arm.tcp_pose() @ world.arm.T_tcp_camera


class MoveAlongField(Leaf):
    """Follow the V-NBV field around the High occluders of the focus until it stagnates (§IV-C).

    Only a ``view_plan`` decision moves the camera. RUNNING while moving (and for ``dwell_s`` at the
    stagnation point); SUCCESS at the next-best view, with ``at_stagnation`` set; SUCCESS at once when
    there is nothing to plan (another decision, or no High occluder: the current view is final) or
    when this view already stagnated (``at_stagnation``, reset by MoveToView); FAILURE (MOTION_FAILED)
    on a protective stop. The field is rebuilt every tick from the refined object list. Stops the arm
    when pre-empted.
    Usage in YAML: ``- MoveAlongField: {name: FollowField, radius_m: 0.3}``
    """

    MOVES_ARM = True
    READS = {
        "objects": Port(list, "the object list O'"),
        "decision": Port(PlanningDecision, "the rules' decision (focus and High occluders)"),
        "camera_path": Port(object, "(N, 3) camera positions visited so far (m)"),
        "at_stagnation": Port(bool, "the current view already stagnated"),
    }
    WRITES = {
        "at_stagnation": Port(bool, "the field has stagnated: the next-best view is reached"),
        "field_samples": Port(object, "(N, 6) hemisphere positions and field vectors, for the recording"),
        "camera_path": Port(object, "(N, 3) camera positions visited so far (m)"),
        "camera_path_m": Port(float, "length of the camera path so far (m)"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of MoveAlongField."""

        radius_m: float = 0.30
        """Hemisphere radius R_s around the focus object (m; public code 0.3)."""
        max_speed_mps: float = MotionParams.max_speed_mps
        """Camera speed along the sphere when the field is strong (m/s)."""
        stagnation_speed: float = FieldParams.stagnation_speed
        """Stagnation threshold on ||x_dot|| / M."""
        dwell_s: float = 0.5
        """Time to stay at the stagnation point before SUCCESS, so fusion sees a few frames there (s)."""

    def initialise(self) -> None:
        """Start following with fresh history."""
        self._follower: FieldFollower | None = None
        self._stagnant_since: float | None = None
        self._reason = ""

    def _field(self, decision: PlanningDecision, objects: list[SceneObject]) -> VelocityField | None:
        by_id = {o.object_id: o for o in objects}
        focus = by_id.get(decision.object_id) if decision.object_id is not None else None
        occluders = [by_id[i].box for i in decision.high_occluder_ids if i in by_id]
        if focus is None or not occluders:
            return None
        center = np.asarray(focus.box.center_world, dtype=float)
        sphere = Hemisphere(center_world=center, radius_m=self.params.radius_m)
        return VelocityField.from_boxes(
            center, occluders, sphere, params=FieldParams(stagnation_speed=self.params.stagnation_speed)
        )

    def _record(self, field: VelocityField, x_world: NDArray[np.float64]) -> None:
        path = self.read("camera_path", None)
        path = x_world[None, :] if path is None else np.vstack([path, x_world])
        self.write("camera_path", path)
        self.write("camera_path_m", float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))
        if self._follower is not None and len(self._follower.steps) % 10 != 1:
            return
        el = np.linspace(field.sphere.min_elevation_rad, np.radians(85.0), FIELD_SAMPLE_GRID[0])
        az = np.linspace(0.0, 2.0 * np.pi, FIELD_SAMPLE_GRID[1], endpoint=False)
        X = np.array([field.sphere.point(e, a) for e in el for a in az])
        self.write("field_samples", np.hstack([X, field.velocity_batch(X)]))

    def update(self) -> Status:
        """One step along the field."""
        assert self.world is not None
        arm = self.world.arm
        if self._stagnant_since is None and self.read("at_stagnation", False):
            return self.succeed("view already at stagnation")
        decision: PlanningDecision = self.read("decision")
        field = (
            self._field(decision, self.read("objects", []))
            if decision.kind is DecisionKind.VIEW_PLAN
            else None
        )
        if field is None:
            self.write("at_stagnation", True)
            return self.succeed("nothing to plan: view kept")
        if arm.motion_state().error is MotionError.COLLISION:
            return self.fail(ErrorCode.MOTION_FAILED, f"protective stop: {arm.motion_state().message}")
        T_now = _camera_pose_now(self.world)
        if self._follower is None:
            reach = ik_reachability(
                arm.solve_ik, arm.T_tcp_camera, joint_positions=lambda: arm.joint_state().positions
            )
            self._follower = FieldFollower(
                field, is_reachable=reach, params=MotionParams(max_speed_mps=self.params.max_speed_mps)
            )
        self._follower.field = field
        step = self._follower.step(T_now[:3, 3], T_now)
        self._record(field, T_now[:3, 3])
        if step.done or self._stagnant_since is not None:
            arm.stop()
            if self._stagnant_since is None:
                self._stagnant_since = self.now_s()
                self._reason = step.reason
            self.write("at_stagnation", True)
            if self.now_s() - self._stagnant_since >= self.params.dwell_s:
                kind = "next-best view" if step.outcome is StepOutcome.STAGNANT else "reach-limited view"
                return self.succeed(f"{kind} reached")
            return self.running("dwelling at the next-best view")
        self.write("at_stagnation", False)
        v, w = tcp_twist(T_now, step.T_world_camera, arm.T_tcp_camera, 0.1)
        arm.command_velocity(v, w)
        return self.running(
            "moving along the V-NBV field" if not step.projected else "detour around reach limit"
        )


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
    WRITES = {"at_stagnation": Port(bool, "reset: a new view starts without stagnation")}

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
        return self.succeed(f"at the {self.params.view} view")


LEAVES: tuple[type[Leaf], ...] = (DecideGraspOrder, MoveAlongField, MoveToView)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
