"""Grasping leaves: per-frame grasp generation, RT-UMGF fusion, execution criteria, grasp execution.

Services (``setup`` kwargs): ``world`` (arm, gripper), ``grasp_generator``
(:class:`visograsp_bt.grasping.generator.GraspGenerator`), ``grasp_buffer``
(:class:`visograsp_bt.grasping.fusion.GraspBuffer`), ``amov3d`` (to forget an object grasped away).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from drivers.grasp_execution import GraspExecution, GraspExecutionParams, GraspOutcome, GraspPhase
from drivers.protocols import MotionError
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import GraspPose, GraspSet, OrientedBox, RGBDFrame, SceneObject
from visograsp_bt.core.view_change import NEW_VIEW_DEG, NEW_VIEW_M, NewViewRule, ViewCounter
from visograsp_bt.executive.param_types import NON_NEGATIVE, UNIT_INTERVAL, FileOf
from visograsp_bt.grasping.approach_bins import ApproachCheck, bins_freed_by_removal
from visograsp_bt.grasping.criteria import ExecutionCriteria, should_execute
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.grasping.generator import GraspGenerator
from visograsp_bt.grasping.learning.calibration import SuccessCalibration
from visograsp_bt.grasping.pointcloud import voxel_subsample
from visograsp_bt.grasping.poses import PoseParams, select_pose
from visograsp_bt.perception.amov3d import Amov3D
from visograsp_bt.planning.failure_memory import FailedGrasp, after_removal, like_failed

MAX_RANKED_GRASPS = 20
"""Fused grasps of the current target tried, best first, before SelectGrasp gives up (IK, bins)."""


def _view_gate(new_view_m: float, new_view_deg: float) -> ViewCounter:
    """Tells new views from repeats: a frame from (almost) the camera pose of the last accepted one, with
    no grasp attempt since (the attempt number is the epoch: an attempt may change the scene), repeats it.
    """
    return ViewCounter(NewViewRule(moved_m=new_view_m, turned_deg=new_view_deg))


def _attempt_number(leaf: Leaf) -> int:
    return int((leaf.read("grasp_attempt", None) or {}).get("number", 0))


class GenerateGrasps(Leaf):
    """Run the grasp generator on the latest frame (contact grasps with baseline vMF, §IV-D). SUCCESS.

    A frame from the same view as the last generated one (see FuseGrasps) keeps that frame's grasps:
    the generator would only repeat them, and it is the costliest part of a tick at a standing camera.
    Usage in YAML: ``- GenerateGrasps: {name: Generate}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame"),
        "grasp_attempt": Port(dict, "the latest grasp attempt (a new one makes the same view new)"),
    }
    WRITES = {"frame_grasps": Port(GraspSet, "this frame's grasps (world frame)")}

    @dataclass(frozen=True)
    class Params:
        """Parameters of GenerateGrasps."""

        new_view_m: float = NEW_VIEW_M
        """A frame is a new view when the camera moved this far since the last generated frame (m)..."""
        new_view_deg: float = NEW_VIEW_DEG
        """... or turned this much (deg)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_generator``."""
        super().setup(**kwargs)
        self.generator: GraspGenerator = self.require(kwargs, "grasp_generator")
        self._gate = _view_gate(self.params.new_view_m, self.params.new_view_deg)
        self._grasps: GraspSet | None = None

    def update(self) -> Status:
        """Generate on new views."""
        frame: RGBDFrame = self.read("frame")
        new_view = self._gate.accept(frame.T_world_camera, _attempt_number(self))
        if not new_view and self._grasps is not None:
            self.write("frame_grasps", self._grasps)
            return self.succeed("same view: grasps kept")
        self._grasps = self.generator.generate(frame)
        self.write("frame_grasps", self._grasps)
        return self.succeed("grasps generated" if len(self._grasps) else "no grasp in this frame")


