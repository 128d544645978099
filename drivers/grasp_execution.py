"""A non-blocking grasp primitive on the driver protocols: open, pre-grasp, approach, close, lift.

It works with any :class:`drivers.protocols.Arm` and :class:`drivers.protocols.Gripper`, real or
simulated, and reports only what a real robot knows: the gripper's object-detection status, its width
and the arm's motion errors. Call :meth:`GraspExecution.update` once per tick; the caller advances time.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from drivers.protocols import Arm, Gripper, MotionError, MotionState, World
from visograsp_bt.core.transforms import Mat4, make_transform

T_FLIP = make_transform(np.diag([-1.0, -1.0, 1.0]))
"""Rotation by 180 deg about the approach axis: the same parallel-jaw grasp with the fingers swapped."""


class GraspPhase(enum.Enum):
    """Where a grasp execution stands."""

    IDLE = "idle"
    HOVER = "hover"
    """Opening the gripper and moving (joint space) to the hover pose straight above the pre-grasp."""
    PRE_GRASP = "pre-grasp"
    """Descending straight from the hover pose to the pre-grasp pose (joint space and opening the
    gripper at once when no hover pose is used)."""
    APPROACH = "approach"
    """Straight-line motion along the approach axis to the grasp pose."""
    CLOSING = "closing"
    LIFTING = "lifting"
    DONE = "done"
    """Finished; see :attr:`GraspExecution.outcome` for whether an object is held."""
    FAILED = "failed"
    """A motion failed or was refused; :attr:`GraspExecution.outcome` says why."""


@dataclass(frozen=True)
class GraspExecutionParams:
    """Tuning of the grasp primitive.

    Attributes:
        open_margin_m: the gripper opens this much wider than the grasp width (m).
        pregrasp_backoff_m: the pre-grasp pose lies this far back along the approach axis (m).
        hover_z_m: world height of the hover pose straight above the pre-grasp: the joint-space move
            ends there, above the clutter, and a straight descent reaches the pre-grasp, so the joint
            path does not sweep the gripper through neighbouring objects (m). Pre-grasps at least this
            high, or hover poses without an IK solution, are reached directly.
        lift_height_m: height of the final lift, straight up in the world (m).
        grip_force_n: force limit of the close (N).
        allow_flip: the jaws are symmetric, so the grasp may also be executed rotated by 180 deg about
            the approach axis; the variant whose pre-grasp joints lie closer to the current ones is used.

    """

    open_margin_m: float = 0.02
    pregrasp_backoff_m: float = 0.10
    hover_z_m: float = 0.30
    lift_height_m: float = 0.15
    grip_force_n: float = 60.0
    allow_flip: bool = True


@dataclass(frozen=True)
class GraspOutcome:
    """What the robot knows after a grasp attempt.

    Attributes:
        held: the gripper reports an object between its fingers at the end.
        width_m: the gripper opening at the end (m).
        error: the motion error that ended the attempt (``MotionError.NONE`` when it ran through).
        message: human-readable detail.
        phase: the phase the attempt ended in (IDLE: it never began, e.g. an unreachable pose).

    """

    held: bool
    width_m: float
    error: MotionError = MotionError.NONE
    message: str = ""
    phase: GraspPhase = GraspPhase.IDLE

    @property
    def stopped_on_the_way(self) -> bool:
        """A protective stop before the fingers reached the grasp (hover or pre-grasp move).

        The arm's path was blocked there, not the grasp.
        """
        on_the_way = self.phase in (GraspPhase.HOVER, GraspPhase.PRE_GRASP)
        return self.error is MotionError.COLLISION and on_the_way


class GraspExecution:
    """The grasp primitive as a small state machine driven by :meth:`update`."""

    def __init__(self, arm: Arm, gripper: Gripper, params: GraspExecutionParams) -> None:
        self._arm, self._gripper, self._params = arm, gripper, params
        self._phase = GraspPhase.IDLE
        self._outcome: GraspOutcome | None = None
        self._T_world_grasp = np.eye(4)
        self._T_world_pregrasp = np.eye(4)

    @property
    def phase(self) -> GraspPhase:
        """The current phase."""
        return self._phase

    @property
    def outcome(self) -> GraspOutcome | None:
        """The result once the phase is DONE or FAILED, else None."""
        return self._outcome

    def start(self, T_world_grasp: Mat4, width_m: float) -> GraspPhase:
        """Begin a grasp; fails at once with ``UNREACHABLE`` when the (pre-)grasp pose has no IK solution.

        Args:
            T_world_grasp: the TCP pose at the grasp (x = closing direction, z = approach).
            width_m: expected object width along x (m); the gripper opens to it plus ``open_margin_m``.

        Returns:
            The phase after starting (PRE_GRASP or FAILED).

        """
        self._outcome = None
        T_grasp = np.asarray(T_world_grasp, dtype=float)
        variants = (T_grasp, T_grasp @ T_FLIP) if self._params.allow_flip else (T_grasp,)
        q_now = self._arm.joint_state().positions
        best: tuple[float, Mat4, Mat4, Mat4 | None] | None = None
        for T in variants:
            T_pre = T @ make_transform(t=[0.0, 0.0, -self._params.pregrasp_backoff_m])
            q_pre = self._arm.solve_ik(T_pre)
            if q_pre is None or self._arm.solve_ik(T) is None:
                continue
            T_hover: Mat4 | None = None
            if T_pre[2, 3] < self._params.hover_z_m:
                T_hover = T_pre.copy()
                T_hover[2, 3] = self._params.hover_z_m
                q_hover = self._arm.solve_ik(T_hover)
                T_hover, q_pre = (None, q_pre) if q_hover is None else (T_hover, q_hover)
            cost = float(np.max(np.abs(q_pre - q_now)))
            if best is None or cost < best[0]:
                best = (cost, T, T_pre, T_hover)
        if best is None:
            p = np.round(T_grasp[:3, 3], 3).tolist()
            message = f"grasp or pre-grasp pose at {p} is unreachable"
            return self._finish(MotionError.UNREACHABLE, message, GraspPhase.IDLE)
        _, self._T_world_grasp, self._T_world_pregrasp, T_world_hover = best
        self._gripper.open(min(width_m + self._params.open_margin_m, self._gripper.max_width_m))
        if T_world_hover is not None:
            return self._begin(GraspPhase.HOVER, self._arm.move_to_pose(T_world_hover))
        return self._begin(GraspPhase.PRE_GRASP, self._arm.move_to_pose(self._T_world_pregrasp))

    def update(self) -> GraspPhase:
        """Advance the state machine by one tick (non-blocking) and return the phase."""
        if self._phase in (GraspPhase.IDLE, GraspPhase.DONE, GraspPhase.FAILED):
            return self._phase
        if self._phase is GraspPhase.CLOSING:
            if not self._gripper.is_moving():
                T_world_lift = self._arm.tcp_pose()
                T_world_lift[2, 3] += self._params.lift_height_m
                return self._begin(GraspPhase.LIFTING, self._arm.move_to_pose(T_world_lift, linear=True))
            return self._phase
        state = self._arm.motion_state()
        if state.error is not MotionError.NONE:
            return self._finish(state.error, f"{self._phase.value}: {state.message}", self._phase)
        opening = self._phase in (GraspPhase.HOVER, GraspPhase.PRE_GRASP) and self._gripper.is_moving()
        if state.active or opening:
            return self._phase
        if self._phase is GraspPhase.HOVER:
            return self._begin(
                GraspPhase.PRE_GRASP, self._arm.move_to_pose(self._T_world_pregrasp, linear=True)
            )
        if self._phase is GraspPhase.PRE_GRASP:
            return self._begin(GraspPhase.APPROACH, self._arm.move_to_pose(self._T_world_grasp, linear=True))
        if self._phase is GraspPhase.APPROACH:
            self._gripper.close(self._params.grip_force_n)
            self._phase = GraspPhase.CLOSING
            return self._phase
        return self._finish(
            MotionError.NONE, "lifted" if self._gripper.object_held() else "lifted, nothing held"
        )

    def abandon(self, message: str) -> GraspPhase:
        """Stop the arm and end the attempt with ``MotionError.STOPPED`` (e.g. a phase's watchdog fired).

        Args:
            message: why the attempt was abandoned.

        Returns:
            FAILED (or the phase it already ended in).

        """
        if self._phase in (GraspPhase.IDLE, GraspPhase.DONE, GraspPhase.FAILED):
            return self._phase
        self._arm.stop()
        return self._finish(MotionError.STOPPED, f"{self._phase.value}: {message}", self._phase)

    def _begin(self, phase: GraspPhase, state: MotionState) -> GraspPhase:
        if state.error is not MotionError.NONE:
            return self._finish(state.error, f"{phase.value}: {state.message}", phase)
        self._phase = phase
        return phase

    def _finish(self, error: MotionError, message: str, phase: GraspPhase | None = None) -> GraspPhase:
        held = self._gripper.object_held()
        ended_in = self._phase if phase is None else phase
        self._outcome = GraspOutcome(
            held=held, width_m=self._gripper.width_m(), error=error, message=message, phase=ended_in
        )
        self._phase = GraspPhase.DONE if error is MotionError.NONE else GraspPhase.FAILED
        return self._phase


def execute_blocking(
    world: World,
    T_world_grasp: Mat4,
    width_m: float,
    *,
    params: GraspExecutionParams,
    tick_s: float = 0.1,
    timeout_s: float = 60.0,
) -> GraspOutcome:
    """Run a whole grasp, stepping the world between ticks (tests, evaluation scripts).

    Args:
        world: the world whose arm and gripper execute the grasp.
        T_world_grasp: TCP pose at the grasp.
        width_m: expected object width (m).
        params: primitive tuning.
        tick_s: world time between updates (s).
        timeout_s: world time after which the attempt is abandoned with ``MotionError.STOPPED`` (s).

    Returns:
        The outcome.

    """
    execution = GraspExecution(world.arm, world.gripper, params)
    execution.start(T_world_grasp, width_m)
    deadline = world.now_s() + timeout_s
    while execution.update() not in (GraspPhase.DONE, GraspPhase.FAILED):
        if world.now_s() >= deadline:
            world.arm.stop()
            return GraspOutcome(
                False, world.gripper.width_m(), MotionError.STOPPED, f"timed out after {timeout_s} s"
            )
        world.step(tick_s)
    assert execution.outcome is not None
    return execution.outcome
