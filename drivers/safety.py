"""``SafeArm``: the safety layer between the leaves and an :class:`~drivers.protocols.Arm`.

Every motion command is checked before it is sent: joint targets against the joint limits (and, with a
forward-kinematics function, the TCP along the straight joint-space path a UR ``moveJ`` takes against
the workspace box), pose targets against the workspace box (a ``linear`` move's straight line stays in
the convex box when both ends do), twists against the TCP speed caps and against leaving the box within
one look-ahead interval. A refused command returns a ``MotionState`` with the ``MotionError`` and sends
nothing; a refused twist also stops the arm (the previous twist would otherwise go on).

Faults: :meth:`SafeArm.poll` (and every command) asks the arm and the watched devices (gripper, camera)
for a :class:`~drivers.protocols.DeviceFault`; the first one stops the arm before anything else, is
latched, and refuses every motion until :meth:`SafeArm.clear_fault` once no device reports one.

Dry run: every command is logged as it would be sent and none is sent; ``motion_state`` then reports
the logged command as reached (message ``dry run``) so the tree goes on to show its next command while
the arm stays where it is. ``stop`` is always forwarded (it cannot move the arm). :class:`DryRunGripper`
does the same for the gripper's ``open``/``close``.

Acceleration caps are not checked here: the hardware driver ramps every motion with the cell's caps
(``drivers.ur``), so a command cannot ask for more.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import Arm, DeviceFault, FaultKind, Gripper, MotionError, MotionState
from visograsp_bt.cell.schema import Cell
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import JointState

LOG = logging.getLogger("visograsp.safety")

PATH_SAMPLES = 20
"""Samples of the joint-space path whose TCP positions are checked against the workspace box."""


class FaultSource(Protocol):
    """Anything that reports a device fault (arm, gripper, camera)."""

    def fault(self) -> DeviceFault | None:
        """Return the device's current fault, or None."""
        ...


@dataclass(frozen=True)
class SafetyLimits:
    """What a command may ask for (from the cell file's ``workspace`` and ``limits``).

    Attributes:
        workspace_min_world: lower corner of the box the TCP must stay in, world (table) frame (m).
        workspace_max_world: upper corner (m).
        joint_min_rad: lower joint limits (rad).
        joint_max_rad: upper joint limits (rad).
        max_tcp_speed_mps: largest TCP speed of a twist (m/s).
        max_tcp_angular_speed_radps: largest angular speed of a twist (rad/s).
        lookahead_s: a twist must not carry the TCP out of the box within this time (s): one tick.

    """

    workspace_min_world: NDArray[np.float64]
    workspace_max_world: NDArray[np.float64]
    joint_min_rad: NDArray[np.float64]
    joint_max_rad: NDArray[np.float64]
    max_tcp_speed_mps: float
    max_tcp_angular_speed_radps: float
    lookahead_s: float = 0.1

    def outside_workspace(self, p_world: NDArray[np.float64]) -> bool:
        """Whether a TCP position lies outside the workspace box (a non-finite position does)."""
        if not np.all(np.isfinite(p_world)):
            return True
        return bool(np.any(p_world < self.workspace_min_world) or np.any(p_world > self.workspace_max_world))

    def outside_joint_limits(self, q: NDArray[np.float64]) -> list[int]:
        """Return the indices of the joints outside their limits."""
        return [int(i) for i in np.flatnonzero((q < self.joint_min_rad) | (q > self.joint_max_rad))]


_FAULT_ERRORS = {
    FaultKind.PROTECTIVE_STOP: MotionError.COLLISION,
    FaultKind.EMERGENCY_STOP: MotionError.EMERGENCY_STOP,
}


def safety_limits_from_cell(cell: Cell) -> SafetyLimits:
    """Return the limits a cell file sets (its workspace box is in the table frame, the run's world)."""
    lo, hi = cell.joint_limits_rad()
    return SafetyLimits(
        workspace_min_world=np.asarray(cell.workspace.min_m, dtype=float),
        workspace_max_world=np.asarray(cell.workspace.max_m, dtype=float),
        joint_min_rad=lo,
        joint_max_rad=hi,
        max_tcp_speed_mps=cell.limits.max_tcp_speed_mps,
        max_tcp_angular_speed_radps=cell.limits.max_tcp_angular_speed_radps,
    )


def motion_error_for(fault: DeviceFault) -> MotionError:
    """Return the error motions are refused with during a fault (a protective stop: ``COLLISION``)."""
    return _FAULT_ERRORS.get(fault.kind, MotionError.DRIVER_FAULT)


@dataclass
class _DryRun:
    commands: list[str] = field(default_factory=list)