class FuseGrasps(Leaf):
    """RT-UMGF update (Eqs. 8-12): fuse this frame's grasps into the buffer, age out seen-through ones,
    attribute grasps to O' and publish each object's best (q*, kappa*). SUCCESS.

    Evidence comes from views: a frame taken from (almost) the same camera pose as the last fused one
    repeats that observation, so it is not fused again (kappa would otherwise grow with the frame rate
    at a standing camera) until the camera moves or a grasp attempt changed the scene.
    With ``fuse: false`` the buffer holds only the latest frame's grasps (the *w/o GF* ablation).
    Usage in YAML: ``- FuseGrasps: {name: Fuse, fuse: true}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame (for free-space carving)"),
        "frame_grasps": Port(GraspSet, "this frame's grasps"),
        "objects": Port(list, "the object list O' (for attribution)"),
        "grasp_attempt": Port(
            dict, "the latest grasp attempt (a new one re-enables fusion at the same view)"
        ),
    }
    WRITES = {
        "fused_grasps": Port(GraspSet, "the fused grasp buffer"),
        "grasp_quality": Port(dict, "object id -> (q*, kappa*) of its best fused grasp"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of FuseGrasps."""

        fuse: bool = True
        """Fuse across frames (RT-UMGF); false keeps only the latest frame's grasps."""
        new_view_m: float = NEW_VIEW_M
        """A frame is a new view when the camera moved this far since the last fused frame (m)..."""
        new_view_deg: float = NEW_VIEW_DEG
        """... or turned this much (deg)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_buffer``."""
        super().setup(**kwargs)
        self.buffer: GraspBuffer = self.require(kwargs, "grasp_buffer")
        self._gate = _view_gate(self.params.new_view_m, self.params.new_view_deg)

    def update(self) -> Status:
        """Fuse (new views only), carve, attribute, rank."""
        frame: RGBDFrame = self.read("frame")
        objects: list[SceneObject] = self.read("objects", [])
        if not self.params.fuse:
            self.buffer.prune(float("inf"))
            stats = self.buffer.update(self.read("frame_grasps"), frame.stamp_s)
            message = f"latest frame only: {stats.size} grasps"
        elif self._gate.accept(frame.T_world_camera, _attempt_number(self)):
            self.buffer.carve_free_space(frame)
            stats = self.buffer.update(self.read("frame_grasps"), frame.stamp_s)
            message = f"fused a new view: {stats.size} grasps"
        else:
            message = f"same view: {len(self.buffer)} grasps kept"
        self.buffer.attribute(objects)
        quality: dict[int, tuple[float, float]] = {}
        for obj in objects:
            best = self.buffer.best_grasp(obj.object_id)
            if best is not None:
                quality[obj.object_id] = (best.quality, best.kappa)
        self.write("fused_grasps", self.buffer.grasps())
        self.write("grasp_quality", quality)
        return self.succeed(message.split(":")[0])


