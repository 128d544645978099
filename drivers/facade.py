"""What a leaf is handed: a view of the world with exactly the members of :mod:`drivers.protocols`.

A simulated world holds more than a real robot offers (the PyBullet client, the camera's ground-truth
segmentation buffer, the referee behind a refereed world). :func:`device_view` wraps any
:class:`drivers.protocols.World` in :class:`WorldView`, whose arm, gripper and camera are views too:
each has the protocol's members and nothing else, so a leaf cannot reach past the protocol by attribute
access (the views have ``__slots__`` and no ``__getattr__``). Leaves never advance or close the world:
the runner owns the clock and the world, so :meth:`WorldView.step` and :meth:`WorldView.close` refuse.

This is an API boundary, not a sandbox: Python's introspection can always reach further, and review
keeps leaves from doing so.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import Arm, Camera, DeviceFault, Gripper, MotionState, World
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, JointState, RGBDFrame


class ArmView:
    """The members of :class:`drivers.protocols.Arm`, delegated."""

    __slots__ = ("_arm",)

    def __init__(self, arm: Arm) -> None:
        self._arm = arm

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration: the camera optical frame in the TCP frame."""
        return np.array(self._arm.T_tcp_camera, dtype=float)

    def joint_state(self) -> JointState:
        """Return the current joint positions and velocities."""
        return self._arm.joint_state()

    def tcp_pose(self) -> Mat4:
        """``T_world_tcp`` now."""
        return self._arm.tcp_pose()

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        """Joint positions that put the TCP at ``T_world_tcp``, or None if unreachable."""
        return self._arm.solve_ik(T_world_tcp)

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Start a point-to-point motion to joint positions."""
        return self._arm.move_to_joints(q_target)

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Start a motion of the TCP to a pose."""
        return self._arm.move_to_pose(T_world_tcp, linear=linear)

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Command a TCP twist in the world frame until the next command."""
        return self._arm.command_velocity(v_world_mps, w_world_radps)

    def motion_state(self) -> MotionState:
        """Progress of the most recent command."""
        return self._arm.motion_state()

    def stop(self) -> None:
        """Stop any motion now."""
        self._arm.stop()

    def fault(self) -> DeviceFault | None:
        """Return the arm's current fault, or None."""
        return self._arm.fault()


class GripperView:
    """The members of :class:`drivers.protocols.Gripper`, delegated."""

    __slots__ = ("_gripper",)

    def __init__(self, gripper: Gripper) -> None:
        self._gripper = gripper

    @property
    def max_width_m(self) -> float:
        """Largest opening (m)."""
        return float(self._gripper.max_width_m)

    def open(self, width_m: float | None = None) -> None:
        """Start opening to ``width_m`` (fully when None)."""
        self._gripper.open(width_m)

    def close(self, force_n: float) -> None:
        """Start closing with a force limit (N)."""
        self._gripper.close(force_n)

    def width_m(self) -> float:
        """Return the current opening between the fingertips (m)."""
        return self._gripper.width_m()

    def is_moving(self) -> bool:
        """Whether the fingers are still moving."""
        return self._gripper.is_moving()

    def object_held(self) -> bool:
        """Whether the fingers stopped on something."""
        return self._gripper.object_held()

    def fault(self) -> DeviceFault | None:
        """Return the gripper's current fault, or None."""
        return self._gripper.fault()


class CameraView:
    """The members of :class:`drivers.protocols.Camera`, delegated."""

    __slots__ = ("_camera",)

    def __init__(self, camera: Camera) -> None:
        self._camera = camera

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the aligned colour and depth images."""
        return self._camera.intrinsics

    def capture(self) -> RGBDFrame:
        """Return the latest aligned RGB-D frame with its camera pose."""
        return self._camera.capture()

    def fault(self) -> DeviceFault | None:
        """Return the camera's current fault, or None."""
        return self._camera.fault()


class WorldView:
    """The members of :class:`drivers.protocols.World` as a leaf may use them.

    Attributes:
        arm: the arm's view.
        gripper: the gripper's view.
        camera: the camera's view.

    """

    __slots__ = ("_world", "arm", "camera", "gripper")

    def __init__(self, world: World) -> None:
        self._world = world
        self.arm: Arm = ArmView(world.arm)
        self.gripper: Gripper = GripperView(world.gripper)
        self.camera: Camera = CameraView(world.camera)

    def now_s(self) -> float:
        """Return the world's clock (leaves use the run's clock from ``setup`` first)."""
        return self._world.now_s()

    def step(self, dt_s: float) -> None:
        """Refused: the runner alone advances the world."""
        raise RuntimeError("leaves never step the world: the runner owns the clock")

    def close(self) -> None:
        """Refused: the runner alone closes the world."""
        raise RuntimeError("leaves never close the world: the runner does when the run ends")


def device_view(world: World | WorldView | None) -> WorldView | None:
    """Wrap ``world`` in the leaf's view (None stays None; a view is returned as it is)."""
    if world is None or isinstance(world, WorldView):
        return world
    return WorldView(world)