class SafeArm:
    """Wraps an arm; satisfies :class:`drivers.protocols.Arm` (see the module docstring).

    Args:
        arm: the arm that executes the checked commands.
        limits: the checks' limits.
        watch: further fault sources (gripper, camera) whose faults stop the arm too.
        forward_kinematics: ``T_world_tcp`` for joint positions; when given, joint targets are checked
            against the workspace box along their joint-space path.
        dry_run: log commands instead of sending them.
        log: where commands (dry run), refusals and faults are reported.

    """

    def __init__(
        self,
        arm: Arm,
        limits: SafetyLimits,
        *,
        watch: Sequence[FaultSource] = (),
        forward_kinematics: Callable[[NDArray[np.float64]], Mat4] | None = None,
        dry_run: bool = False,
        log: Callable[[str], None] = LOG.info,
    ) -> None:
        self._arm, self._limits, self._watch = arm, limits, tuple(watch)
        self._fk = forward_kinematics
        self._dry = _DryRun() if dry_run else None
        self._log = log
        self._fault: DeviceFault | None = None
        self._override: MotionState | None = None

    @property
    def dry_run(self) -> bool:
        """Whether commands are only logged."""
        return self._dry is not None

    @property
    def logged_commands(self) -> list[str]:
        """The commands a dry run would have sent, in order."""
        return list(self._dry.commands) if self._dry is not None else []

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration of the wrapped arm."""
        return self._arm.T_tcp_camera

    def joint_state(self) -> JointState:
        """Return the wrapped arm's joint state."""
        return self._arm.joint_state()

    def tcp_pose(self) -> Mat4:
        """Return the wrapped arm's ``T_world_tcp``."""
        return self._arm.tcp_pose()

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        """Return the wrapped arm's IK solution, or None when it is unreachable or outside the limits."""
        q = self._arm.solve_ik(T_world_tcp)
        if q is None or self._limits.outside_joint_limits(np.asarray(q, dtype=float)):
            return None
        return q

    def poll(self) -> DeviceFault | None:
        """Check every device for a fault; the first one stops the arm and is latched. Call once a tick."""
        if self._fault is not None:
            return self._fault
        for source in (self._arm, *self._watch):
            fault = source.fault()
            if fault is not None:
                self._arm.stop()
                self._fault = fault
                self._log(f"FAULT {fault.device} {fault.kind.value}: {fault.message}; arm stopped")
                return fault
        return None

    def fault(self) -> DeviceFault | None:
        """Return the latched fault (after :meth:`poll`), or None."""
        return self.poll()

    def clear_fault(self) -> bool:
        """Clear the latched fault once no device reports one; True when cleared."""
        for source in (self._arm, *self._watch):
            if source.fault() is not None:
                return False
        self._fault = None
        return True

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Check, then start a joint-space move."""
        q = np.asarray(q_target, dtype=float)
        refusal = self._check_joints(q)
        if refusal is not None:
            return refusal
        return self._send(f"move_to_joints q_deg={_deg(q)}", lambda: self._arm.move_to_joints(q))

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Check, then start a move to a TCP pose (joint space via IK, or a straight line)."""
        T = np.asarray(T_world_tcp, dtype=float)
        refusal = self._check_fault()
        if refusal is not None:
            return refusal
        p = T[:3, 3]
        if self._limits.outside_workspace(p):
            return self._refuse(MotionError.OUTSIDE_WORKSPACE, f"TCP target {_m(p)} outside the workspace")
        if not linear:
            q = self._arm.solve_ik(T)
            if q is None:
                return self._refuse(MotionError.UNREACHABLE, f"no IK solution for TCP at {_m(p)}")
            refusal = self._check_joints(np.asarray(q, dtype=float))
            if refusal is not None:
                return refusal
        kind = "linear" if linear else "joint"
        return self._send(
            f"move_to_pose {kind} p_m={_m(p)}", lambda: self._arm.move_to_pose(T, linear=linear)
        )

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Check, then command a TCP twist; a refused twist stops the arm."""
        v, w = np.asarray(v_world_mps, dtype=float), np.asarray(w_world_radps, dtype=float)
        refusal = self._check_fault()
        if refusal is not None:
            return refusal
        speed, turn = float(np.linalg.norm(v)), float(np.linalg.norm(w))
        lim = self._limits
        error, message = MotionError.NONE, ""
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
            error, message = MotionError.SPEED_LIMIT, "twist is not finite"
        elif speed > lim.max_tcp_speed_mps:
            error = MotionError.SPEED_LIMIT
            message = f"TCP speed {speed:.3f} m/s over the cap {lim.max_tcp_speed_mps}"
        elif turn > lim.max_tcp_angular_speed_radps:
            error = MotionError.SPEED_LIMIT
            message = f"TCP angular speed {turn:.3f} rad/s over the cap {lim.max_tcp_angular_speed_radps}"
        else:
            p_next = self._arm.tcp_pose()[:3, 3] + v * lim.lookahead_s
            if lim.outside_workspace(p_next):
                error = MotionError.OUTSIDE_WORKSPACE
                message = f"twist leaves the workspace box within {lim.lookahead_s} s (at {_m(p_next)})"
        if error is not MotionError.NONE:
            self._arm.stop()
            return self._refuse(error, message + "; arm stopped")
        return self._send(
            f"command_velocity v_mps={_m(v)} w_radps={_m(w)}", lambda: self._arm.command_velocity(v, w)
        )

    def motion_state(self) -> MotionState:
        """Return the fault, the last refusal or dry-run command, else the wrapped arm's state."""
        if self.poll() is not None:
            assert self._fault is not None
            return self._fault_state(self._fault)
        if self._override is not None:
            return self._override
        return self._arm.motion_state()

    def stop(self) -> None:
        """Stop the arm (forwarded in a dry run too: a stop cannot move it)."""
        if self._dry is not None:
            self._dry.commands.append("stop")
            self._log("dry run: stop")
        self._arm.stop()

    def _check_joints(self, q: NDArray[np.float64]) -> MotionState | None:
        refusal = self._check_fault()
        if refusal is not None:
            return refusal
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            return self._refuse(MotionError.JOINT_LIMIT, f"joint target {q.tolist()} is not 6 finite numbers")
        bad = self._limits.outside_joint_limits(q)
        if bad:
            return self._refuse(
                MotionError.JOINT_LIMIT, f"joint target {_deg(q)} deg: joint(s) {bad} outside the limits"
            )
        if self._fk is not None:
            q_now = self._arm.joint_state().positions
            for s in np.linspace(0.0, 1.0, PATH_SAMPLES):
                p = self._fk(q_now + s * (q - q_now))[:3, 3]
                if self._limits.outside_workspace(p):
                    return self._refuse(
                        MotionError.OUTSIDE_WORKSPACE,
                        f"joint move to {_deg(q)} deg takes the TCP out of the workspace box (at {_m(p)})",
                    )
        return None

    def _check_fault(self) -> MotionState | None:
        fault = self.poll()
        return None if fault is None else self._fault_state(fault)

    def _fault_state(self, fault: DeviceFault) -> MotionState:
        message = f"{fault.device} fault ({fault.kind.value}): {fault.message}"
        return MotionState(active=False, reached=False, error=motion_error_for(fault), message=message)

    def _send(self, description: str, command: Callable[[], MotionState]) -> MotionState:
        self._override = None
        if self._dry is None:
            return command()
        self._dry.commands.append(description)
        self._log(f"dry run: {description}")
        self._override = MotionState(active=False, reached=True, message=f"dry run: {description} (not sent)")
        return self._override

    def _refuse(self, error: MotionError, message: str) -> MotionState:
        self._log(f"REFUSED ({error.name}): {message}")
        self._override = MotionState(active=False, reached=False, error=error, message=f"refused: {message}")
        return self._override


