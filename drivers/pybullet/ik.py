"""Inverse kinematics of the simulated arm: PyBullet's IK as a guess, damped least squares, verification.

A solution is only returned when its forward kinematics (numpy, :mod:`drivers.pybullet.kinematics`)
lies within the configured position and rotation tolerances of the target and inside the joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from drivers.pybullet.kinematics import (
    JOINT_LOWER_RAD,
    JOINT_UPPER_RAD,
    DlsParams,
    forward_kinematics,
    pose_error,
    refine_ik,
    wrap_near,
)
from visograsp_bt.core.transforms import Mat4, make_transform, rotation_angle_rad, to_pos_quat

IK_SEEDS_RAD = (
    (-0.456, -1.814, 2.576, -3.065, -1.254, -0.334),
    (0.0, -1.2, 1.6, -1.97, -1.5708, 0.0),
    (0.0, -2.4, 1.2, 0.0, 1.5708, 0.0),
)
"""Restart configurations: the initial-view pose, elbow-up gripper-down, and a wrist-flipped pose."""


@dataclass(frozen=True)
class IkConfig:
    """IK acceptance, restarts and straight-line sampling.

    Attributes:
        position_tolerance_m: a solution whose TCP misses the target by more is rejected (m).
        rotation_tolerance_rad: ... or whose orientation misses by more (rad).
        seeds_rad: seed configurations tried after the caller's seed.
        dls: damped-least-squares refinement settings.
        pybullet_iterations: iterations of PyBullet's IK, the second initial guess per seed.
        line_step_m: spacing of the IK samples along a straight line (m).
        line_rotation_radius_m: converts rotation to path length on lines (m per rad).
        line_max_joint_step_rad: a larger joint change between line samples means the line crosses a
            singularity or a branch switch; the line is refused (rad).

    """

    position_tolerance_m: float = 0.002
    rotation_tolerance_rad: float = float(np.radians(1.0))
    seeds_rad: tuple[tuple[float, ...], ...] = IK_SEEDS_RAD
    dls: DlsParams = field(default_factory=DlsParams)
    pybullet_iterations: int = 50
    line_step_m: float = 0.005
    line_rotation_radius_m: float = 0.2
    line_max_joint_step_rad: float = 0.1


class IkSolver:
    """IK for one robot body in one PyBullet client."""

    def __init__(
        self, client_id: int, body_id: int, tcp_link_id: int, T_world_base: Mat4, *, config: IkConfig
    ) -> None:
        """Bind to a loaded robot.

        Args:
            client_id: PyBullet client.
            body_id: the robot body.
            tcp_link_id: link index of the TCP frame (for PyBullet's IK).
            T_world_base: pose of the base (DH frame 0) in the world.
            config: solver settings.

        """
        self._client, self._body, self._tcp_link = client_id, body_id, tcp_link_id
        self._T_world_base = T_world_base
        self._config = config
        self._num_dofs = sum(
            pb.getJointInfo(body_id, j, physicsClientId=client_id)[2] != pb.JOINT_FIXED
            for j in range(pb.getNumJoints(body_id, physicsClientId=client_id))
        )

    def solve(self, T_world_tcp: Mat4, q_seed: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Joint positions within the limits that put the TCP at ``T_world_tcp``, or None.

        For each seed (``q_seed`` first, then ``seeds_rad``) damped least squares starts from the seed
        itself (which keeps the arm in its current branch) and then from PyBullet's IK solution; the
        first verified solution is returned, wrapped by multiples of 2 pi to lie closest to ``q_seed``.

        Args:
            T_world_tcp: target TCP pose.
            q_seed: preferred seed, usually the current joints (rad).

        Returns:
            Joint positions (rad), or None when no start converges within the tolerances.

        """
        first = np.asarray(q_seed, dtype=float)
        for seed in (first, *map(np.asarray, self._config.seeds_rad)):
            for q0 in (seed, self._pybullet_ik(T_world_tcp, seed)):
                q = refine_ik(T_world_tcp, wrap_near(q0, first), self._T_world_base, params=self._config.dls)
                if self.accepts(T_world_tcp, q):
                    return wrap_near(q, first)
        return None

    def solve_line(
        self, q_start: NDArray[np.float64], T_goal: Mat4
    ) -> tuple[NDArray[np.float64] | None, str]:
        """Joint positions every ``line_step_m`` along the straight line from FK(``q_start``) to ``T_goal``.

        Positions are interpolated linearly and orientations by slerp; each sample is refined from the
        previous one, so the path stays in one IK branch.

        Args:
            q_start: joints at the start of the line (rad).
            T_goal: TCP pose at its end.

        Returns:
            ``(path (N+1, 6), "")``, or ``(None, reason)`` when a sample is unreachable or the joints jump.

        """
        c = self._config
        T_start = forward_kinematics(q_start, self._T_world_base)
        n = max(2, int(np.ceil(self.line_length_m(T_start, T_goal) / c.line_step_m)))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T_start[:3, :3], T_goal[:3, :3]]))
        path = [np.asarray(q_start, dtype=float)]
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            T = make_transform(slerp(s).as_matrix(), (1 - s) * T_start[:3, 3] + s * T_goal[:3, 3])
            q_next = refine_ik(T, path[-1], self._T_world_base, params=c.dls)
            if not self.accepts(T, q_next) or np.max(np.abs(q_next - path[-1])) > c.line_max_joint_step_rad:
                goal, here = np.round(T_goal[:3, 3], 3).tolist(), np.round(T[:3, 3], 3).tolist()
                return None, f"straight line to {goal} leaves the reachable set at {here}"
            path.append(q_next)
        return np.asarray(path), ""

    def line_length_m(self, T_a: Mat4, T_b: Mat4) -> float:
        """Path length of a line: translation or rotation times ``line_rotation_radius_m``, the larger (m)."""
        dist = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
        return max(dist, self._config.line_rotation_radius_m * rotation_angle_rad(T_a[:3, :3], T_b[:3, :3]))

    def accepts(self, T_world_tcp: Mat4, q: NDArray[np.float64]) -> bool:
        """Whether ``q`` lies within the limits and puts the TCP within the tolerances of ``T_world_tcp``."""
        err = pose_error(T_world_tcp, forward_kinematics(q, self._T_world_base))
        return bool(
            np.linalg.norm(err[:3]) <= self._config.position_tolerance_m
            and np.linalg.norm(err[3:]) <= self._config.rotation_tolerance_rad
            and np.all(q >= JOINT_LOWER_RAD)
            and np.all(q <= JOINT_UPPER_RAD)
        )

    def _pybullet_ik(self, T_world_tcp: Mat4, seed: NDArray[np.float64]) -> NDArray[np.float64]:
        pos, quat = to_pos_quat(T_world_tcp)
        current = np.zeros(self._num_dofs)
        current[:6] = seed
        q = pb.calculateInverseKinematics(
            self._body,
            self._tcp_link,
            pos.tolist(),
            quat.tolist(),
            currentPositions=current.tolist(),
            maxNumIterations=self._config.pybullet_iterations,
            physicsClientId=self._client,
        )
        return np.asarray(q[:6], dtype=float)
