"""Leaves of Breyer et al.'s closed-loop next-best-view baseline (IROS 2022; the paper's §V comparison).

Every tick the wrist frame is integrated into a TSDF around the target; a few times per second the
information gain of the candidate views on a half sphere around the target box is computed by ray
casting and the camera moves toward the best one; the grasp generator runs on every frame and only
grasps touching the target box are kept; the search stops when the best grasp has been stable with
high quality for several updates, when the gain is exhausted, or after a maximum number of views.

PRIVILEGED INPUT OF THIS BASELINE ONLY: as in the paper's comparison (where they were annotated by
hand), the method is given the axis-aligned boxes of the target and the objects near it. In
simulation they come from the referee's ground truth through the ``privileged_target_boxes`` service
(label -> :class:`OrientedBox`), which only :class:`TargetFromPrivilegedBox` reads. No other strategy
receives it.

Services (``setup`` kwargs): ``world`` (arm, camera), ``privileged_target_boxes``, ``grasp_buffer``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from drivers.protocols import MotionError
from visograsp_bt.core.transforms import Mat4, make_transform, rotation_angle_rad
from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame, SceneObject
from visograsp_bt.core.view_change import NEW_VIEW_DEG, NEW_VIEW_M, NewViewRule, ViewCounter
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.grasping.generator import GraspGenerator
from visograsp_bt.planning.information_gain import (
    CandidateParams,
    GainParams,
    best_view,
    candidate_views,
    information_gain,
)
from visograsp_bt.planning.tsdf import TsdfParams, TsdfVolume, volume_around_box
from visograsp_bt.planning.view_motion import MotionParams, ik_reachability, tcp_twist

PRIVILEGED_TARGET_ID = 0
"""Object id of the target in the one-object list this baseline writes (its only known object)."""

AxisBox = tuple[NDArray[np.float64], NDArray[np.float64]]
"""An axis-aligned box as (lower corner, upper corner) in the world frame (m)."""


def axis_aligned(box: OrientedBox) -> AxisBox:
    """The axis-aligned box enclosing an oriented one."""
    corners = box.corners()
    return corners.min(axis=0), corners.max(axis=0)


def _camera_pose_now(world: Any) -> Mat4:
    return world.arm.tcp_pose() @ world.arm.T_tcp_camera


class TargetFromPrivilegedBox(Leaf):
    """Look up the target's box in the privileged input (see the module docstring) and make the target
    the only known object. SUCCESS; FAILURE (TARGET_NOT_FOUND) when no box has the target's label.

    Writes ``target_box`` (axis-aligned, as the original used), a one-object list ``objects`` (for the
    attribution of grasps) and ``target_id`` = ``current_target_id`` = that object's id. The boxes of
    the neighbours are part of the input but unused: the TSDF itself holds what occludes the target.
    Usage in YAML: ``- TargetFromPrivilegedBox: {name: TargetBox}``
    """

    READS = {"target_label": Port(str, "the prompt: label of the object to fetch")}
    WRITES = {
        "target_box": Port(tuple, "(lower (3,), upper (3,)) axis-aligned box of the target (m)"),
        "objects": Port(list, "one SceneObject: the target with its privileged box"),
        "target_id": Port(object, "id of the target object"),
        "current_target_id": Port(object, "id of the object to grasp (always the target)"),
    }

    def setup(self, **kwargs: Any) -> None:
        """Receive ``privileged_target_boxes`` (label -> OrientedBox)."""
        super().setup(**kwargs)
        self.boxes: Mapping[str, OrientedBox] = self.require(kwargs, "privileged_target_boxes")

    def update(self) -> Status:
        """Write the target's box and object."""
        label = self.read("target_label")
        box = self.boxes.get(label)
        if box is None:
            return self.fail(ErrorCode.TARGET_NOT_FOUND, f"no privileged box for the target '{label}'")
        lower, upper = axis_aligned(box)
        aabb = OrientedBox(center_world=0.5 * (lower + upper), R_world_box=np.eye(3), extent_m=upper - lower)
        target = SceneObject(PRIVILEGED_TARGET_ID, label, "", "", "", aabb, np.zeros((0, 3)))
        self.write("target_box", (lower, upper))
        self.write("objects", [target])
        self.write("target_id", PRIVILEGED_TARGET_ID)
        self.write("current_target_id", PRIVILEGED_TARGET_ID)
        return self.succeed("target box known")