class GraspCriteriaMet(Leaf):
    """Condition: the current target's best fused grasp meets the execution criteria (§IV-D):
    q* > q_max and kappa* > kappa_max (criterion ii, unless ``kappa_criterion`` is false), or q* > q_max
    alone at a final view (``at_stagnation``); else FAILURE (NO_GRASP).

    Usage in YAML: ``- GraspCriteriaMet: {name: ReadyToGrasp, q_max: ${q_max}, kappa_max: ${kappa_max}}``
    """

    READS = {
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "grasp_quality": Port(dict, "object id -> (q*, kappa*)"),
        "at_stagnation": Port(bool, "the V-NBV field has stagnated"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of GraspCriteriaMet."""

        q_max: Annotated[float, UNIT_INTERVAL] = ExecutionCriteria.q_max
        """Quality threshold q_max (criterion i)."""
        kappa_max: Annotated[float, NON_NEGATIVE] = ExecutionCriteria.kappa_max
        """Baseline-precision threshold kappa_max (criterion ii)."""
        kappa_criterion: bool = True
        """False: criterion ii never holds, a grasp is executed only at a final view (w/o GF)."""
        success_calibration: Annotated[str, FileOf("grasp calibration", SuccessCalibration.load)] = ""
        """A ``grasps calibrate`` JSON file: criteria i and ii become p(success | q*, kappa*) >=
        p_success_min ("": the thresholds)."""
        p_success_min: Annotated[float, UNIT_INTERVAL] = ExecutionCriteria.p_success_min
        """Smallest calibrated success probability to grasp before a final view."""

    def setup(self, **kwargs: Any) -> None:
        """Read the calibration file, if one is named (the tree loader checked it already)."""
        super().setup(**kwargs)
        path = self.params.success_calibration
        self.criteria = ExecutionCriteria(
            q_max=self.params.q_max,
            kappa_max=self.params.kappa_max,
            kappa_criterion=self.params.kappa_criterion,
            success_calibration=SuccessCalibration.load(Path(path)) if path else None,
            p_success_min=self.params.p_success_min,
        )

    def update(self) -> Status:
        """Check the criteria."""
        target = self.read("current_target_id", None)
        best = self.read("grasp_quality", {}).get(target)
        if best is None:
            return self.fail(ErrorCode.NO_GRASP, "no fused grasp on the current target")
        q, kappa = best
        at_stagnation = bool(self.read("at_stagnation", False))
        if should_execute(q, kappa, at_stagnation, criteria=self.criteria):
            return self.succeed("grasp criteria met" + (" at stagnation" if at_stagnation else ""))
        below = "p_success_min" if self.criteria.success_calibration else "q_max/kappa_max"
        return self.fail(ErrorCode.NO_GRASP, f"best grasp below {below}")


FINGER_REACH_M = 0.08
"""Surface points of the neighbours farther than this outside the grasped object's box cannot meet a
finger of a grasp on it (half the 2F-85 stroke plus a finger, or the finger length; m)."""


def unseen_floor_z(own: SceneObject, *, in_container: bool, unseen_below_m: float, reach_m: float) -> float:
    """Height the fingers of a grasp on ``own`` must stay above: ``reach_m`` below its lowest seen
    point when its box (completed down to its support) reaches more than ``unseen_below_m`` below that
    point, i.e. its lower part was never seen; -inf otherwise, or inside a container (whose seen walls
    bound what lies beside it).

    A grasp from above on a box lying on a hidden, wider box put the pads 20 mm below the rim, the
    fingertips 20 mm deeper, past the top box's bottom edge: they closed on the box under it and both
    were lifted (dev occluded-stacked-9, -6). The reach lets a grasp at a ball's equator pass: a ball's
    own underside is never seen, but from a side view its lowest seen point lies within a few mm of
    the table.
    """
    pts = np.asarray(own.points_world, dtype=float).reshape(-1, 3)
    if in_container or len(pts) == 0:
        return -np.inf
    seen_bottom = float(pts[:, 2].min())
    if seen_bottom - float(own.box.min_z) <= unseen_below_m:
        return -np.inf
    return seen_bottom - reach_m


class _Neighbours:
    """What the fingers of a grasp on ``target`` must stay out of: the other objects' boxes, except the
    box of a container of the target (a bowl it lies in: that box holds the target itself), and the
    surface points seen of every other object near the target. A container is never a blocker to
    remove: taking it away would take the target with it.
    """

    def __init__(self, objects: list[SceneObject], target: int) -> None:
        own = next((o for o in objects if o.object_id == target), None)
        others = [o for o in objects if o.object_id != target]
        centre = None if own is None else np.asarray(own.box.center_world, dtype=float)[None, :]
        self._containers = {
            o.object_id for o in others if centre is not None and bool(o.box.contains(centre)[0])
        }
        self._boxes = {o.object_id: o.box for o in others if o.object_id not in self._containers}
        self._points: dict[int, NDArray[np.float64]] = {}
        for o in others:
            pts = np.asarray(o.points_world, dtype=float).reshape(-1, 3)
            near = pts if own is None else pts[own.box.contains(pts, margin_m=FINGER_REACH_M)]
            if len(near):
                self._points[o.object_id] = near
        self.own = own
        self.removable = [o.object_id for o in others if o.object_id not in self._containers]
        """The neighbours a recovery may remove to free an approach (containers excluded)."""
        self._all_points = (
            np.vstack(list(self._points.values())) if self._points else np.zeros((0, 3), dtype=float)
        )

    @property
    def in_container(self) -> bool:
        """Whether the target lies in a container of O'."""
        return bool(self._containers)

    def boxes(self, object_id: int | None = None) -> list[OrientedBox]:
        """The boxes to stay out of (of one neighbour, or of all)."""
        if object_id is None:
            return list(self._boxes.values())
        return [self._boxes[object_id]] if object_id in self._boxes else []

    def points(self, object_id: int | None = None) -> NDArray[np.float64]:
        """The surface points to keep clear of (of one neighbour, or of all)."""
        if object_id is None:
            return self._all_points
        return self._points.get(object_id, np.zeros((0, 3), dtype=float))


class SelectGrasp(Leaf):
    """Find an executable grasp on the current target: the best fused grasps turned into 6-DoF gripper
    poses that are reachable (IK), approach through a free bin, keep the fingers out of the other
    objects' boxes in O' and clear of the surface points seen of them (a container the target lies in:
    only its points), keep out of the unseen space below a target whose lower part was never seen
    (:func:`unseen_floor_z`), and do not repeat a failed grasp (``failed_grasps``: same region, same side).
    SUCCESS with ``grasp_pose``; FAILURE (NO_GRASP / NO_IK) when there is none.

    Writes ``approach_blockers``: the objects whose boxes the fingers of the best grasps would enter,
    most often first (what a recovery may remove; never a container of the target). Grasps with no
    approach clear of the neighbours' boxes are forbidden in the buffer (so q* reflects only feasible
    grasps from then on); grasps blocked only by a neighbour's points are not (the ban is permanent,
    and they are free once that neighbour is removed).
    Usage in YAML: ``- SelectGrasp: {name: ExecutableGraspExists}``
    """

    READS = {
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "objects": Port(list, "the object list O': the fingers stay out of the other objects' boxes"),
        "failed_grasps": Port(list, "executed grasps that held nothing (FailedGrasp): not repeated"),
    }
    WRITES = {
        "grasp_pose": Port(GraspPose, "the chosen gripper pose (TCP frame at the grasp)"),
        "approach_blockers": Port(dict, "{'object_id': target, 'blockers': ids, most-blocking first}"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of SelectGrasp."""

        max_tilt_deg: float = PoseParams.max_tilt_deg
        """Largest angle between the approach and world down (deg)."""
        min_bin_score: float = PoseParams.min_bin_score
        """Smallest collision-free score of an approach bin."""
        keep_out_of_unseen: bool = True
        """Whether the fingers stay near the target's lowest seen point when its lower part was never
        seen (:func:`unseen_floor_z`)."""
        unseen_below_m: float = 0.01
        """The target's box reaching this far below its lowest seen point means its lower part was never
        seen (m)."""
        unseen_reach_m: float = 0.01
        """How far below that lowest seen point the fingers may reach (m)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_buffer``."""
        super().setup(**kwargs)
        self.buffer: GraspBuffer = self.require(kwargs, "grasp_buffer")

    def update(self) -> Status:
        """Pick the best executable grasp."""
        assert self.world is not None
        target = self.read("current_target_id", None)
        ranked = self.buffer.ranked_indices(target)[:MAX_RANKED_GRASPS]
        if target is None or len(ranked) == 0:
            return self.fail(ErrorCode.NO_GRASP, "no fused grasp with an approachable bin on the target")
        grasps = self.buffer.grasps()
        arm = self.world.arm

        def reachable(T_world_tcp: Mat4) -> bool:
            return arm.solve_ik(T_world_tcp) is not None

        failures: list[FailedGrasp] = self.read("failed_grasps", [])

        def executable(T_world_tcp: Mat4) -> bool:
            repeat = like_failed(failures, int(target), T_world_tcp[:3, 3], T_world_tcp[:3, 2])
            return not repeat and reachable(T_world_tcp)

        objects: list[SceneObject] = self.read("objects", [])
        neighbours = _Neighbours(objects, int(target))
        floor = (
            -np.inf
            if neighbours.own is None or not self.params.keep_out_of_unseen
            else unseen_floor_z(
                neighbours.own,
                in_container=neighbours.in_container,
                unseen_below_m=self.params.unseen_below_m,
                reach_m=self.params.unseen_reach_m,
            )
        )
        params = PoseParams(
            min_bin_score=self.params.min_bin_score,
            max_tilt_deg=self.params.max_tilt_deg,
            finger_floor_z_m=floor,
        )
        hits: dict[int, int] = {}
        blocked = 0
        chosen: GraspPose | None = None
        for i in ranked:
            pose = select_pose(
                grasps,
                int(i),
                params=params,
                reachable=executable,
                object_id=int(target),
                obstacles=neighbours.boxes(),
                obstacle_points=neighbours.points(),
            )
            if pose is not None:
                chosen = pose
                break
            blocked += self._note_blockers(grasps, int(i), params, neighbours, hits)
        order = sorted(hits, key=lambda k: (-hits[k], k))
        self.write("approach_blockers", {"object_id": target, "blockers": order})
        if chosen is not None:
            self.write("grasp_pose", chosen)
            return self.succeed("executable grasp selected")
        return self.fail(
            ErrorCode.NO_IK,
            f"none of the {len(ranked)} best grasps is executable "
            f"({blocked} put a finger into a neighbour's box)",
        )

    def _note_blockers(
        self, grasps: GraspSet, i: int, params: PoseParams, neighbours: _Neighbours, hits: dict[int, int]
    ) -> bool:
        """Whether every acceptable approach of grasp ``i`` puts a finger into a neighbour; if so, count
        each neighbour that alone blocks it in ``hits``. A grasp inside a neighbour's box is also
        forbidden in the buffer (q* then reflects feasible grasps); one blocked only by a neighbour's
        points is not (the ban is permanent, and it is free once that neighbour is removed).
        """
        if select_pose(grasps, i, params=params) is None:
            return False  # no acceptable, collision-free bin at all: nothing a neighbour blocks
        boxes_block = select_pose(grasps, i, params=params, obstacles=neighbours.boxes()) is None
        if boxes_block:
            center = grasps.contacts[i] + 0.5 * grasps.widths[i] * grasps.baseline_mu[i]
            self.buffer.forbid(center, grasps.baseline_mu[i])
        elif (
            select_pose(
                grasps, i, params=params, obstacles=neighbours.boxes(), obstacle_points=neighbours.points()
            )
            is not None
        ):
            return False
        for object_id in neighbours.removable:
            one = select_pose(
                grasps,
                i,
                params=params,
                obstacles=neighbours.boxes(object_id),
                obstacle_points=neighbours.points(object_id),
            )
            if one is None:
                hits[object_id] = hits.get(object_id, 0) + 1
        return True


MAX_BLOCKER_GRASPS = 32
"""Fused grasps of the object to grasp now whose approach bins FindApproachBlockers tests, best first."""


class FindApproachBlockers(Leaf):
    """Find the neighbours that crowd the approach of the object to grasp now.

    For its best fused grasps (approachable or not), count the acceptable approach bins that each other
    object's seen surface blocks and that would be free without it (the gripper's box model against the
    points of O' and the table, the test the generators make on every frame). A grasp's quality falls
    with its blocked bins, so this is what to remove when the criteria do not hold although the object
    is in view. Writes ``approach_blockers`` (most bins freed first; never a container of the object):
    SUCCESS when some neighbour blocks a bin; FAILURE (NO_GRASP) when none does or the object has no
    fused grasp.
    Usage in YAML: ``- FindApproachBlockers: {name: WhatCrowdsTheApproach}``
    """

    READS = {
        "current_target_id": Port(object, "id in O' of the object to grasp now"),
        "objects": Port(list, "the object list O': the neighbours' surface points"),
    }
    WRITES = {
        "approach_blockers": Port(dict, "{'object_id': target, 'blockers': ids, most bins freed first}"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of FindApproachBlockers."""

        max_tilt_deg: float = PoseParams.max_tilt_deg
        """Only approach bins within this angle of world down count (deg)."""
        margin_m: float = 0.005
        """Growth of the gripper boxes in the test (m), as the generators'."""
        cell_m: float = 0.007
        """Voxel size the object list's points are thinned to for the test (m)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_buffer``."""
        super().setup(**kwargs)
        self.buffer: GraspBuffer = self.require(kwargs, "grasp_buffer")

    def update(self) -> Status:
        """Count the bins each neighbour blocks."""
        target = self.read("current_target_id", None)
        objects: list[SceneObject] = self.read("objects", [])
        own = next((o for o in objects if o.object_id == target), None)
        rows = self.buffer.ranked_indices(target, approachable=False)[:MAX_BLOCKER_GRASPS]
        if own is None or len(rows) == 0:
            return self.fail(ErrorCode.NO_GRASP, "no fused grasp on the object to grasp now")
        g = self.buffer.grasps().take(rows)
        neighbours = _Neighbours(objects, int(own.object_id))
        near = {j: self._thin(neighbours.points(j)) for j in (o.object_id for o in objects) if j != target}
        check = ApproachCheck(
            num_bins=self.buffer.num_bins,
            margin_m=self.params.margin_m,
            table_min_z_m=PoseParams.table_z_m + PoseParams.table_clearance_m,
        )
        own_points = self._thin(np.asarray(own.points_world, dtype=float).reshape(-1, 3))
        freed = bins_freed_by_removal(
            g.contacts,
            g.baseline_mu,
            g.widths,
            own_points,
            {j: p for j, p in near.items() if len(p)},
            check,
            max_tilt_deg=self.params.max_tilt_deg,
        )
        order = sorted((j for j in neighbours.removable if freed.get(j, 0) > 0), key=lambda j: (-freed[j], j))
        self.write("approach_blockers", {"object_id": target, "blockers": order})
        if not order:
            return self.fail(ErrorCode.NO_GRASP, "no neighbour blocks an approach bin")
        labels = {o.object_id: o.label for o in objects}
        most = ", ".join(f"{labels.get(j, j)} ({freed[j]} bins)" for j in order[:3])
        return self.succeed(f"approach bins blocked by {most}")

    def _thin(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        return points[voxel_subsample(points, self.params.cell_m)] if len(points) else points


class ExecuteGrasp(Leaf):
    """Execute ``grasp_pose``: hover, pre-grasp, approach, close, lift (non-blocking, one phase per tick).

    RUNNING while executing; SUCCESS when the gripper reports an object after the lift; FAILURE
    (GRASP_FAILED: nothing held; NO_IK: pre-grasp unreachable; MOTION_FAILED: protective stop, or a
    phase outlasting ``phase_timeout_s``).
    Writes ``grasp_attempt`` when an attempt starts and ends (what an experimenter watching the robot
    sees), and ``grasp_outcome``. Stops the arm when pre-empted.
    Usage in YAML: ``- ExecuteGrasp: {name: Execute, lift_height_m: 0.15}``
    """

    MOVES_ARM = True
    READS = {"grasp_pose": Port(GraspPose, "the gripper pose to execute")}
    WRITES = {
        "grasp_attempt": Port(dict, "{'number', 'phase': 'started'|'finished', 'held', 'object_id'}"),
        "grasp_outcome": Port(GraspOutcome, "what the robot knows after the attempt"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of ExecuteGrasp."""

        pregrasp_backoff_m: float = GraspExecutionParams.pregrasp_backoff_m
        """Pre-grasp distance back along the approach (m)."""
        lift_height_m: float = GraspExecutionParams.lift_height_m
        """Height of the final lift (m)."""
        grip_force_n: float = GraspExecutionParams.grip_force_n
        """Force limit of the close (N)."""
        phase_timeout_s: float = 20.0
        """Watchdog: a phase (hover, pre-grasp, approach, closing, lifting) that lasts longer than this
        ends the attempt as a motion failure, the arm stopped (s)."""

    def setup(self, **kwargs: Any) -> None:
        """Build the grasp primitive on the world's arm and gripper."""
        super().setup(**kwargs)
        assert self.world is not None
        params = GraspExecutionParams(
            pregrasp_backoff_m=self.params.pregrasp_backoff_m,
            lift_height_m=self.params.lift_height_m,
            grip_force_n=self.params.grip_force_n,
        )
        self.execution = GraspExecution(self.world.arm, self.world.gripper, params)
        self.attempts = 0

    def initialise(self) -> None:
        """Start the attempt; an unreachable pre-grasp fails before any motion (no attempt)."""
        pose: GraspPose = self.read("grasp_pose")
        self._pose = pose
        self.execution.start(pose.T_world_grasp, pose.width_m)
        self._phase, self._phase_since = self.execution.phase, self.now_s()
        self._announced = self.execution.phase is not GraspPhase.FAILED
        if self._announced:
            self.attempts += 1
            self.write("grasp_attempt", self._attempt("started", held=False))

    def _attempt(self, phase: str, *, held: bool) -> dict[str, Any]:
        return {"number": self.attempts, "phase": phase, "held": held, "object_id": self._pose.object_id}

    def update(self) -> Status:
        """Advance the primitive."""
        phase = self.execution.update()
        if phase is not self._phase:
            self._phase, self._phase_since = phase, self.now_s()
        elif self.now_s() - self._phase_since > self.params.phase_timeout_s:
            phase = self.execution.abandon(f"did not finish within {self.params.phase_timeout_s:g} s")
        if phase not in (GraspPhase.DONE, GraspPhase.FAILED):
            return self.running(f"grasp: {phase.value}")
        outcome = self.execution.outcome
        assert outcome is not None
        self.write("grasp_outcome", outcome)
        if not self._announced:
            return self.fail(ErrorCode.NO_IK, outcome.message)
        self.write("grasp_attempt", self._attempt("finished", held=outcome.held))
        if outcome.held:
            return self.succeed("object held")
        if outcome.error is not MotionError.NONE:
            return self.fail(ErrorCode.MOTION_FAILED, outcome.message)
        return self.fail(ErrorCode.GRASP_FAILED, outcome.message)


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class ReleaseObject(Leaf):
    """After an attempt: open the gripper and update what the robot believes. RUNNING while opening,
    then SUCCESS. A held object counts as removed: it leaves O' and the grasp buffer, and if it was
    the prompted target ``target_held`` becomes true — unless the gripper closed at a width that does
    not fit the grasped object's estimated width (something else came up, e.g. a neighbour): then the
    robot does not believe it holds that object, keeps it in O' and forbids the grasp. After a failed
    attempt the executed grasp is
    forbidden in the buffer (:meth:`GraspBuffer.forbid`): grasps like it are dropped and stay out when
    the same view is fused again, while the object's other grasps stay candidates; the attempt joins
    ``failed_grasps`` (a protective stop on the way to the grasp marks the arm's path as blocked: no
    grasp on that object until another object is removed).

    Usage in YAML: ``- ReleaseObject: {name: Release}``
    """

    READS = {
        "grasp_outcome": Port(GraspOutcome, "what the robot knows after the attempt"),
        "grasp_pose": Port(GraspPose, "the executed pose (its object id)"),
        "target_id": Port(object, "id of the prompted target in O'"),
        "failed_grasps": Port(list, "executed grasps that held nothing so far"),
    }
    WRITES = {
        "target_held": Port(bool, "the prompted target was grasped and lifted"),
        "objects": Port(list, "the object list O' after removing a grasped object"),
        "failed_grasps": Port(list, "executed grasps that held nothing (FailedGrasp), for SelectGrasp"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of ReleaseObject."""

        width_tolerance_m: float = 0.025
        """Largest difference between the closed width and the grasp's estimated object width for the
        held object to count as the grasped one (m)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive ``grasp_buffer`` and ``amov3d``."""
        super().setup(**kwargs)
        self.buffer: GraspBuffer = self.require(kwargs, "grasp_buffer")
        self.amov3d: Amov3D = self.require(kwargs, "amov3d")

    def initialise(self) -> None:
        """Update beliefs and start opening."""
        assert self.world is not None
        outcome: GraspOutcome | None = self.read("grasp_outcome", None)
        pose: GraspPose | None = self.read("grasp_pose", None)
        object_id = -1 if pose is None else pose.object_id
        self._held = bool(outcome is not None and outcome.held)
        self._mismatch = bool(
            self._held
            and outcome is not None
            and pose is not None
            and abs(outcome.width_m - pose.width_m) > self.params.width_tolerance_m
        )
        if self._mismatch:
            self._held = False
        if pose is not None and not self._held:
            # The TCP lies at the grasp centre (up to the gripper model's tcp_depth_m, a few mm at most).
            self.buffer.forbid(pose.T_world_grasp[:3, 3], pose.T_world_grasp[:3, 0])
            c, a = pose.T_world_grasp[:3, 3], pose.T_world_grasp[:3, 2]
            on_the_way = outcome is not None and outcome.stopped_on_the_way
            failure = FailedGrasp(object_id, _xyz(c), _xyz(a), on_the_way=on_the_way)
            self.write("failed_grasps", [*self.read("failed_grasps", []), failure])
        if self._held:
            # The scene changed: a path that a protective stop found blocked may be free now.
            self.write("failed_grasps", after_removal(self.read("failed_grasps", [])))
            self.buffer.remove_object(object_id)
            self.amov3d.remove(object_id)
            self.write("objects", self.amov3d.objects.objects())
            if object_id == self.read("target_id", None):
                self.write("target_held", True)
        self.world.gripper.open()

    def update(self) -> Status:
        """Wait for the gripper."""
        assert self.world is not None
        if self.world.gripper.is_moving():
            return self.running("opening the gripper")
        if self._mismatch:
            return self.succeed("held width does not fit the grasped object: not counted")
        return self.succeed("object removed" if self._held else "failed attempt cleared")


LEAVES: tuple[type[Leaf], ...] = (
    GenerateGrasps,
    FuseGrasps,
    GraspCriteriaMet,
    SelectGrasp,
    FindApproachBlockers,
    ExecuteGrasp,
    ReleaseObject,
)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
