"""``--dry-run``: a :class:`drivers.protocols.World` that reads state and sends nothing that moves.

Every state read (joints, TCP pose, gripper width, camera frames, IK) passes through to the real
drivers; every command that would move the arm or the fingers is printed, one line each, and not
sent. A refused motion reports ``MotionError.STOPPED`` with the message ``dry run: not sent``, so the
tree goes on as after a motion that did not happen. ``stop`` is passed through: it only ever makes the
arm safer.

A minimal wrapper kept until the safety layer (``drivers/safety.py``, issue #15 part 1) offers a dry
run of its own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import Arm, Camera, Gripper, MotionError, MotionState, World
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import JointState

NOT_SENT = MotionState(active=False, reached=False, error=MotionError.STOPPED, message="dry run: not sent")
"""What a motion command returns in a dry run."""


def _fmt(values: NDArray[np.float64]) -> str:
    return str(np.round(np.asarray(values, dtype=float), 4).tolist())


class DryRunArm:
    """An arm whose motion commands are printed, not sent."""

    def __init__(self, arm: Arm, emit: Callable[[str], None]) -> None:
        self._arm, self._emit = arm, emit
        self._state: MotionState | None = None

    @property
    def T_tcp_camera(self) -> Mat4:
        """Hand-eye calibration: the camera optical frame in the TCP frame."""
        return self._arm.T_tcp_camera

    def joint_state(self) -> JointState:
        """Measured joint state (read from the arm)."""
        return self._arm.joint_state()

    def tcp_pose(self) -> Mat4:
        """Measured ``T_world_tcp``."""
        return self._arm.tcp_pose()

    def solve_ik(self, T_world_tcp: Mat4) -> NDArray[np.float64] | None:
        """IK of the real arm model (moves nothing)."""
        return self._arm.solve_ik(T_world_tcp)

    def move_to_joints(self, q_target: NDArray[np.float64]) -> MotionState:
        """Print the joint target; send nothing."""
        return self._not_sent(f"move_to_joints q={_fmt(q_target)}")

    def move_to_pose(self, T_world_tcp: Mat4, *, linear: bool = False) -> MotionState:
        """Print the TCP target; send nothing."""
        T = np.asarray(T_world_tcp, dtype=float)
        return self._not_sent(f"move_to_pose p={_fmt(T[:3, 3])} R={_fmt(T[:3, :3])} linear={linear}")

    def command_velocity(
        self, v_world_mps: NDArray[np.float64], w_world_radps: NDArray[np.float64]
    ) -> MotionState:
        """Print the twist; send nothing."""
        return self._not_sent(f"command_velocity v={_fmt(v_world_mps)} w={_fmt(w_world_radps)}")

    def motion_state(self) -> MotionState:
        """Return the refusal of the last command, or the arm's own state before any command."""
        return self._state if self._state is not None else self._arm.motion_state()

    def stop(self) -> None:
        """Stop the arm: passed through, since stopping never moves it."""
        self._emit("stop (sent)")
        self._arm.stop()

    def _not_sent(self, command: str) -> MotionState:
        self._emit(command)
        self._state = NOT_SENT
        return NOT_SENT


class DryRunGripper:
    """A gripper whose open/close commands are printed, not sent."""

    def __init__(self, gripper: Gripper, emit: Callable[[str], None]) -> None:
        self._gripper, self._emit = gripper, emit

    @property
    def max_width_m(self) -> float:
        """Largest opening (m)."""
        return self._gripper.max_width_m

    def open(self, width_m: float | None = None) -> None:
        """Print the command; send nothing."""
        self._emit(f"gripper open width_m={width_m}")

    def close(self, force_n: float) -> None:
        """Print the command; send nothing."""
        self._emit(f"gripper close force_n={force_n}")

    def width_m(self) -> float:
        """Measured opening (m)."""
        return self._gripper.width_m()

    def is_moving(self) -> bool:
        """Measured motion status."""
        return self._gripper.is_moving()

    def object_held(self) -> bool:
        """Measured object detection."""
        return self._gripper.object_held()


class DryRunWorld:
    """``world`` with its arm and gripper in dry-run mode; the camera and clock pass through.

    Args:
        world: the connected world.
        emit: receives one line per command that was not sent (the CLI prints it to stderr).

    """

    def __init__(self, world: World, emit: Callable[[str], None]) -> None:
        self._world = world
        self.arm: Arm = DryRunArm(world.arm, lambda line: emit(f"dry-run: {line}"))
        self.gripper: Gripper = DryRunGripper(world.gripper, lambda line: emit(f"dry-run: {line}"))
        self.camera: Camera = world.camera

    def now_s(self) -> float:
        """Return the world's clock."""
        return self._world.now_s()

    def step(self, dt_s: float) -> None:
        """Advance the world (simulation) or wait (hardware): nothing is commanded."""
        self._world.step(dt_s)

    def close(self) -> None:
        """Close the world."""
        self._world.close()