class GenerateGraspsInBox(Leaf):
    """Run the grasp generator on the latest frame, keeping only grasps whose contact lies in the target
    box (grown by the generator's ROI margin) and whose other finger does too (grown by
    ``far_margin_m``: a grasp closing on the target and a neighbour is not a grasp of the target). SUCCESS.

    The original ran VGN on the TSDF of the target's region and kept the grasps in the box; here the
    frame's cloud is sampled only inside the box, so the generator's contact budget is spent on the
    target rather than on the whole scene.
    Usage in YAML: ``- GenerateGraspsInBox: {name: GenerateTargetGrasps}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame"),
        "target_box": Port(tuple, "(lower, upper) axis-aligned box of the target (m)"),
    }
    WRITES = {"frame_grasps": Port(GraspSet, "this frame's grasps on the target (world frame)")}

    @dataclass(frozen=True)
    class Params:
        """Parameters of GenerateGraspsInBox."""

        far_margin_m: float = 0.02
        """Growth of the box for the second finger (its hidden side is inferred a little wide) (m)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_generator``."""
        super().setup(**kwargs)
        self.generator: GraspGenerator = self.require(kwargs, "grasp_generator")

    def update(self) -> Status:
        """Generate inside the box."""
        lower, upper = self.read("target_box")
        roi = OrientedBox(center_world=0.5 * (lower + upper), R_world_box=np.eye(3), extent_m=upper - lower)
        grasps = self.generator.generate(self.read("frame"), roi=roi)
        far = grasps.contacts + grasps.widths[:, None] * grasps.baseline_mu
        m = self.params.far_margin_m
        grasps = grasps.take(np.all((far >= lower - m) & (far <= upper + m), axis=1))
        self.write("frame_grasps", grasps)
        return self.succeed("grasps on the target generated" if len(grasps) else "no grasp on the target")


class IntegrateTsdf(Leaf):
    """Integrate the latest frame into the TSDF around the target box (every tick). SUCCESS.

    A fresh volume is built when ``tsdf`` is None (reset it at the start of a cycle with
    ``SetBlackboard``) or when the target box moved. ``tsdf_views`` counts the integrated frames taken
    from new camera poses (the original's ``len(self.views)`` for its maximum-views rule).
    Usage in YAML: ``- IntegrateTsdf: {name: IntegrateTsdf, voxel_size_m: 0.0075}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame"),
        "target_box": Port(tuple, "(lower, upper) axis-aligned box of the target (m)"),
        "tsdf": Port(object, "the TSDF (TsdfVolume) or None to start afresh"),
    }
    WRITES = {
        "tsdf": Port(object, "the TSDF (TsdfVolume) around the target box"),
        "tsdf_views": Port(int, "frames from distinct camera poses integrated into this TSDF"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of IntegrateTsdf."""

        voxel_size_m: float = TsdfParams.voxel_size_m
        """Voxel edge (m; original 0.3 m / 40)."""
        trunc_voxels: float = TsdfParams.trunc_voxels
        """Truncation distance in voxels (original 4)."""
        margin_xy_m: float = 0.15
        """Sideways margin of the volume around the target box, where occluders stand (m)."""
        margin_below_m: float = 0.03
        """Margin below the box (a little of the table) (m)."""
        margin_above_m: float = 0.10
        """Margin above the box (m)."""
        new_view_m: float = NEW_VIEW_M
        """A frame counts as a new view when the camera moved this far since the last counted one (m)..."""
        new_view_deg: float = NEW_VIEW_DEG
        """... or turned this much (deg)."""

    def setup(self, **kwargs: Any) -> None:
        """Reset the view bookkeeping."""
        super().setup(**kwargs)
        self._views = ViewCounter(NewViewRule(self.params.new_view_m, self.params.new_view_deg))

    def update(self) -> Status:
        """Integrate."""
        frame: RGBDFrame = self.read("frame")
        lower, upper = self.read("target_box")
        volume: TsdfVolume | None = self.read("tsdf", None)
        if volume is None or not np.allclose(volume.origin_world, lower - self._margins_low(), atol=1e-6):
            params = TsdfParams(voxel_size_m=self.params.voxel_size_m, trunc_voxels=self.params.trunc_voxels)
            volume = volume_around_box(
                lower,
                upper,
                margin_xy_m=self.params.margin_xy_m,
                margin_below_m=self.params.margin_below_m,
                margin_above_m=self.params.margin_above_m,
                params=params,
            )
            self._views.reset()
        volume.integrate(frame)
        self._views.accept(frame.T_world_camera)
        self.write("tsdf", volume)
        self.write("tsdf_views", self._views.count)
        return self.succeed("frame integrated")

    def _margins_low(self) -> NDArray[np.float64]:
        p = self.params
        return np.array([p.margin_xy_m, p.margin_xy_m, p.margin_below_m])


class SelectNextBestView(Leaf):
    """Information gain of the reachable half-sphere views, by ray casting into the target box; the
    view of maximal utility becomes ``nbv_pose``. SUCCESS (also when the gain is exhausted: then
    ``ig_exhausted`` is true and ``nbv_pose`` None). Re-plan a few times per second with ``RateLimit``.

    Candidates (two rings x eight azimuths, radius = half the box height + ``standoff_m``) are built
    and checked by IK once per target box. The gain counts as exhausted when no candidate is
    reachable, or when the best gain is below ``min_gain`` voxels after at least ``min_views`` views.
    Usage in YAML: ``- SelectNextBestView: {name: SelectNbv, min_gain: 10}``
    """

    READS = {
        "tsdf": Port(object, "the TSDF (TsdfVolume) around the target box"),
        "target_box": Port(tuple, "(lower, upper) axis-aligned box of the target (m)"),
        "tsdf_views": Port(int, "frames from distinct camera poses integrated into the TSDF"),
    }
    WRITES = {
        "nbv_pose": Port("Mat4", "T_world_camera of the next-best view, or None when exhausted"),
        "nbv_gain": Port(int, "information gain of that view (voxels)"),
        "ig_exhausted": Port(bool, "no reachable view gains enough any more"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of SelectNextBestView."""

        standoff_m: float = CandidateParams.standoff_m
        """Half-sphere radius beyond half the box height (m; original 0.3)."""
        polar_angles_deg: tuple[float, ...] = CandidateParams.polar_angles_deg
        """Angles of the view rings from world up (deg; original 15, 30)."""
        num_azimuths: int = CandidateParams.num_azimuths
        """Views per ring (original 8)."""
        downsample: int = GainParams.downsample
        """One ray per downsample x downsample pixels."""
        min_gain: int = 10
        """Best gain (voxels) below which the gain is exhausted (original ``min_gain``: 10)."""
        min_views: int = 10
        """Views integrated before the gain may count as exhausted (original: the stability window T)."""

    def setup(self, **kwargs: Any) -> None:
        """Build the IK reachability test on the world's arm."""
        super().setup(**kwargs)
        assert self.world is not None
        arm = self.world.arm
        self._reachable = ik_reachability(arm.solve_ik, arm.T_tcp_camera)
        self._candidates: tuple[tuple[float, ...], list[Mat4]] | None = None

    def _views_for(self, lower: NDArray[np.float64], upper: NDArray[np.float64]) -> list[Mat4]:
        key = tuple(np.round(np.concatenate([lower, upper]), 4))
        if self._candidates is None or self._candidates[0] != key:
            params = CandidateParams(
                polar_angles_deg=self.params.polar_angles_deg,
                num_azimuths=self.params.num_azimuths,
                standoff_m=self.params.standoff_m,
            )
            self._candidates = (
                key,
                candidate_views(lower, upper, is_reachable=self._reachable, params=params),
            )
        return self._candidates[1]

    def update(self) -> Status:
        """Plan."""
        assert self.world is not None
        lower, upper = self.read("target_box")
        views = self._views_for(lower, upper)
        gains = information_gain(
            self.read("tsdf"),
            views,
            self.world.camera.intrinsics,
            lower,
            upper,
            params=GainParams(downsample=self.params.downsample),
        )
        best = best_view(gains)
        gain = 0 if best is None else int(gains[best])
        late = int(self.read("tsdf_views", 0)) >= self.params.min_views
        exhausted = best is None or (gain < self.params.min_gain and late)
        self.write("nbv_pose", None if exhausted or best is None else views[best])
        self.write("nbv_gain", gain)
        self.write("ig_exhausted", exhausted)
        if not views:
            return self.succeed("no reachable candidate view: gain exhausted")
        return self.succeed("gain exhausted" if exhausted else "next-best view planned")


class MoveToViewPose(Leaf):
    """Move the camera straight toward ``nbv_pose`` (re-read every tick: the plan may change on the
    way). RUNNING while moving; SUCCESS when there, when it stalls short of it (reach limit) or when
    there is no view (``nbv_pose`` None); FAILURE (MOTION_FAILED) on a protective stop. Stops the arm
    when pre-empted.

    Usage in YAML: ``- MoveToViewPose: {name: MoveToNbv, max_speed_mps: 0.15}``
    """

    MOVES_ARM = True
    READS = {"nbv_pose": Port("Mat4", "T_world_camera to move to, or None")}

    @dataclass(frozen=True)
    class Params:
        """Parameters of MoveToViewPose."""

        max_speed_mps: float = MotionParams.max_speed_mps
        """Camera speed toward the view (m/s)."""
        period_s: float = 0.1
        """Control period: one velocity command per tick of this length (s)."""
        position_tolerance_m: float = 0.01
        """The view counts as reached within this distance (m)..."""
        angle_tolerance_deg: float = 5.0
        """... and this rotation (deg)."""
        stall_ticks: int = 10
        """Ticks without ``stall_progress_m`` of progress toward the position after which the move gives
        up (reach limit); once at the position, only the rotation continues."""
        stall_progress_m: float = 0.002
        """Progress expected within ``stall_ticks`` (m)."""

    def initialise(self) -> None:
        """Start with fresh progress bookkeeping."""
        self._distances: list[float] = []
        self._target: Mat4 | None = None

    def update(self) -> Status:
        """One velocity step toward the view."""
        assert self.world is not None
        arm = self.world.arm
        target: Mat4 | None = self.read("nbv_pose", None)
        if target is None:
            arm.stop()
            return self.succeed("no view to move to")
        if arm.motion_state().error is MotionError.COLLISION:
            return self.fail(ErrorCode.MOTION_FAILED, f"protective stop: {arm.motion_state().message}")
        if self._target is None or not np.array_equal(target, self._target):
            self._target, self._distances = target, []  # a re-plan: progress counts toward the new view
        T_now = _camera_pose_now(self.world)
        offset = target[:3, 3] - T_now[:3, 3]
        distance = float(np.linalg.norm(offset))
        angle_deg = float(np.degrees(rotation_angle_rad(T_now[:3, :3], target[:3, :3])))
        if distance <= self.params.position_tolerance_m and angle_deg <= self.params.angle_tolerance_deg:
            arm.stop()
            return self.succeed("at the next-best view")
        if distance > self.params.position_tolerance_m:
            self._distances.append(distance)
        window = self._distances[-self.params.stall_ticks - 1 :]
        stalled = (
            len(window) > self.params.stall_ticks and window[0] - window[-1] < self.params.stall_progress_m
        )
        if stalled and distance > self.params.position_tolerance_m:
            arm.stop()
            return self.succeed("stalled short of the next-best view")
        step = min(distance, self.params.max_speed_mps * self.params.period_s)
        p_next = T_now[:3, 3] + (offset / distance * step if distance > 0.0 else 0.0)
        v, w = tcp_twist(
            T_now, make_transform(target[:3, :3], p_next), arm.T_tcp_camera, self.params.period_s
        )
        arm.command_velocity(v, w)
        return self.running("moving to the next-best view")


class NbvSearchDone(Leaf):
    """Breyer's stop rule: SUCCESS when the target's best grasp is stable with high quality, when the
    gain is exhausted, or after ``max_views`` views; else FAILURE (NO_GRASP: keep looking).

    Stable (original ``best_grasp_prediction_is_stable``: the quality at the best grasp's voxel was
    non-zero in each of the last T updates, with a mean above 0.9): in each of the last
    ``stable_updates`` new frames some grasp on the target lay within ``stable_radius_m`` of the
    current best grasp's centre, and the mean of their best qualities exceeds ``min_quality``. The
    history restarts with every new TSDF.
    Usage in YAML: ``- NbvSearchDone: {name: StopRule, max_views: 80}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame (an update = a new frame)"),
        "current_target_id": Port(object, "id of the target object"),
        "tsdf": Port(object, "the TSDF (a new one restarts the history)"),
        "tsdf_views": Port(int, "frames from distinct camera poses integrated into the TSDF"),
        "ig_exhausted": Port(bool, "no reachable view gains enough any more"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of NbvSearchDone."""

        stable_updates: int = 10
        """Updates the best grasp's location must have had grasps in (original T = 10)."""
        min_quality: float = 0.5
        """Their mean quality must exceed this (our generator's q_max; the original used 0.9 of VGN)."""
        stable_radius_m: float = 0.02
        """A grasp this close to the best grasp's centre counts for its location (m; original: one voxel)."""
        max_views: int = 80
        """Views after which the search stops (original ``max_views``)."""

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``grasp_buffer``."""
        super().setup(**kwargs)
        self.buffer: GraspBuffer = self.require(kwargs, "grasp_buffer")
        self._history: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        self._volume: object = None
        self._last_seq = -1

    def _record(self) -> None:
        """Append the target's grasps (centres, qualities) of a new frame to the history."""
        frame: RGBDFrame = self.read("frame")
        volume = self.read("tsdf", None)
        if volume is not self._volume:
            self._volume, self._history = volume, []
        if frame.seq == self._last_seq:
            return
        self._last_seq = frame.seq
        grasps = self.buffer.grasps().take(self.buffer.ranked_indices(self.read("current_target_id", None)))
        self._history = [*self._history, (grasps.centers, grasps.quality)][-self.params.stable_updates :]

    def _stable(self) -> bool:
        best = self.buffer.best_grasp(self.read("current_target_id", None))
        if best is None or len(self._history) < self.params.stable_updates:
            return False
        center = best.grasp.centers[0]
        qualities = []
        for centers, quality in self._history:
            near = np.linalg.norm(centers - center, axis=1) <= self.params.stable_radius_m
            if not near.any():
                return False
            qualities.append(float(quality[near].max()))
        return float(np.mean(qualities)) > self.params.min_quality

    def update(self) -> Status:
        """Check the rule."""
        self._record()
        if self._stable():
            return self.succeed("best grasp stable")
        if self.read("ig_exhausted", False):
            return self.succeed("information gain exhausted")
        if int(self.read("tsdf_views", 0)) >= self.params.max_views:
            return self.succeed("maximum number of views")
        return self.fail(ErrorCode.NO_GRASP, "keep looking")


LEAVES: tuple[type[Leaf], ...] = (
    TargetFromPrivilegedBox,
    GenerateGraspsInBox,
    IntegrateTsdf,
    SelectNextBestView,
    MoveToViewPose,
    NbvSearchDone,
)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
