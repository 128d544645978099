"""Moving the camera along the V-NBV field on the hemisphere while it keeps looking at the target.

One call of :func:`next_view` is one control tick: evaluate ẋ at the camera position, move along it at a
speed that falls to zero with the field (so the integration settles on the stagnation point instead of
oscillating around it), re-project onto the sphere, never let the elevation sink below the truncation
elevation, and aim the camera at the target with :func:`visograsp_bt.core.transforms.look_at`.

Reachability is a callable ``is_reachable(T_world_camera) -> bool`` (the leaf builds one from
``arm.solve_ik`` with :func:`ik_reachability`). Where the field's step is unreachable the step is
rotated about the radial axis (up to :attr:`MotionParams.detour_angles_deg`, so it still makes progress
along the field) and shortened; the first reachable candidate is taken and the step says so
(``projected``). If none is reachable the camera stays: a constrained stagnation (``blocked``).

Two ways to execute a step on an arm (the executive picks one):

1. Position: ``arm.move_to_pose(camera_to_tcp(step.T_world_camera, arm.T_tcp_camera))`` every tick.
2. Velocity: ``arm.command_velocity(*tcp_twist(T_now, step.T_world_camera, arm.T_tcp_camera, dt_s))``,
   the TCP twist that carries the camera from its current pose to the step's pose in one tick.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from visograsp_bt.core.transforms import Mat4, Vec3, invert, look_at
from visograsp_bt.planning.velocity_field import VelocityField

_WORLD_UP = np.array([0.0, 0.0, 1.0])

MAX_VIEW_ANGULAR_SPEED_RADPS = 0.6
"""Default cap of the camera's rotation rate in :func:`tcp_twist` (rad/s), below the arm's 1 rad/s."""

ReachabilityFn = Callable[[Mat4], bool]
"""``is_reachable(T_world_camera) -> bool``."""


@dataclass(frozen=True)
class MotionParams:
    """Tuning of the field-following motion.

    Attributes:
        max_speed_mps: camera speed along the sphere when the field is strong (m/s).
        full_speed_at: normalised field magnitude ``||ẋ||/M`` from which the camera moves at full
            speed; below it the speed falls linearly to zero, which makes the integration settle.
        dt_s: control period (s); the runner ticks at 10 Hz.
        max_steps: bound on the steps of :func:`follow_field`.
        sphere_tolerance_m: a camera farther than this from the sphere first moves back onto it (m).
        detour_angles_deg: rotations of an unreachable step about the radial axis to try (both senses);
            every failed candidate costs one IK query.
        detour_scales: step-length factors to try for every detour angle.
        progress_window: ticks over which :class:`FieldFollower` checks for net progress.
        min_net_progress: net displacement / commanded path over that window below which the run
            is a constrained stagnation.
    """

    max_speed_mps: float = 0.15
    full_speed_at: float = 0.1
    dt_s: float = 0.1
    max_steps: int = 300
    sphere_tolerance_m: float = 0.005
    detour_angles_deg: tuple[float, ...] = (30.0, 60.0)
    detour_scales: tuple[float, ...] = (1.0, 0.5)
    progress_window: int = 10
    min_net_progress: float = 0.25


class StepOutcome(enum.Enum):
    """What one field step did."""

    MOVED = "moved"
    """Moved along the field (or back onto the sphere)."""
    PROJECTED = "projected"
    """The field's step was unreachable; moved along a reachable detour instead."""
    STAGNANT = "stagnant"
    """At a stagnation point (``||ẋ||/M`` below the threshold): the next-best view."""
    BLOCKED = "blocked"
    """No reachable step makes progress along the field: a constrained stagnation; the camera stays."""


@dataclass(frozen=True)
class ViewStep:
    """One tick of field following.

    Attributes:
        position_world: the camera position to go to (m).
        T_world_camera: the camera pose to go to (looking at the target).
        field_world: ẋ at the start of the step.
        normalized_speed: ``||ẋ||/M`` at the start of the step.
        outcome: what the step did.
        reason: one line for logs.
    """

    position_world: Vec3
    T_world_camera: Mat4
    field_world: Vec3
    normalized_speed: float
    outcome: StepOutcome
    reason: str

    @property
    def projected(self) -> bool:
        """The field's own step was unreachable and a detour was taken."""
        return self.outcome is StepOutcome.PROJECTED

    @property
    def done(self) -> bool:
        """No further motion: stagnation or blocked."""
        return self.outcome in (StepOutcome.STAGNANT, StepOutcome.BLOCKED)