def _deg(q: NDArray[np.float64]) -> list[float]:
    return [round(float(v), 2) for v in np.degrees(q)]


def _m(p: NDArray[np.float64]) -> list[float]:
    return [round(float(v), 4) for v in p]


class DryRunGripper:
    """A gripper in a dry run: ``open``/``close`` are logged and not sent; queries read the real gripper.

    Satisfies :class:`drivers.protocols.Gripper`.

    Args:
        gripper: the real gripper (read only).
        log: where the commands it would send are reported.

    """

    def __init__(self, gripper: Gripper, *, log: Callable[[str], None] = LOG.info) -> None:
        self._gripper, self._log = gripper, log
        self.commands: list[str] = []

    @property
    def max_width_m(self) -> float:
        """Largest opening (m)."""
        return self._gripper.max_width_m

    def open(self, width_m: float | None = None) -> None:
        """Log the opening it would command."""
        self._record("gripper open " + ("fully" if width_m is None else f"width_m={width_m:.4f}"))

    def close(self, force_n: float) -> None:
        """Log the close it would command."""
        self._record(f"gripper close force_n={force_n:.1f}")

    def width_m(self) -> float:
        """Return the real gripper's opening (m)."""
        return self._gripper.width_m()

    def is_moving(self) -> bool:
        """Return False: nothing was sent, so nothing moves."""
        return False

    def object_held(self) -> bool:
        """Return the real gripper's object signal."""
        return self._gripper.object_held()

    def fault(self) -> DeviceFault | None:
        """Return the real gripper's fault."""
        return self._gripper.fault()

    def _record(self, description: str) -> None:
        self.commands.append(description)
        self._log(f"dry run: {description}")
