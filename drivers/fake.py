"""A fake :class:`drivers.protocols.World` for tests and benchmarks: records commands, no physics."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import DeviceFault, MotionError, MotionState
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, JointState, RGBDFrame
from visograsp_bt.core.views import view_on_sphere

FAKE_IMAGE_SIZE = (64, 48)
"""Width, height of the fake camera's images (small: tests stay fast)."""

FAKE_DEPTH_M = 0.4


class FakeArm:
    """Arm that reaches every target instantly and counts ``stop`` calls; ``injected_fault`` is its fault."""

    def __init__(self) -> None:
        self.T_tcp_camera: Mat4 = np.eye(4)
        self.injected_fault: DeviceFault | None = None
        self._tcp: Mat4 = np.eye(4)
        self.stops = 0
        self.commands: list[str] = []

    def joint_state(self) -> JointState:
        return JointState(np.zeros(6))

    def tcp_pose(self) -> Mat4:
        return self._tcp.copy()

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        return np.zeros(6)

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        self.commands.append("move_to_joints")
        return MotionState(active=False, reached=True)

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        self.commands.append("move_to_pose")
        self._tcp = np.asarray(T_world_tcp, dtype=float).copy()
        return MotionState(active=False, reached=True)

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        self.commands.append("command_velocity")
        return MotionState(active=True, reached=False)

    def motion_state(self) -> MotionState:
        return MotionState(active=False, reached=True, error=MotionError.NONE)

    def stop(self) -> None:
        self.stops += 1

    def fault(self) -> DeviceFault | None:
        """Return ``injected_fault`` (None unless a test sets it)."""
        return self.injected_fault


class FakeGripper:
    """Gripper that opens and closes instantly; ``holds`` says what ``object_held`` reports."""

    max_width_m = 0.085

    def __init__(self, holds: bool = False) -> None:
        self.holds = holds
        self._width = self.max_width_m
        self.injected_fault: DeviceFault | None = None

    def open(self, width_m: float | None = None) -> None:
        self._width = self.max_width_m if width_m is None else width_m

    def close(self, force_n: float) -> None:
        self._width = 0.03 if self.holds else 0.0

    def width_m(self) -> float:
        return self._width

    def is_moving(self) -> bool:
        return False

    def object_held(self) -> bool:
        return self.holds and self._width > 0.0

    def fault(self) -> DeviceFault | None:
        """Return ``injected_fault`` (None unless a test sets it)."""
        return self.injected_fault


class FakeCamera:
    """Camera returning a flat grey frame at a fixed depth from the initial view."""

    def __init__(self, world: FakeWorld, image_size: tuple[int, int] = FAKE_IMAGE_SIZE) -> None:
        self._world = world
        self._size = image_size
        self.intrinsics = CameraIntrinsics.femto_mega(*image_size)
        self.seq = 0
        self.injected_fault: DeviceFault | None = None

    def fault(self) -> DeviceFault | None:
        """Return ``injected_fault`` (None unless a test sets it)."""
        return self.injected_fault

    def capture(self) -> RGBDFrame:
        w, h = self._size
        self.seq += 1
        return RGBDFrame(
            color=np.full((h, w, 3), 128, dtype=np.uint8),
            depth_m=np.full((h, w), FAKE_DEPTH_M, dtype=np.float32),
            intrinsics=self.intrinsics,
            T_world_camera=view_on_sphere((0.0, 0.0, 0.0), FAKE_DEPTH_M, 45.0, 180.0),
            stamp_s=self._world.now_s(),
            seq=self.seq,
        )


class FakeWorld:
    """World with a sim clock that moves only in :meth:`step`; records every step and ``close``.

    Args:
        start_s: clock at construction (s).
        image_size: camera image width, height (px).
    """

    def __init__(self, start_s: float = 0.0, image_size: tuple[int, int] = FAKE_IMAGE_SIZE) -> None:
        self.arm = FakeArm()
        self.gripper = FakeGripper()
        self.camera = FakeCamera(self, image_size)
        self._t = start_s
        self.steps: list[float] = []
        self.closed = False

    def now_s(self) -> float:
        return self._t

    def step(self, dt_s: float) -> None:
        self.steps.append(dt_s)
        self._t += dt_s

    def close(self) -> None:
        self.closed = True