def camera_pose(
    eye_world: ArrayLike, target_world: ArrayLike, T_world_camera_prev: Mat4 | None = None
) -> Mat4:
    """Camera pose at ``eye`` looking at the target.

    The image "up" is world up for a first pose and the previous pose's image up afterwards, so the
    roll stays continuous when the camera passes over the top of the sphere.
    """
    up = _WORLD_UP if T_world_camera_prev is None else -T_world_camera_prev[:3, 1]
    return look_at(eye_world, target_world, up)


def _rotate_about(v: NDArray[np.float64], axis: NDArray[np.float64], angle_rad: float) -> NDArray[np.float64]:
    return Rotation.from_rotvec(axis * angle_rad).apply(v)


def _clamp_elevation(field: VelocityField, x_new: Vec3, floor_rad: float) -> Vec3:
    sphere = field.sphere
    if sphere.elevation_rad(x_new) >= floor_rad:
        return x_new
    d = x_new - sphere.center_world
    return sphere.point(floor_rad, float(np.arctan2(d[1], d[0])))


def next_view(
    field: VelocityField,
    x_world: ArrayLike,
    *,
    is_reachable: ReachabilityFn | None = None,
    T_world_camera_now: Mat4 | None = None,
    params: MotionParams = MotionParams(),
) -> ViewStep:
    """One control tick along the V-NBV field.

    Args:
        field: the field to follow.
        x_world: current camera position (m).
        is_reachable: whether the arm can put the camera at a pose; None means everything is.
        T_world_camera_now: current camera pose, for a continuous image roll (optional).
        params: speeds and limits.

    Returns:
        The step: where to put the camera next and why.
    """
    x = np.asarray(x_world, dtype=float)
    sphere = field.sphere
    reachable = is_reachable if is_reachable is not None else (lambda _T: True)
    v = field.velocity(x)
    speed = float(np.linalg.norm(v) / field.num_points) if field.num_points else 0.0
    max_step_m = params.max_speed_mps * params.dt_s

    def pose(p: Vec3) -> Mat4:
        return camera_pose(p, field.target_world, T_world_camera_now)

    off_m = abs(float(np.linalg.norm(x - sphere.center_world)) - sphere.radius_m)
    if off_m > params.sphere_tolerance_m:
        on = sphere.project(x)
        p = x + (on - x) * min(1.0, max_step_m / off_m)
        if not reachable(pose(p)):
            return ViewStep(x, pose(x), v, speed, StepOutcome.BLOCKED, "the sphere is out of reach from here")
        return ViewStep(
            p, pose(p), v, speed, StepOutcome.MOVED, f"moving onto the sphere ({off_m:.3f} m off)"
        )
    if speed < field.params.stagnation_speed:
        return ViewStep(x, pose(x), v, speed, StepOutcome.STAGNANT, f"stagnation: |v|/M = {speed:.4f}")
    step = v / np.linalg.norm(v) * max_step_m * min(1.0, speed / params.full_speed_at)
    radial = (x - sphere.center_world) / np.linalg.norm(x - sphere.center_world)
    floor_rad = min(float(sphere.elevation_rad(x)), sphere.min_elevation_rad)

    def candidate(scale: float, angle_deg: float) -> Vec3:
        d = _rotate_about(step * scale, radial, np.radians(angle_deg))
        return _clamp_elevation(field, sphere.project(x + d), floor_rad)

    p = candidate(1.0, 0.0)
    if reachable(pose(p)):
        return ViewStep(p, pose(p), v, speed, StepOutcome.MOVED, f"following the field: |v|/M = {speed:.3f}")
    for progress, scale, angle in _detours(params):
        if speed * progress < field.params.stagnation_speed:
            break
        p = candidate(scale, angle)
        if reachable(pose(p)):
            return ViewStep(
                p,
                pose(p),
                v,
                speed,
                StepOutcome.PROJECTED,
                f"field step unreachable: detour of {angle:+.0f} deg at {scale:.2f} x length",
            )
    return ViewStep(
        x,
        pose(x),
        v,
        speed,
        StepOutcome.BLOCKED,
        "field points outside the reachable set: no reachable step makes progress along it",
    )


