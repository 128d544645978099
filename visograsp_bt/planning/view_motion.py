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
        detour_angles_deg: rotations of an unreachable step about the radial axis to try (both senses).
        detour_scales: step-length factors to try for every detour angle.
        oscillation_window: steps over which :class:`FieldFollower` detects sliding back and forth.
        oscillation_net_fraction: net/total displacement ratio below which that window oscillates.
    """

    max_speed_mps: float = 0.15
    full_speed_at: float = 0.1
    dt_s: float = 0.1
    max_steps: int = 300
    sphere_tolerance_m: float = 0.005
    detour_angles_deg: tuple[float, ...] = (15.0, 30.0, 45.0, 60.0, 75.0)
    detour_scales: tuple[float, ...] = (1.0, 0.5, 0.25)
    oscillation_window: int = 10
    oscillation_net_fraction: float = 0.2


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


def camera_pose(eye_world: ArrayLike, target_world: ArrayLike, T_world_camera_prev: Mat4 | None = None) -> Mat4:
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
        return ViewStep(p, pose(p), v, speed, StepOutcome.MOVED, f"moving onto the sphere ({off_m:.3f} m off)")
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
        x, pose(x), v, speed, StepOutcome.BLOCKED, "field points outside the reachable set: no reachable step makes progress along it"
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

    On top of :func:`next_view` it remembers the path, and it ends a run that only slides back and
    forth along a reachability boundary (every step of the last ``params.oscillation_window`` was a
    detour and their net displacement is under ``params.oscillation_net_fraction`` of their length):
    that is a constrained stagnation, reported as BLOCKED.
    """

    def __init__(
        self, field: VelocityField, *, is_reachable: ReachabilityFn | None = None, params: MotionParams = MotionParams()
    ) -> None:
        self.field = field
        self.is_reachable = is_reachable
        self.params = params
        self.positions: list[Vec3] = []
        self.steps: list[ViewStep] = []

    @property
    def path_m(self) -> float:
        """Length of the commanded camera path so far (m)."""
        if len(self.positions) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(np.asarray(self.positions), axis=0), axis=1).sum())

    def step(self, x_world: ArrayLike, T_world_camera_now: Mat4 | None = None) -> ViewStep:
        """The next view from the camera's current position (and pose, for a continuous roll)."""
        x = np.asarray(x_world, dtype=float)
        if not self.positions:
            self.positions.append(x)
        s = next_view(
            self.field, x, is_reachable=self.is_reachable, T_world_camera_now=T_world_camera_now, params=self.params
        )
        if s.projected and self._oscillating(s):
            s = ViewStep(
                x,
                camera_pose(x, self.field.target_world, T_world_camera_now),
                s.field_world, s.normalized_speed, StepOutcome.BLOCKED,
                "sliding back and forth along the reachable boundary: constrained stagnation",
            )
        self.steps.append(s)
        if not s.done:
            self.positions.append(s.position_world)
        return s

    def _oscillating(self, s: ViewStep) -> bool:
        w = self.params.oscillation_window
        recent = self.steps[-(w - 1) :]
        if len(recent) < w - 1 or not all(r.projected for r in recent):
            return False
        P = np.vstack([np.asarray(self.positions[-w:]), s.position_world[None]])
        length = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        return float(np.linalg.norm(P[-1] - P[0])) < self.params.oscillation_net_fraction * length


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
    T_now: Mat4 | None = None
    for _ in range(params.max_steps):
        s = follower.step(x, T_now)
        if s.done:
            break
        x, T_now = s.position_world, s.T_world_camera
    P = np.asarray(follower.positions) if follower.positions else x[None]
    outcome = follower.steps[-1].outcome if follower.steps else StepOutcome.STAGNANT
    return ViewPath(P, tuple(follower.steps), outcome, follower.path_m)


def camera_to_tcp(T_world_camera: Mat4, T_tcp_camera: Mat4) -> Mat4:
    """``T_world_tcp`` that puts the wrist camera at ``T_world_camera`` (hand-eye ``T_tcp_camera``)."""
    return T_world_camera @ invert(T_tcp_camera)


def tcp_twist(
    T_world_camera_now: Mat4, T_world_camera_next: Mat4, T_tcp_camera: Mat4, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The constant TCP twist (world frame) that carries the camera from its pose now to the next pose in ``dt_s``.

    Args:
        T_world_camera_now: camera pose now.
        T_world_camera_next: camera pose after the step.
        T_tcp_camera: hand-eye calibration.
        dt_s: duration of the step (s).

    Returns:
        ``(v_world_mps, w_world_radps)`` of the TCP origin, for ``Arm.command_velocity``.
    """
    T_now = camera_to_tcp(T_world_camera_now, T_tcp_camera)
    T_next = camera_to_tcp(T_world_camera_next, T_tcp_camera)
    v = (T_next[:3, 3] - T_now[:3, 3]) / dt_s
    w = Rotation.from_matrix(T_next[:3, :3] @ T_now[:3, :3].T).as_rotvec() / dt_s
    return v, w


def ik_reachability(solve_ik: Callable[[Mat4], object | None], T_tcp_camera: Mat4) -> ReachabilityFn:
    """``is_reachable`` from an IK solver: a camera pose is reachable if its TCP pose has an IK solution."""

    def is_reachable(T_world_camera: Mat4) -> bool:
        return solve_ik(camera_to_tcp(T_world_camera, T_tcp_camera)) is not None

    return is_reachable

