r"""``UrArm``: a UR e-Series arm behind :class:`drivers.protocols.Arm`, a thin adapter over ``ur-rtde``.

``ur-rtde``'s ``RTDEControlInterface`` runs its control script on the controller (remote control mode)
and ``RTDEReceiveInterface`` streams the robot state. Frames: the controller works in the robot base
frame with poses as ``[x, y, z, rx, ry, rz]`` (metres, axis-angle); this adapter speaks the run's world
(table) frame, ``T_world_base`` from the cell file. Motions are asynchronous: ``moveJ``/``moveL`` with
``asynchronous=True`` return at once and :meth:`UrArm.motion_state` follows
``getAsyncOperationProgress()``: >= 0 while a move runs, < 0 when none runs, and the negative value
toggles (-1, -2) from one operation's end to the next, so a move has ended once it was seen running or
the negative value differs from the one read before it was sent (ur-rtde's documented way to see the
end of a move too short to see running); one that shows neither within ``start_timeout_s`` failed. Twists are
``speedL`` in the base frame until the next command or ``speedStop``.

Faults: ``getSafetyMode()`` (protective stop, safeguard stop, e-stop, violation, fault), a stopped
control script and a dropped connection are :class:`~drivers.protocols.DeviceFault`\ s; any library
exception latches ``CONNECTION_LOST`` until :meth:`UrArm.reconnect`. The adapter checks nothing itself:
wrap it in :class:`drivers.safety.SafeArm`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from drivers.protocols import DeviceFault, FaultKind, MotionError, MotionState
from drivers.sdk_import import import_sdk
from visograsp_bt.core.transforms import Mat4, invert, make_transform, rotation_angle_rad
from visograsp_bt.core.types import JointState

SAFETY_MODES: dict[int, tuple[FaultKind, str]] = {
    3: (FaultKind.PROTECTIVE_STOP, "protective stop"),
    4: (FaultKind.DEVICE_ERROR, "recovery mode: a safety limit is violated, move the arm back by hand"),
    5: (FaultKind.PROTECTIVE_STOP, "safeguard stop (a safety input)"),
    6: (FaultKind.EMERGENCY_STOP, "system emergency stop"),
    7: (FaultKind.EMERGENCY_STOP, "robot emergency stop"),
    8: (FaultKind.DEVICE_ERROR, "safety violation"),
    9: (FaultKind.DEVICE_ERROR, "safety fault"),
    10: (FaultKind.PROTECTIVE_STOP, "automatic-mode safeguard stop"),
    11: (FaultKind.PROTECTIVE_STOP, "three-position enabling stop"),
}
"""``getSafetyMode()`` values that stop the robot (UR RTDE ``safety_mode``; 1 normal and 2 reduced run)."""

LIBRARY_ERRORS = (RuntimeError, OSError, TimeoutError)
"""What ``ur-rtde`` raises when the controller is unreachable or the connection dropped."""


def pose_to_matrix(pose: list[float] | NDArray[np.float64]) -> Mat4:
    """Convert ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad) to a 4x4 transform."""
    p = np.asarray(pose, dtype=float)
    return make_transform(Rotation.from_rotvec(p[3:6]).as_matrix(), p[:3])


def matrix_to_pose(T: Mat4) -> list[float]:
    """Convert a 4x4 transform to ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad)."""
    rotvec = Rotation.from_matrix(np.asarray(T, dtype=float)[:3, :3]).as_rotvec()
    return [float(v) for v in (*T[:3, 3], *rotvec)]


@dataclass(frozen=True)
class UrArmConfig:
    """Connection, frames and motion parameters of the UR adapter (see ``UrArmConfig.from_cell``).

    Attributes:
        host: the controller's address.
        T_world_base: the robot base in the run's world (table) frame.
        T_flange_tcp: the TCP in the flange frame (sent with ``setTcp``).
        T_tcp_camera: the hand-eye calibration (camera optical frame in the TCP frame).
        payload_kg: payload mass (``setPayload``).
        payload_cog_m: payload centre of gravity in the flange frame (m).
        joint_speed_radps: speed of ``moveJ`` (rad/s).
        joint_acceleration_radps2: acceleration of ``moveJ`` and ``stopJ`` (rad/s^2).
        tcp_speed_mps: speed of ``moveL`` (m/s).
        tcp_acceleration_mps2: acceleration of ``moveL``, ``speedL``, ``stopL`` and ``speedStop`` (m/s^2).
        reach_tolerance_rad: an ended joint move reached its target when every joint is this close.
        reach_tolerance_m: an ended linear move reached its target within this distance (m)...
        reach_tolerance_deg: ...and this rotation (deg).
        start_timeout_s: a move that neither ran nor ended within this failed to start (s).
        ik_tolerance_m: an IK solution must put the TCP this close to the request (m).
        watchdog_hz: when set, ur-rtde's watchdog shuts the control script down (the arm stops) unless
            :meth:`UrArm.fault` is called at least this often: the executive's safety poll each tick kicks
            it, so a PC process that hangs or dies mid-twist stops the arm.

    """

    host: str
    T_world_base: Mat4
    T_flange_tcp: Mat4
    T_tcp_camera: Mat4
    payload_kg: float
    payload_cog_m: tuple[float, float, float]
    joint_speed_radps: float
    joint_acceleration_radps2: float
    tcp_speed_mps: float
    tcp_acceleration_mps2: float
    reach_tolerance_rad: float = 0.002
    reach_tolerance_m: float = 0.002
    reach_tolerance_deg: float = 0.5
    start_timeout_s: float = 2.0
    ik_tolerance_m: float = 0.001
    watchdog_hz: float | None = None


@dataclass
class _Move:
    kind: str  # "joints", "pose", "twist"
    target_q: NDArray[np.float64] | None
    target_T_base: Mat4 | None
    started_s: float
    progress_before: int = -1
    seen_running: bool = False
    stopped: bool = False


class UrArm:
    """The UR arm; satisfies :class:`drivers.protocols.Arm`.

    Args:
        config: frames, speeds and tolerances.
        control: an ``RTDEControlInterface`` (or a test double with the same methods).
        receive: an ``RTDEReceiveInterface`` (or a test double).
        clock: monotonic time (s).

    """

    def __init__(
        self, config: UrArmConfig, *, control: Any, receive: Any, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._config, self._control, self._receive, self._clock = config, control, receive, clock
        self._T_base_world = invert(config.T_world_base)
        self._move: _Move | None = None
        self._state = MotionState(active=False, reached=True, message="idle")
        self._fault: DeviceFault | None = None

    @classmethod
    def connect(
        cls,
        config: UrArmConfig,
        *,
        rtde_control: Any = None,
        rtde_receive: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> UrArm:
        """Connect to the controller, set the TCP and payload.

        Args:
            config: the adapter's configuration.
            rtde_control: the ``rtde_control`` module (default: imported; tests pass a fake).
            rtde_receive: the ``rtde_receive`` module (default: imported).
            clock: monotonic time (s).

        Raises:
            DriverUnavailableError: ``ur-rtde`` is not installed.
            RuntimeError: the controller refused the connection (not in remote control, wrong address).

        """
        control_mod = rtde_control or import_sdk("rtde_control", "ur-rtde")
        receive_mod = rtde_receive or import_sdk("rtde_receive", "ur-rtde")
        receive = receive_mod.RTDEReceiveInterface(config.host)
        control = control_mod.RTDEControlInterface(config.host)
        control.setTcp(matrix_to_pose(config.T_flange_tcp))
        control.setPayload(float(config.payload_kg), [float(v) for v in config.payload_cog_m])
        if config.watchdog_hz is not None:
            control.setWatchdog(float(config.watchdog_hz))
        return cls(config, control=control, receive=receive, clock=clock)

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration: the camera optical frame in the TCP frame."""
        return self._config.T_tcp_camera.copy()

    @property
    def T_world_base(self) -> Mat4:
        """The robot base in the world frame."""
        return self._config.T_world_base.copy()

    def joint_state(self) -> JointState:
        """Return the measured joints (rad) and joint speeds (rad/s); NaN positions when disconnected."""
        q = self._call(lambda: self._receive.getActualQ())
        qd = self._call(lambda: self._receive.getActualQd())
        if q is None or qd is None:
            return JointState(np.full(6, np.nan), np.zeros(6))
        return JointState(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))

    def tcp_pose(self) -> Mat4:
        """Return ``T_world_tcp`` from the controller's actual TCP pose (NaN when disconnected)."""
        pose = self._call(lambda: self._receive.getActualTCPPose())
        if pose is None:
            return np.full((4, 4), np.nan)
        return self._config.T_world_base @ pose_to_matrix(pose)

    def forward_kinematics(self, q: NDArray[np.float64]) -> Mat4:
        """Return ``T_world_tcp`` at joints ``q`` by the controller's kinematics (with its calibration)."""
        pose = self._call(lambda: self._control.getForwardKinematics([float(v) for v in q]))
        if pose is None:
            return np.full((4, 4), np.nan)
        return self._config.T_world_base @ pose_to_matrix(pose)

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        """Return joints near the current ones putting the TCP at ``T_world_tcp`` (FK-checked), or None."""
        target = matrix_to_pose(self._T_base_world @ np.asarray(T_world_tcp, dtype=float))
        q_near = self._call(lambda: self._receive.getActualQ())
        if q_near is None:
            return None
        q = self._call(lambda: self._control.getInverseKinematics(target, list(q_near)))
        if q is None or len(q) != 6:
            return None
        q_arr = np.asarray(q, dtype=float)
        T_check = self.forward_kinematics(q_arr)
        if not np.all(np.isfinite(T_check)):
            return None
        if np.linalg.norm(T_check[:3, 3] - np.asarray(T_world_tcp)[:3, 3]) > self._config.ik_tolerance_m:
            return None
        return q_arr

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Start an asynchronous ``moveJ`` at the configured joint speed and acceleration."""
        q = np.asarray(q_target, dtype=float)
        c = self._config
        before = self._progress()
        accepted = self._call(
            lambda: self._control.moveJ(
                [float(v) for v in q], c.joint_speed_radps, c.joint_acceleration_radps2, True
            )
        )
        return self._started(accepted, _Move("joints", q, None, self._clock(), before), "moveJ")

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Start an asynchronous ``moveL`` (``linear``), else a ``moveJ`` to the IK solution near now."""
        if not linear:
            q = self.solve_ik(T_world_tcp)
            if q is None:
                p = np.round(np.asarray(T_world_tcp)[:3, 3], 3).tolist()
                return self._set(
                    MotionState(False, False, MotionError.UNREACHABLE, f"no IK solution for TCP at {p}")
                )
            return self.move_to_joints(q)
        T_base = self._T_base_world @ np.asarray(T_world_tcp, dtype=float)
        c = self._config
        before = self._progress()
        accepted = self._call(
            lambda: self._control.moveL(
                matrix_to_pose(T_base), c.tcp_speed_mps, c.tcp_acceleration_mps2, True
            )
        )
        return self._started(accepted, _Move("pose", None, T_base, self._clock(), before), "moveL")

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Command a TCP twist (world frame) with ``speedL`` until the next command."""
        R = self._T_base_world[:3, :3]
        xd = [
            float(v) for v in (*(R @ np.asarray(v_world_mps, dtype=float)), *(R @ np.asarray(w_world_radps)))
        ]
        accepted = self._call(lambda: self._control.speedL(xd, self._config.tcp_acceleration_mps2, 0.0))
        return self._started(accepted, _Move("twist", None, None, self._clock()), "speedL")

    def motion_state(self) -> MotionState:
        """Return the progress of the last command (a fault ends it)."""
        fault = self.fault()
        if fault is not None:
            kind = (
                MotionError.COLLISION if fault.kind is FaultKind.PROTECTIVE_STOP else MotionError.DRIVER_FAULT
            )
            if fault.kind is FaultKind.EMERGENCY_STOP:
                kind = MotionError.EMERGENCY_STOP
            self._move = None
            return self._set(MotionState(False, False, kind, f"{fault.kind.value}: {fault.message}"))
        move = self._move
        if move is None or move.kind == "twist":
            return self._state
        progress = self._call(lambda: self._control.getAsyncOperationProgress())
        if progress is None:
            return self.motion_state()
        if progress >= 0:
            move.seen_running = True
            return self._state
        if not move.seen_running and progress == move.progress_before:
            if self._clock() - move.started_s <= self._config.start_timeout_s:
                return self._state
            self._move = None
            message = f"the move did not start within {self._config.start_timeout_s} s"
            return self._set(MotionState(False, False, MotionError.TRAJECTORY, message))
        self._move = None
        if move.stopped:
            return self._set(MotionState(False, False, MotionError.STOPPED, "stopped on request"))
        return self._set(self._end_state(move))

    def stop(self) -> None:
        """Stop: ``stopJ`` after a joint move, ``stopL`` after a linear move, ``speedStop`` after a twist."""
        move, c = self._move, self._config
        if move is None:
            self._call(lambda: self._control.stopJ(c.joint_acceleration_radps2))
            return
        if move.kind == "twist":
            self._call(lambda: self._control.speedStop(c.tcp_acceleration_mps2))
            self._move = None
            self._set(MotionState(False, False, MotionError.STOPPED, "stopped on request"))
        elif move.kind == "pose":
            self._call(lambda: self._control.stopL(c.tcp_acceleration_mps2))
            move.stopped = True
        else:
            self._call(lambda: self._control.stopJ(c.joint_acceleration_radps2))
            move.stopped = True

    def fault(self) -> DeviceFault | None:
        """Return the latched connection fault, else the safety mode's fault or a stopped control script."""
        if self._fault is not None:
            return self._fault
        if self._config.watchdog_hz is not None:
            self._call(lambda: self._control.kickWatchdog())
        connected = self._call(lambda: self._receive.isConnected() and self._control.isConnected())
        if connected is False:
            self._latch(FaultKind.CONNECTION_LOST, f"RTDE connection to {self._config.host} lost")
        mode = self._call(lambda: self._receive.getSafetyMode())
        if self._fault is not None or mode is None:
            return self._fault
        if int(mode) in SAFETY_MODES:
            kind, name = SAFETY_MODES[int(mode)]
            return DeviceFault("arm", kind, f"{name} (safety mode {int(mode)})")
        running = self._call(lambda: self._control.isProgramRunning())
        if running is False:
            return DeviceFault(
                "arm",
                FaultKind.DEVICE_ERROR,
                "the ur-rtde control script is not running (remote control mode?)",
            )
        return self._fault

    def reconnect(self) -> bool:
        """Reconnect both interfaces and clear the latched connection fault; True when both answer."""
        self._fault = None
        ok = self._call(lambda: bool(self._receive.reconnect()) and bool(self._control.reconnect()))
        if not ok:
            self._latch(FaultKind.CONNECTION_LOST, f"cannot reconnect to {self._config.host}")
            return False
        self._move = None
        self._set(MotionState(active=False, reached=False, message="reconnected"))
        return True

    def close(self) -> None:
        """Stop any motion and disconnect both interfaces (errors are ignored: the link may be gone)."""
        self.stop()
        for interface in (self._control, self._receive):
            try:
                interface.disconnect()
            except LIBRARY_ERRORS:
                pass

    def _end_state(self, move: _Move) -> MotionState:
        c = self._config
        if move.kind == "joints":
            assert move.target_q is not None
            err = float(np.max(np.abs(self.joint_state().positions - move.target_q)))
            if err <= c.reach_tolerance_rad:
                return MotionState(False, True, MotionError.NONE, "target reached")
            return MotionState(
                False, False, MotionError.TRAJECTORY, f"moveJ ended {err:.4f} rad off its target"
            )
        assert move.target_T_base is not None
        T_now = self._T_base_world @ self.tcp_pose()
        d = float(np.linalg.norm(T_now[:3, 3] - move.target_T_base[:3, 3]))
        a = float(np.degrees(rotation_angle_rad(T_now[:3, :3], move.target_T_base[:3, :3])))
        if d <= c.reach_tolerance_m and a <= c.reach_tolerance_deg:
            return MotionState(False, True, MotionError.NONE, "target reached")
        return MotionState(
            False, False, MotionError.TRAJECTORY, f"moveL ended {d * 1000:.1f} mm, {a:.2f} deg off"
        )

    def _started(self, accepted: Any, move: _Move, name: str) -> MotionState:
        if accepted is None:
            return self.motion_state()
        if not accepted:
            self._move = None
            return self._set(
                MotionState(False, False, MotionError.TRAJECTORY, f"the controller rejected {name}")
            )
        self._move = move
        message = "following a twist" if move.kind == "twist" else f"{name} started"
        return self._set(MotionState(True, False, MotionError.NONE, message))

    def _progress(self) -> int:
        value = self._call(lambda: self._control.getAsyncOperationProgress())
        return -1 if value is None else int(value)

    def _set(self, state: MotionState) -> MotionState:
        self._state = state
        return state

    def _call(self, fn: Callable[[], Any]) -> Any:
        """Run one library call; a library error latches ``CONNECTION_LOST`` and returns None."""
        if self._fault is not None and self._fault.kind is FaultKind.CONNECTION_LOST:
            return None
        try:
            return fn()
        except LIBRARY_ERRORS as exc:
            self._latch(FaultKind.CONNECTION_LOST, f"ur-rtde call failed: {exc}")
            return None

    def _latch(self, kind: FaultKind, message: str) -> None:
        if self._fault is None:
            self._fault = DeviceFault("arm", kind, message)