def _detours(params: MotionParams) -> list[tuple[float, float, float]]:
    """``(progress, length factor, angle_deg)`` of every detour, the most progress along the field first.

    A detour rotated by θ keeps ``cos θ`` of its length along the field, and its length is shortened by
    that factor too (a projected-gradient step), so steps along a reachability boundary shrink where the
    field points straight across it.
    """
    out = []
    for scale in params.detour_scales:
        for angle in (0.0, *params.detour_angles_deg):
            c = float(np.cos(np.radians(angle)))
            for sign in (1.0, -1.0) if angle else (1.0,):
                if scale != 1.0 or angle != 0.0:
                    out.append((scale * c * c, scale * c, sign * angle))
    return sorted(out, key=lambda t: (-t[0], abs(t[2]), -t[2]))


@dataclass(frozen=True)
class ViewPath:
    """A whole field-following run (pure integration, no arm).

    Attributes:
        positions_world: (S + 1, 3) camera positions, start first.
        steps: the steps taken.
        outcome: the last step's outcome (MOVED/PROJECTED means the step budget ran out).
        path_m: length of the polyline (m).
    """

    positions_world: NDArray[np.float64]
    steps: tuple[ViewStep, ...]
    outcome: StepOutcome
    path_m: float

    @property
    def reached_stagnation(self) -> bool:
        """Whether the run ended at a stagnation point."""
        return self.outcome is StepOutcome.STAGNANT


class FieldFollower:
    """Stateful field following for a control loop (a leaf calls :meth:`step` once per tick).

    On top of :func:`next_view` it records the measured camera positions it is given and the step
    lengths it commanded, and ends a run that makes no net progress: over the last
    ``params.progress_window`` ticks the camera moved less than ``params.min_net_progress`` of the
    commanded path (it slides back and forth along a reachability boundary, or the arm does not follow
    the commands). That is a constrained stagnation, reported as BLOCKED.

    ``field`` may be replaced between ticks (perception refines O'); the history is kept.
    """

    def __init__(
        self,
        field: VelocityField,
        *,
        is_reachable: ReachabilityFn | None = None,
        params: MotionParams = MotionParams(),
    ) -> None:
        self.field = field
        self.is_reachable = is_reachable
        self.params = params
        self.measured: list[Vec3] = []
        self.commanded_m: list[float] = []
        self.steps: list[ViewStep] = []

    @property
    def path_m(self) -> float:
        """Length of the measured camera path so far (m)."""
        if len(self.measured) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(np.asarray(self.measured), axis=0), axis=1).sum())

    def step(self, x_world: ArrayLike, T_world_camera_now: Mat4 | None = None) -> ViewStep:
        """The next view from the camera's measured position (and pose, for a continuous roll)."""
        x = np.asarray(x_world, dtype=float)
        self.measured.append(x)
        s = next_view(
            self.field,
            x,
            is_reachable=self.is_reachable,
            T_world_camera_now=T_world_camera_now,
            params=self.params,
        )
        if not s.done and self._stalled():
            s = ViewStep(
                x,
                camera_pose(x, self.field.target_world, T_world_camera_now),
                s.field_world,
                s.normalized_speed,
                StepOutcome.BLOCKED,
                f"no net progress over {self.params.progress_window} ticks (reach limit): constrained stop",
            )
        self.steps.append(s)
        if not s.done:
            self.commanded_m.append(float(np.linalg.norm(s.position_world - x)))
        return s

    def _stalled(self) -> bool:
        w = self.params.progress_window
        if len(self.commanded_m) < w:
            return False
        net = float(np.linalg.norm(self.measured[-1] - self.measured[-1 - w]))
        return net < self.params.min_net_progress * sum(self.commanded_m[-w:])


