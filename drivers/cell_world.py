"""``CellWorld``: the robot cell of a cell file behind :class:`drivers.protocols.World`.

It connects the UR arm (``drivers.ur``), the 2F-85 (``drivers.robotiq``) and the wrist camera
(``drivers.cameras``) with the cell's frames and limits, and puts the safety layer in front of the arm:
``world.arm`` is a :class:`~drivers.safety.SafeArm` that watches the gripper and the camera too, so any
device fault stops the arm first. With ``dry_run`` the arm and gripper log what they would send and
send no motion (state is still read). The run's clock is the wall clock (monotonic, from connection).
Connecting moves nothing: the gripper must already be activated (``visograsp gripper ... activate``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from drivers.cameras.femto import FemtoMegaSource
from drivers.cameras.realsense import RealSenseSource
from drivers.cameras.streaming import RgbdSource, StreamingCamera
from drivers.protocols import Arm, Camera, Gripper
from drivers.robotiq.gripper import RobotiqConfig, RobotiqGripper, WidthCalibration
from drivers.robotiq.urcap import UrcapClient
from drivers.safety import DryRunGripper, SafeArm, safety_limits_from_cell
from drivers.ur.arm import UrArm, UrArmConfig
from visograsp_bt.cell.schema import Cell, LoadedCell
from visograsp_bt.core.transforms import Mat4

FIRST_FRAME_TIMEOUT_S = 5.0
"""How long connecting waits for the camera's first frame (s)."""


def ur_config(cell: Cell, T_tcp_camera: Mat4) -> UrArmConfig:
    """Return the UR adapter's settings from a cell: frames, payload, and the cell's speed caps as speeds."""
    lim = cell.limits
    return UrArmConfig(
        host=cell.robot.host,
        T_world_base=cell.T_world_base(),
        T_flange_tcp=cell.robot.T_flange_tcp.matrix(),
        T_tcp_camera=T_tcp_camera,
        payload_kg=cell.robot.payload.mass_kg,
        payload_cog_m=(cell.robot.payload.cog_m[0], cell.robot.payload.cog_m[1], cell.robot.payload.cog_m[2]),
        joint_speed_radps=lim.max_joint_speed_radps,
        joint_acceleration_radps2=lim.max_joint_acceleration_radps2,
        tcp_speed_mps=lim.max_tcp_speed_mps,
        tcp_acceleration_mps2=lim.max_tcp_acceleration_mps2,
        watchdog_hz=cell.robot.watchdog_hz,
    )


def robotiq_config(cell: Cell) -> RobotiqConfig:
    """Return the gripper driver's settings from a cell."""
    c = cell.gripper.calibration
    calibration = WidthCalibration(c.open_position, c.closed_position, c.open_width_m, c.closed_width_m)
    return RobotiqConfig(calibration=calibration, speed=cell.gripper.speed)


def camera_source(cell: Cell, *, sdk: Any = None) -> RgbdSource:
    """Open the cell's camera stream (Femto Mega or RealSense) with its serial and resolution."""
    c = cell.camera
    if c.model == "femto_mega":
        return FemtoMegaSource(c.serial, c.width, c.height, c.fps, sdk=sdk)
    return RealSenseSource(c.serial, c.width, c.height, c.fps, sdk=sdk)


class CellWorld:
    """The hardware world of one cell; satisfies :class:`drivers.protocols.World`.

    Use :meth:`connect`. ``arm`` is ``safety``, the safety layer over ``ur``, the raw UR adapter;
    the executive calls ``safety.poll()`` once a tick so a fault stops the arm even between commands.
    """

    def __init__(
        self, ur: UrArm, arm: SafeArm, gripper: Gripper, raw_gripper: RobotiqGripper, camera: StreamingCamera
    ) -> None:
        self.ur, self.safety, self.stream = ur, arm, camera
        self.arm: Arm = arm
        self.gripper: Gripper = gripper
        self.camera: Camera = camera
        self._raw_gripper = raw_gripper
        self._t0 = time.monotonic()

    @classmethod
    def connect(
        cls,
        loaded: LoadedCell,
        *,
        dry_run: bool = False,
        require_hand_eye: bool = True,
        rtde_control: Any = None,
        rtde_receive: Any = None,
        camera_sdk: Any = None,
    ) -> CellWorld:
        """Connect every device of the cell; nothing moves.

        Args:
            loaded: the validated cell file (its hand-eye file is required).
            dry_run: log arm and gripper commands instead of sending them.
            require_hand_eye: refuse a cell without a hand-eye file; False (for the hand-eye
                calibration itself) takes the identity when the cell names none or the named file does
                not exist yet, so ``camera.capture()`` poses are TCP poses then.
            rtde_control: the ``rtde_control`` module (tests pass a fake).
            rtde_receive: the ``rtde_receive`` module (tests pass a fake).
            camera_sdk: the camera SDK module (tests pass a fake).

        Raises:
            UserInputError: the cell names no hand-eye file (``require_hand_eye``), or it is invalid.
            DriverUnavailableError: an SDK of the ``robot`` extra is missing.
            UrcapError: the gripper URCap does not answer.
            RuntimeError: the arm or camera does not answer, or the gripper is not activated.

        """
        cell = loaded.cell
        hand_eye = loaded.hand_eye_path()
        calibrated = require_hand_eye or (hand_eye is not None and hand_eye.exists())
        T_tcp_camera = loaded.T_tcp_camera() if calibrated else np.eye(4)
        client = UrcapClient(cell.gripper_host, cell.gripper.port)
        client.connect()
        gripper = RobotiqGripper(client, robotiq_config(cell))
        if not gripper.status().activated:
            client.close()
            raise RuntimeError(
                f"the gripper at {cell.gripper_host} is not activated: run "
                f"'visograsp gripper --host {cell.gripper_host} activate' first"
            )
        ur = UrArm.connect(
            ur_config(cell, T_tcp_camera), rtde_control=rtde_control, rtde_receive=rtde_receive
        )
        try:
            camera = StreamingCamera(
                camera_source(cell, sdk=camera_sdk),
                pose=lambda: ur.tcp_pose() @ T_tcp_camera,
                max_frame_age_s=cell.camera.max_frame_age_s,
            )
        except Exception:
            ur.close()
            client.close()
            raise
        if not camera.wait_for_frame(FIRST_FRAME_TIMEOUT_S):
            camera.close()
            ur.close()
            client.close()
            raise RuntimeError(
                f"the {cell.camera.model} camera sent no frame within {FIRST_FRAME_TIMEOUT_S} s"
            )
        front: Gripper = DryRunGripper(gripper) if dry_run else gripper
        arm = SafeArm(
            ur,
            safety_limits_from_cell(cell),
            watch=(gripper, camera),
            forward_kinematics=ur.forward_kinematics,
            dry_run=dry_run,
        )
        return cls(ur, arm, front, gripper, camera)

    def now_s(self) -> float:
        """Return the wall-clock time since connecting (s)."""
        return time.monotonic() - self._t0

    def step(self, dt_s: float) -> None:
        """Sleep ``dt_s``: on hardware the world moves by itself."""
        time.sleep(max(0.0, dt_s))

    def close(self) -> None:
        """Stop the arm, then release the camera, the arm and the gripper connection."""
        self.arm.stop()
        self.stream.close()
        self.ur.close()
        self._raw_gripper.close_connection()
