"""What the decision logic may know about the world: the protocols a real robot implements too.

The PyBullet backend (``drivers.pybullet``) and a hardware backend (UR10e + Robotiq 2F-85 + Orbbec)
both satisfy these. Motion commands are non-blocking: they start a motion and return at once; the
caller polls :meth:`Arm.motion_state` on later ticks. In simulation the runner advances time with
:meth:`World.step` between ticks; nothing else steps the simulator.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, JointState, RGBDFrame


class MotionError(enum.IntEnum):
    """Why a motion could not start or did not finish (0 = no error)."""

    NONE = 0
    UNREACHABLE = 1
    """No inverse-kinematics solution within the joint limits for the requested pose."""
    OUTSIDE_WORKSPACE = 2
    """The requested TCP position lies outside the configured workspace box."""
    JOINT_LIMIT = 3
    """A joint target or a velocity command would cross a joint limit."""
    COLLISION = 4
    """The arm or gripper touched something it must not touch (emergency stop)."""
    STOPPED = 5
    """The motion was pre-empted by :meth:`Arm.stop`."""
    TRAJECTORY = 6
    """The trajectory generator failed."""
    EMERGENCY_STOP = 7
    """The robot is in an emergency stop (hardware: the e-stop button or a safety input)."""
    DRIVER_FAULT = 8
    """A device fault (lost connection, a device error, a stalled camera): see :meth:`Arm.fault`."""
    SPEED_LIMIT = 9
    """A velocity command or motion speed exceeds the cell's speed or acceleration cap."""


class FaultKind(enum.Enum):
    """What kind of device fault a driver reports."""

    PROTECTIVE_STOP = "protective_stop"
    """The arm's controller stopped the motion (force or safety limit); needs an unlock."""
    EMERGENCY_STOP = "emergency_stop"
    """The emergency stop is pressed or a safety input tripped."""
    CONNECTION_LOST = "connection_lost"
    """The connection to the device dropped or could not be made."""
    TIMEOUT = "timeout"
    """The device did not answer in time."""
    DEVICE_ERROR = "device_error"
    """The device reports an error of its own (e.g. the gripper's FLT register)."""
    STALLED = "stalled"
    """The device delivers no fresh data (a camera whose latest frame is too old)."""


@dataclass(frozen=True)
class DeviceFault:
    """A fault a hardware driver reports; the safety layer stops the arm on any of them.

    Attributes:
        device: which device ("arm", "gripper", "camera").
        kind: what happened.
        message: human-readable detail for logs and ``feedback_message``.

    """

    device: str
    kind: FaultKind
    message: str


class DeviceFaultError(RuntimeError):
    """Raised by a call that cannot return a value because its device is faulted (e.g. ``capture``)."""

    def __init__(self, fault: DeviceFault) -> None:
        super().__init__(f"{fault.device}: {fault.kind.value}: {fault.message}")
        self.fault = fault


@dataclass(frozen=True)
class MotionState:
    """Progress of the most recent motion command.

    Attributes:
        active: a motion is in progress.
        reached: the last motion ended at its target within tolerance.
        error: why the last motion failed or was refused (``MotionError.NONE`` otherwise).
        message: human-readable detail for logs and ``feedback_message``.
    """

    active: bool
    reached: bool
    error: MotionError = MotionError.NONE
    message: str = ""


@runtime_checkable
class Camera(Protocol):
    """An RGB-D camera with known pose (eye-in-hand: the pose follows the arm)."""

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the aligned colour and depth images."""
        ...

    def capture(self) -> RGBDFrame:
        """Return the latest aligned RGB-D frame with its camera pose in the world frame.

        Raises:
            DeviceFaultError: the camera is faulted (stalled, unplugged): see :meth:`fault`.

        """
        ...

    def fault(self) -> DeviceFault | None:
        """Return the camera's current fault, or None (simulation: always None)."""
        ...


@runtime_checkable
class Arm(Protocol):
    """A 6-DoF arm with a tool centre point (TCP) and a wrist camera."""

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration: the camera optical frame in the TCP frame."""
        ...

    def joint_state(self) -> JointState:
        """Current joint positions and velocities."""
        ...

    def tcp_pose(self) -> Mat4:
        """``T_world_tcp`` now."""
        ...

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        """Joint positions that put the TCP at ``T_world_tcp``, or None if unreachable."""
        ...

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Start a jerk-limited point-to-point motion to joint positions; returns the start state."""
        ...

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Start a motion of the TCP to a pose (joint-space, or a straight Cartesian line if ``linear``)."""
        ...

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Command a TCP twist in the world frame until the next command (view motion).

        Returns a state with ``error`` set when the command would leave the joint limits or the
        workspace; in that case the arm does not move along the offending direction.
        """
        ...

    def motion_state(self) -> MotionState:
        """Progress of the most recent command."""
        ...

    def stop(self) -> None:
        """Stop any motion now (decelerating within the joint limits)."""
        ...

    def fault(self) -> DeviceFault | None:
        """Return the arm's current fault (protective stop, e-stop, lost connection), or None."""
        ...


@runtime_checkable
class Gripper(Protocol):
    """A parallel-jaw gripper (Robotiq 2F-85-like: 0 to 85 mm stroke)."""

    @property
    def max_width_m(self) -> float:
        """Largest opening (m)."""
        ...

    def open(self, width_m: float | None = None) -> None:
        """Start opening to ``width_m`` (fully when None)."""
        ...

    def close(self, force_n: float) -> None:
        """Start closing with a force limit (N)."""
        ...

    def width_m(self) -> float:
        """Current opening between the fingertips (m)."""
        ...

    def is_moving(self) -> bool:
        """Whether the fingers are still moving."""
        ...

    def object_held(self) -> bool:
        """Whether the fingers stopped on something (the 2F-85's object-detection status)."""
        ...

    def fault(self) -> DeviceFault | None:
        """Return the gripper's current fault (device error, lost connection, timeout), or None."""
        ...


@runtime_checkable
class World(Protocol):
    """Everything a run talks to: the robot's devices and the clock."""

    @property
    def arm(self) -> Arm:
        """The arm."""
        ...

    @property
    def gripper(self) -> Gripper:
        """The gripper."""
        ...

    @property
    def camera(self) -> Camera:
        """The wrist camera."""
        ...

    def now_s(self) -> float:
        """The run's clock: sim time in simulation, wall time on hardware."""
        ...

    def step(self, dt_s: float) -> None:
        """Advance the world by ``dt_s`` (simulation: physics; hardware: sleep until then)."""
        ...

    def close(self) -> None:
        """Leave the robot safe (stopped, gripper idle) and release the connection."""
        ...