def follow_field(
    field: VelocityField,
    x_start_world: ArrayLike,
    *,
    is_reachable: ReachabilityFn | None = None,
    params: MotionParams = MotionParams(),
) -> ViewPath:
    """Integrate the field from a start until stagnation, blocking, or ``params.max_steps`` (no arm)."""
    follower = FieldFollower(field, is_reachable=is_reachable, params=params)
    x = np.asarray(x_start_world, dtype=float)
    positions = [x]
    T_now: Mat4 | None = None
    for _ in range(params.max_steps):
        s = follower.step(x, T_now)
        if s.done:
            break
        x, T_now = s.position_world, s.T_world_camera
        positions.append(x)
    P = np.asarray(positions)
    outcome = follower.steps[-1].outcome if follower.steps else StepOutcome.STAGNANT
    path_m = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
    return ViewPath(P, tuple(follower.steps), outcome, path_m)


def camera_to_tcp(T_world_camera: Mat4, T_tcp_camera: Mat4) -> Mat4:
    """``T_world_tcp`` that puts the wrist camera at ``T_world_camera`` (hand-eye ``T_tcp_camera``)."""
    return T_world_camera @ invert(T_tcp_camera)


def tcp_twist(
    T_world_camera_now: Mat4,
    T_world_camera_next: Mat4,
    T_tcp_camera: Mat4,
    dt_s: float,
    *,
    max_angular_speed_radps: float = MAX_VIEW_ANGULAR_SPEED_RADPS,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The TCP twist (world frame) that moves the camera from its pose now toward the next pose in ``dt_s``.

    The camera *position* reaches the next one exactly; the rotation is rate-limited to
    ``max_angular_speed_radps`` (a large re-aim, e.g. from the initial view's look-at point to the
    target, then takes a few ticks) and the TCP velocity is corrected for the camera's lever arm, so
    a slower rotation never drags the camera off its path: ``v_tcp = v_camera - w x (p_camera - p_tcp)``.

    Args:
        T_world_camera_now: camera pose now.
        T_world_camera_next: camera pose wanted after the step.
        T_tcp_camera: hand-eye calibration.
        dt_s: duration of the step (s).
        max_angular_speed_radps: cap of the rotation rate (rad/s).

    Returns:
        ``(v_world_mps, w_world_radps)`` of the TCP origin, for ``Arm.command_velocity``.
    """
    v_camera = (T_world_camera_next[:3, 3] - T_world_camera_now[:3, 3]) / dt_s
    w = Rotation.from_matrix(T_world_camera_next[:3, :3] @ T_world_camera_now[:3, :3].T).as_rotvec() / dt_s
    speed = float(np.linalg.norm(w))
    if speed > max_angular_speed_radps:
        w = w * (max_angular_speed_radps / speed)
    lever = T_world_camera_now[:3, 3] - camera_to_tcp(T_world_camera_now, T_tcp_camera)[:3, 3]
    return v_camera - np.cross(w, lever), w


def ik_reachability(
    solve_ik: Callable[[Mat4], NDArray[np.float64] | None],
    T_tcp_camera: Mat4,
    *,
    joint_positions: Callable[[], NDArray[np.float64]] | None = None,
    max_joint_jump_rad: float = 0.5,
) -> ReachabilityFn:
    """``is_reachable`` from an IK solver (e.g. ``arm.solve_ik``).

    Args:
        solve_ik: TCP pose -> joint positions, or None when unreachable.
        T_tcp_camera: hand-eye calibration.
        joint_positions: the arm's current joints (e.g. ``lambda: arm.joint_state().positions``); when
            given, a solution farther than ``max_joint_jump_rad`` from them in any joint counts as
            unreachable: a continuous motion cannot jump to another IK branch.
        max_joint_jump_rad: see ``joint_positions``.

    Returns:
        ``is_reachable(T_world_camera) -> bool``.
    """

    def is_reachable(T_world_camera: Mat4) -> bool:
        q = solve_ik(camera_to_tcp(T_world_camera, T_tcp_camera))
        if q is None:
            return False
        if joint_positions is None:
            return True
        return bool(np.max(np.abs(np.asarray(q) - joint_positions())) <= max_joint_jump_rad)

    return is_reachable
