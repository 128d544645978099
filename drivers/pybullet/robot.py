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
from scipy.spatial.transform import Rotation, Slerp

from drivers.protocols import MotionError, MotionState
from drivers.pybullet.assets.ur10e_2f85 import (
    ARM_MAX_EFFORT_NM,
    ARM_MAX_VELOCITY_RADPS,
    CAMERA_OFFSET_IN_TCP_M,
)
from drivers.pybullet.kinematics import (
    JOINT_LOWER_RAD,
    JOINT_UPPER_RAD,
    DlsParams,
    forward_kinematics,
    pose_error,
    refine_ik,
    wrap_near,
)
from drivers.pybullet.trajectory import (
    JointLimits,
    JointTrajectory,
    PathTrajectory,
    StopTrajectory,
    TrajectoryError,
)
from drivers.pybullet.twist import TwistLimits, joint_velocity_for_twist
from visograsp_bt.core.transforms import Mat4, make_transform, rotation_angle_rad, to_pos_quat
from visograsp_bt.core.types import JointState

HOME_JOINTS_RAD = (-0.456, -1.814, 2.576, -3.065, -1.254, -0.334)
"""The paper's initial view: camera at 45 deg elevation, 0.4 m from the table centre, robot's side."""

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
        ik_position_tolerance_m: an IK solution whose TCP misses the target by more is rejected (m).
        ik_rotation_tolerance_rad: ... or whose orientation misses by more (rad).
        ik_seeds_rad: extra seed configurations tried after the current joints when IK fails.
        dls: damped-least-squares refinement settings.
        pybullet_ik_iterations: iterations of PyBullet's IK, the initial guess for the refinement.
        linear_speed_mps: TCP speed of ``linear=True`` moves (m/s).
        linear_acceleration_mps2: TCP acceleration of linear moves (m/s^2).
        linear_jerk_mps3: TCP jerk of linear moves (m/s^3).
        linear_rotation_radius_m: converts rotation to path length for linear moves (m per rad).
        linear_step_m: spacing of the IK samples along a linear move (m).
        linear_max_joint_step_rad: a larger joint change between samples means the line crosses a
            singularity or a branch switch and is refused (rad).
        workspace_min_world: lower corner of the box the TCP must stay in (m).
        workspace_max_world: upper corner of that box (m).
        twist: limits of Cartesian velocity commands.
        protective_stop_force_n: normal force on any robot link (except exempt finger pads) that stops
            the motion with ``MotionError.COLLISION`` (N), as a real UR's protective stop does.
        position_gain: PyBullet position-control gain of the joint motors.
        velocity_gain: PyBullet velocity-control gain of the joint motors.

    """

    velocity_scale: float = 0.5
    max_acceleration_radps2: float = 3.0
    max_jerk_radps3: float = 30.0
    reach_tolerance_rad: float = 2e-3
    settle_timeout_s: float = 1.0
    ik_position_tolerance_m: float = 0.002
    ik_rotation_tolerance_rad: float = float(np.radians(1.0))
    ik_seeds_rad: tuple[tuple[float, ...], ...] = (
        HOME_JOINTS_RAD,
        (0.0, -1.2, 1.6, -1.97, -1.5708, 0.0),
        (0.0, -2.4, 1.2, 0.0, 1.5708, 0.0),
    )
    dls: DlsParams = field(default_factory=DlsParams)
    pybullet_ik_iterations: int = 50
    linear_speed_mps: float = 0.1
    linear_acceleration_mps2: float = 0.5
    linear_jerk_mps3: float = 5.0
    linear_rotation_radius_m: float = 0.2
    linear_step_m: float = 0.005
    linear_max_joint_step_rad: float = 0.1
    workspace_min_world: tuple[float, float, float] = (-0.9, -0.7, 0.0)
    workspace_max_world: tuple[float, float, float] = (0.7, 0.7, 1.2)
    twist: TwistLimits = field(default_factory=TwistLimits)
    protective_stop_force_n: float = 30.0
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
        self._client, self._body, self._joints, self._tcp_link = client_id, body_id, joint_ids, tcp_link_id
        self._T_world_base = T_world_base
        self._config = config
        self._limits = config.joint_limits()
        self._clock = clock
        self._exempt_links = exempt_links
        self._ws_min = np.asarray(config.workspace_min_world)
        self._ws_max = np.asarray(config.workspace_max_world)
        self._num_dofs = pb.getNumJoints(body_id, physicsClientId=client_id)
        self._dof_joints = [
            j
            for j in range(self._num_dofs)
            if pb.getJointInfo(body_id, j, physicsClientId=client_id)[2] != pb.JOINT_FIXED
        ]
        q = self.joint_state().positions
        self._setpoint = (q, np.zeros(6), np.zeros(6))
        self._traj: Trajectory | None = None
        self._traj_start_s = 0.0
        self._stopping = False
        self._twist: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._state = MotionState(active=False, reached=True, message="idle")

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

        For each seed (the current joints first, then ``ik_seeds_rad``) damped least squares starts from
        the seed itself (which keeps the arm in its current branch) and then from PyBullet's IK solution;
        a solution is accepted only if its forward kinematics lies within ``ik_position_tolerance_m`` /
        ``ik_rotation_tolerance_rad``.

        Args:
            T_world_tcp: target TCP pose.
            q_seed: preferred seed (default: the current joints).

        Returns:
            Joint positions (rad), or None when no seed converges.

        """
        first = self.joint_state().positions if q_seed is None else np.asarray(q_seed, dtype=float)
        for seed in (first, *map(np.asarray, self._config.ik_seeds_rad)):
            for q0 in (seed, self._pybullet_ik(T_world_tcp, seed)):
                q = refine_ik(T_world_tcp, wrap_near(q0, first), self._T_world_base, params=self._config.dls)
                if self._ik_ok(T_world_tcp, q):
                    return wrap_near(q, first)
        return None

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
        q_path, message = self._line_ik(T_world_tcp)
        if q_path is None:
            return self._refuse(MotionError.UNREACHABLE, message)
        c = self._config
        length = max(float(np.linalg.norm(p - self.tcp_pose()[:3, 3])), 1e-6)
        length = max(
            length,
            c.linear_rotation_radius_m * rotation_angle_rad(self.tcp_pose()[:3, :3], T_world_tcp[:3, :3]),
        )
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

    def _pybullet_ik(self, T_world_tcp: Mat4, seed: NDArray[np.float64]) -> NDArray[np.float64]:
        pos, quat = to_pos_quat(T_world_tcp)
        n = len(self._dof_joints)
        current = np.zeros(n)
        current[:6] = seed
        q = pb.calculateInverseKinematics(
            self._body,
            self._tcp_link,
            pos.tolist(),
            quat.tolist(),
            currentPositions=current.tolist(),
            maxNumIterations=self._config.pybullet_ik_iterations,
            physicsClientId=self._client,
        )
        return np.asarray(q[:6], dtype=float)

    def _ik_ok(self, T_world_tcp: Mat4, q: NDArray[np.float64]) -> bool:
        err = pose_error(T_world_tcp, forward_kinematics(q, self._T_world_base))
        return bool(
            np.linalg.norm(err[:3]) <= self._config.ik_position_tolerance_m
            and np.linalg.norm(err[3:]) <= self._config.ik_rotation_tolerance_rad
            and np.all(q >= JOINT_LOWER_RAD)
            and np.all(q <= JOINT_UPPER_RAD)
        )

    def _line_ik(self, T_goal: Mat4) -> tuple[NDArray[np.float64] | None, str]:
        """Joint positions along the straight line from the current TCP pose to ``T_goal``."""
        c = self._config
        q = self.joint_state().positions
        T_start = forward_kinematics(q, self._T_world_base)
        dist = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        angle = rotation_angle_rad(T_start[:3, :3], T_goal[:3, :3])
        n = max(2, int(np.ceil(max(dist, angle * c.linear_rotation_radius_m) / c.linear_step_m)))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T_start[:3, :3], T_goal[:3, :3]]))
        path = [q]
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            T = make_transform(slerp(s).as_matrix(), (1 - s) * T_start[:3, 3] + s * T_goal[:3, 3])
            q_next = refine_ik(T, path[-1], self._T_world_base, params=c.dls)
            if not self._ik_ok(T, q_next) or np.max(np.abs(q_next - path[-1])) > c.linear_max_joint_step_rad:
                p = np.round(T[:3, 3], 3).tolist()
                return (
                    None,
                    f"straight line to {np.round(T_goal[:3, 3], 3).tolist()} leaves the reachable set at {p}",
                )
            path.append(q_next)
        return np.asarray(path), ""

    def _contact_over_limit(self) -> str | None:
        exempt = self._exempt_links()
        forces: dict[tuple[int, int], float] = {}
        for cp in pb.getContactPoints(bodyA=self._body, physicsClientId=self._client):
            body_b, link_a = cp[2], cp[3]
            if body_b == self._body or link_a in exempt:
                continue
            forces[(link_a, body_b)] = forces.get((link_a, body_b), 0.0) + cp[9]
        for (link, other), force in sorted(forces.items()):
            if force > self._config.protective_stop_force_n:
                return f"protective stop: robot link {link} pressed on body {other} with {force:.1f} N"
        return None
