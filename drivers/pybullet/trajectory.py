"""Jerk-limited trajectories with ruckig, start-to-target problems only.

ruckig's PyPI build sends problems with intermediate waypoints to a remote service (DESIGN.md,
pitfalls), so every trajectory here is a single start-to-target problem computed offline once and then
sampled on the sim clock. A straight Cartesian line is a 1-DoF problem on the path parameter ``s``
mapped through joint positions pre-solved along the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

Sample = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
"""(position, velocity, acceleration) of all joints at one instant."""


@dataclass(frozen=True)
class JointLimits:
    """Kinematic limits per joint for trajectory generation (arrays of length 6)."""

    max_velocity: NDArray[np.float64]
    max_acceleration: NDArray[np.float64]
    max_jerk: NDArray[np.float64]


class TrajectoryError(RuntimeError):
    """ruckig could not compute a trajectory for the given problem."""


def _solve(inp: InputParameter, dofs: int) -> Trajectory:
    traj = Trajectory(dofs)
    result = Ruckig(dofs).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"ruckig failed with {result}")
    return traj


def _input(start: Sample, limits: JointLimits) -> InputParameter:
    dofs = len(start[0])
    inp = InputParameter(dofs)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        list(map(float, a)) for a in start
    )
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = list(map(float, limits.max_velocity))
    inp.max_acceleration = list(map(float, limits.max_acceleration))
    inp.max_jerk = list(map(float, limits.max_jerk))
    return inp


class _RuckigTrajectory:
    """An offline ruckig trajectory sampled on the sim clock."""

    def __init__(self, inp: InputParameter, dofs: int) -> None:
        self._traj = _solve(inp, dofs)
        self.target = self.sample(self.duration_s)[0]

    @property
    def duration_s(self) -> float:
        """Total duration (s)."""
        return float(self._traj.duration)

    def sample(self, t_s: float) -> Sample:
        """State at time ``t_s`` after the start (clamped to the end)."""
        p, v, a = self._traj.at_time(min(max(t_s, 0.0), self.duration_s))
        return np.asarray(p, dtype=float), np.asarray(v, dtype=float), np.asarray(a, dtype=float)


class JointTrajectory(_RuckigTrajectory):
    """A jerk-limited point-to-point joint trajectory (ruckig position interface) ending at rest."""

    def __init__(self, start: Sample, q_target: NDArray[np.float64], limits: JointLimits) -> None:
        inp = _input(start, limits)
        inp.target_position = list(map(float, q_target))
        super().__init__(inp, len(q_target))


class StopTrajectory(_RuckigTrajectory):
    """Decelerate every joint to rest within the limits (ruckig velocity interface, target velocity 0)."""

    def __init__(self, start: Sample, limits: JointLimits) -> None:
        inp = _input(start, limits)
        inp.control_interface = ControlInterface.Velocity
        super().__init__(inp, len(start[0]))


class PathTrajectory:
    """Joint positions pre-solved along a path, timed by a 1-DoF jerk-limited profile on ``s`` in [0, 1].

    Between the samples the joints are interpolated linearly, so a dense sampling of a straight Cartesian
    line keeps the TCP on the line to within the sampling's chord error.
    """

    def __init__(
        self, q_path: NDArray[np.float64], limits: JointLimits, *, path_limits: tuple[float, float, float]
    ) -> None:
        """Time the path.

        Args:
            q_path: (N+1, 6) joint positions at ``s = k / N``.
            limits: joint limits; the profile on ``s`` respects them at every segment.
            path_limits: (velocity, acceleration, jerk) limits on ``s`` itself (1/s, 1/s^2, 1/s^3), e.g. a
                Cartesian speed divided by the path length.

        """
        self._q_path = np.asarray(q_path, dtype=float)
        self._n = len(self._q_path) - 1
        dq_ds = np.abs(np.diff(self._q_path, axis=0)).max(axis=0) * self._n + 1e-9
        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
        inp.max_velocity = [min(path_limits[0], float(np.min(limits.max_velocity / dq_ds)))]
        inp.max_acceleration = [min(path_limits[1], float(np.min(limits.max_acceleration / dq_ds)))]
        inp.max_jerk = [min(path_limits[2], float(np.min(limits.max_jerk / dq_ds)))]
        self._traj = _solve(inp, 1)
        self.target = self._q_path[-1].copy()

    @property
    def duration_s(self) -> float:
        """Total duration (s)."""
        return float(self._traj.duration)

    def sample(self, t_s: float) -> Sample:
        """Joint state at time ``t_s`` after the start (clamped to the end)."""
        (s,), (sd,), (sdd,) = self._traj.at_time(min(max(t_s, 0.0), self.duration_s))
        k = int(np.clip(np.floor(s * self._n), 0, self._n - 1))
        dq_ds = (self._q_path[k + 1] - self._q_path[k]) * self._n
        return self._q_path[k] + (s - k / self._n) * dq_ds, dq_ds * sd, dq_ds * sdd
