"""``SimArm``: the UR10e-like arm in PyBullet behind the :class:`drivers.protocols.Arm` protocol.

Motions are non-blocking. :class:`drivers.pybullet.world.SimWorld` calls :meth:`SimArm.before_substep`
and :meth:`SimArm.after_substep` around every physics step; the arm follows jerk-limited set-points
(ruckig, start-to-target only) or a Cartesian twist with joint position control, and raises a
protective stop (``MotionError.COLLISION``) when a robot link presses on anything harder than
``SimArmConfig.protective_stop_force_n``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from drivers.protocols import DeviceFault, MotionError, MotionState
from drivers.pybullet.assets.ur10e_2f85 import (
    ARM_MAX_EFFORT_NM,
    ARM_MAX_VELOCITY_RADPS,
    CAMERA_OFFSET_IN_TCP_M,
)
from drivers.pybullet.ik import IK_SEEDS_RAD, IkConfig, IkSolver
from drivers.pybullet.kinematics import JOINT_LOWER_RAD, JOINT_UPPER_RAD, forward_kinematics
from drivers.pybullet.trajectory import (
    JointLimits,
    JointTrajectory,
    PathTrajectory,
    StopTrajectory,
    TrajectoryError,
)
from drivers.pybullet.twist import TwistLimits, joint_velocity_for_twist
from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import JointState

HOME_JOINTS_RAD = IK_SEEDS_RAD[0]
"""The paper's initial view: camera at 45 deg elevation, 0.4 m from the table centre, robot's side."""

MIN_LINE_LENGTH_M = 1e-6
"""Lines shorter than this are timed as if this long (avoids dividing by zero)."""

T_TCP_CAMERA = make_transform(t=CAMERA_OFFSET_IN_TCP_M)
"""Hand-eye transform of the wrist camera: optical axes parallel to the TCP axes, offset beside the palm."""


@dataclass(frozen=True)
class SimArmConfig:
    """Motion limits, tolerances and safety settings of the simulated arm.

    Attributes:
        velocity_scale: fraction of the UR10e joint speed limits used by point-to-point moves.
        max_acceleration_radps2: joint acceleration limit (rad/s^2).
        max_jerk_radps3: joint jerk limit (rad/s^3).
        reach_tolerance_rad: a move has reached its target when every joint is this close (rad).
        settle_timeout_s: time after the trajectory's end allowed for the joints to settle (s).
        ik: inverse kinematics and straight-line sampling settings.
        linear_speed_mps: TCP speed of ``linear=True`` moves (m/s).
        linear_acceleration_mps2: TCP acceleration of linear moves (m/s^2).
        linear_jerk_mps3: TCP jerk of linear moves (m/s^3).
        workspace_min_world: lower corner of the box the TCP must stay in (m).
        workspace_max_world: upper corner of that box (m).
        twist: limits of Cartesian velocity commands.
        protective_stop_force_n: normal force on any robot link (except exempt finger pads) that stops
            the motion with ``MotionError.COLLISION`` (N), as a real UR's protective stop does.
        recovery_force_n: the protective-stop force during the first ``recovery_grace_s`` of the motion
            that follows a protective stop, so the arm can back away from what it is pressing on (a
            UR likewise lets the operator move out of a protective stop) (N).
        recovery_grace_s: duration of that recovery allowance (s).
        position_gain: PyBullet position-control gain of the joint motors.
        velocity_gain: PyBullet velocity-control gain of the joint motors.

    """

    velocity_scale: float = 0.5
    max_acceleration_radps2: float = 3.0
    max_jerk_radps3: float = 30.0
    reach_tolerance_rad: float = 2e-3
    settle_timeout_s: float = 1.0
    ik: IkConfig = field(default_factory=IkConfig)
    linear_speed_mps: float = 0.1
    linear_acceleration_mps2: float = 0.5
    linear_jerk_mps3: float = 5.0
    workspace_min_world: tuple[float, float, float] = (-0.9, -0.7, 0.0)
    workspace_max_world: tuple[float, float, float] = (0.7, 0.7, 1.2)
    twist: TwistLimits = field(default_factory=TwistLimits)
    protective_stop_force_n: float = 30.0
    recovery_force_n: float = 300.0
    recovery_grace_s: float = 0.5
    position_gain: float = 0.3
    velocity_gain: float = 1.0

    def joint_limits(self) -> JointLimits:
        """Trajectory limits of point-to-point moves."""
        return JointLimits(
            max_velocity=self.velocity_scale * np.asarray(ARM_MAX_VELOCITY_RADPS),
            max_acceleration=np.full(6, self.max_acceleration_radps2),
            max_jerk=np.full(6, self.max_jerk_radps3),
        )


Trajectory = JointTrajectory | PathTrajectory | StopTrajectory


class SimArm:
    """The simulated arm; satisfies :class:`drivers.protocols.Arm`."""

    def __init__(
        self,
        client_id: int,
        body_id: int,
        joint_ids: tuple[int, ...],
        tcp_link_id: int,
        T_world_base: Mat4,
        *,
        config: SimArmConfig,
        clock: Callable[[], float],
        exempt_links: Callable[[], frozenset[int]],
    ) -> None:
        """Wrap a loaded robot body.

        Args:
            client_id: PyBullet client.
            body_id: the robot's body.
            joint_ids: the six arm joint indices, base to wrist.
            tcp_link_id: link index of the TCP frame (for PyBullet's IK).
            T_world_base: pose of the base (DH frame 0) in the world.
            config: limits and tolerances.
            clock: sim time now (s).
            exempt_links: links whose contacts do not trigger the protective stop right now (the finger
                pads while the gripper closes on or holds an object).

        """
        self._client, self._body, self._joints = client_id, body_id, joint_ids
        self._T_world_base = T_world_base
        self._config = config
        self._limits = config.joint_limits()
        self._clock = clock
        self._exempt_links = exempt_links
        self._ws_min = np.asarray(config.workspace_min_world)
        self._ws_max = np.asarray(config.workspace_max_world)
        self._ik = IkSolver(client_id, body_id, tcp_link_id, T_world_base, config=config.ik)
        q = self.joint_state().positions
        self._setpoint = (q, np.zeros(6), np.zeros(6))
        self._traj: Trajectory | None = None
        self._traj_start_s = 0.0
        self._stopping = False
        self._twist: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._state = MotionState(active=False, reached=True, message="idle")
        self._recovery_until_s = -1.0

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration: the camera optical frame in the TCP frame."""
        return T_TCP_CAMERA.copy()

    @property
    def T_world_base(self) -> Mat4:
        """Pose of the robot base (DH frame 0) in the world."""
        return self._T_world_base.copy()

    @property
    def config(self) -> SimArmConfig:
        """The arm's settings."""
        return self._config

    def joint_state(self) -> JointState:
        """Measured joint positions (rad) and velocities (rad/s)."""
        states = pb.getJointStates(self._body, self._joints, physicsClientId=self._client)
        return JointState(np.array([s[0] for s in states]), np.array([s[1] for s in states]))

    def tcp_pose(self) -> Mat4:
        """``T_world_tcp`` from the measured joints."""
        return forward_kinematics(self.joint_state().positions, self._T_world_base)

    def solve_ik(
        self, T_world_tcp: Mat4, q_seed: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64] | None:
        """Joint positions within the limits that put the TCP at ``T_world_tcp``, or None.

        See :meth:`drivers.pybullet.ik.IkSolver.solve`: the solution is verified by forward kinematics
        against ``SimArmConfig.ik``'s tolerances.

        Args:
            T_world_tcp: target TCP pose.
            q_seed: preferred seed (default: the current joints).

        Returns:
            Joint positions (rad), or None when unreachable.

        """
        return self._ik.solve(T_world_tcp, self.joint_state().positions if q_seed is None else q_seed)

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Start a jerk-limited move to ``q_target``; refused with ``JOINT_LIMIT`` outside the limits."""
        q = np.asarray(q_target, dtype=float)
        if np.any(q < JOINT_LOWER_RAD) or np.any(q > JOINT_UPPER_RAD):
            return self._refuse(
                MotionError.JOINT_LIMIT, f"joint target {np.round(q, 3).tolist()} outside the limits"
            )
        try:
            traj = JointTrajectory(self._start_sample(), q, self._limits)
        except TrajectoryError as exc:
            return self._refuse(MotionError.TRAJECTORY, str(exc))
        return self._start(traj, "moving to joint target")

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Start a move of the TCP to ``T_world_tcp``: joint-space, or along a straight line if ``linear``."""
        p = T_world_tcp[:3, 3]
        if np.any(p < self._ws_min) or np.any(p > self._ws_max):
            return self._refuse(
                MotionError.OUTSIDE_WORKSPACE,
                f"TCP target {np.round(p, 3).tolist()} outside the workspace box",
            )
        if not linear:
            q = self.solve_ik(T_world_tcp)
            if q is None:
                return self._refuse(
                    MotionError.UNREACHABLE, f"no IK solution for TCP at {np.round(p, 3).tolist()}"
                )
            return self.move_to_joints(q)
        q_path, message = self._ik.solve_line(self.joint_state().positions, T_world_tcp)
        if q_path is None:
            return self._refuse(MotionError.UNREACHABLE, message)
        c = self._config
        length = max(self._ik.line_length_m(self.tcp_pose(), T_world_tcp), MIN_LINE_LENGTH_M)
        limits = (
            c.linear_speed_mps / length,
            c.linear_acceleration_mps2 / length,
            c.linear_jerk_mps3 / length,
        )
        try:
            traj = PathTrajectory(q_path, self._limits, path_limits=limits)
        except TrajectoryError as exc:
            return self._refuse(MotionError.TRAJECTORY, str(exc))
        return self._start(traj, "moving along a line")

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Follow a TCP twist (world frame) until the next command, clipped at joint limits and workspace."""
        self._traj, self._stopping = None, False
        self._twist = (
            np.asarray(v_world_mps, dtype=float).copy(),
            np.asarray(w_world_radps, dtype=float).copy(),
        )
        self._state = self._velocity_state(self._setpoint, dt_s=0.0)[1]
        return self._state

    def fault(self) -> DeviceFault | None:
        """Return None: the protective stop of the simulation is reported as ``MotionError.COLLISION``."""
        return None

    def motion_state(self) -> MotionState:
        """Progress of the most recent command."""
        return self._state

    def stop(self) -> None:
        """Decelerate to rest within the joint limits; the motion ends with ``MotionError.STOPPED``."""
        if self._traj is None and self._twist is None:
            return
        self._twist = None
        self._start(StopTrajectory(self._setpoint, self._limits), "stopping")
        self._stopping = True
        self._state = MotionState(active=True, reached=False, error=MotionError.STOPPED, message="stopping")

    def teleport(self, q: NDArray[np.float64]) -> None:
        """Reset the joints to ``q`` at rest without simulating the motion (trial setup only)."""
        q = np.asarray(q, dtype=float)
        for j, qi in zip(self._joints, q, strict=True):
            pb.resetJointState(self._body, j, float(qi), 0.0, physicsClientId=self._client)
        self._hold(q)
        self._state = MotionState(active=False, reached=True, message="teleported")

    def before_substep(self, dt_s: float) -> None:
        """Send the set-point for the coming physics step (called by the world)."""
        now = self._clock()
        if self._twist is not None:
            self._setpoint, self._state = self._velocity_state(self._setpoint, dt_s=dt_s)
        elif self._traj is not None:
            self._setpoint = self._traj.sample(now + dt_s - self._traj_start_s)
        q, qd, _ = self._setpoint
        pb.setJointMotorControlArray(
            self._body,
            self._joints,
            pb.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=qd.tolist(),
            forces=list(ARM_MAX_EFFORT_NM),
            positionGains=[self._config.position_gain] * 6,
            velocityGains=[self._config.velocity_gain] * 6,
            physicsClientId=self._client,
        )

    def after_substep(self) -> None:
        """Check the protective stop and the end of the current trajectory (called by the world)."""
        if self._traj is None and self._twist is None:
            return
        hit = self._contact_over_limit()
        if hit is not None:
            self._hold(self.joint_state().positions)
            self._state = MotionState(active=False, reached=False, error=MotionError.COLLISION, message=hit)
            return
        if self._traj is not None:
            self._check_trajectory_end()

    def _check_trajectory_end(self) -> None:
        assert self._traj is not None
        elapsed = self._clock() - self._traj_start_s - self._traj.duration_s
        if elapsed < 0.0:
            return
        err = float(np.max(np.abs(self.joint_state().positions - self._traj.target)))
        if self._stopping:
            self._hold(self._traj.target)
            self._state = MotionState(
                active=False, reached=False, error=MotionError.STOPPED, message="stopped on request"
            )
        elif err <= self._config.reach_tolerance_rad:
            self._hold(self._traj.target)
            self._state = MotionState(active=False, reached=True, message="target reached")
        elif elapsed > self._config.settle_timeout_s:
            self._hold(self._traj.target)
            msg = f"joints did not settle: error {err:.4f} rad after {self._config.settle_timeout_s} s"
            self._state = MotionState(active=False, reached=False, error=MotionError.TRAJECTORY, message=msg)

    def _velocity_state(self, setpoint: tuple, *, dt_s: float) -> tuple[tuple, MotionState]:
        assert self._twist is not None
        q, qd, _ = setpoint
        qd_new, error, message = joint_velocity_for_twist(
            q,
            qd,
            self._twist[0],
            self._twist[1],
            self._T_world_base,
            limits=self._config.twist,
            ws_min=self._ws_min,
            ws_max=self._ws_max,
            max_velocity=self._limits.max_velocity,
            dt_s=dt_s,
        )
        qdd = (qd_new - qd) / dt_s if dt_s > 0 else np.zeros(6)
        state = MotionState(active=True, reached=False, error=error, message=message)
        return (q + qd_new * dt_s, qd_new, qdd), state

    def _start(self, traj: Trajectory, message: str) -> MotionState:
        if self._state.error is MotionError.COLLISION:
            self._recovery_until_s = self._clock() + self._config.recovery_grace_s
        self._traj, self._traj_start_s, self._stopping, self._twist = traj, self._clock(), False, None
        self._state = MotionState(active=True, reached=False, message=message)
        return self._state

    def _refuse(self, error: MotionError, message: str) -> MotionState:
        self._state = MotionState(active=False, reached=False, error=error, message=message)
        return self._state

    def _hold(self, q: NDArray[np.float64]) -> None:
        self._traj, self._twist, self._stopping = None, None, False
        self._setpoint = (np.asarray(q, dtype=float).copy(), np.zeros(6), np.zeros(6))

    def _start_sample(self) -> tuple:
        if self._traj is not None or self._twist is not None:
            return self._setpoint
        return (self.joint_state().positions, np.zeros(6), np.zeros(6))

    def _contact_over_limit(self) -> str | None:
        exempt = self._exempt_links()
        forces: dict[tuple[int, int], float] = {}
        for cp in pb.getContactPoints(bodyA=self._body, physicsClientId=self._client):
            body_b, link_a = cp[2], cp[3]
            if body_b == self._body or link_a in exempt:
                continue
            forces[(link_a, body_b)] = forces.get((link_a, body_b), 0.0) + cp[9]
        limit = self._config.protective_stop_force_n
        if self._clock() < self._recovery_until_s:
            limit = self._config.recovery_force_n
        for (link, other), force in sorted(forces.items()):
            if force > limit:
                return f"protective stop: robot link {link} pressed on body {other} with {force:.1f} N"
        return None
