"""The simulated cell for hand-eye calibration: the arm, a ChArUco board on the table, a wrist camera.

The camera's true mount differs from the drawings by a seeded error that only the checker learns.

The camera renders from ``T_world_tcp @ T_tcp_camera_true`` (TCP from the measured joints) and reports,
like a real driver configured with the drawings, ``T_world_camera = T_world_tcp @ T_tcp_camera_nominal``.
A sensor pixel integrates light over its area while TinyRenderer samples a point: each image is the
``supersample x supersample`` box average of a finer render (edges get the grey levels a real camera
gives them instead of stair steps). Image noise is Gaussian in grey levels, per pixel and channel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from drivers.protocols import Arm, Camera, DeviceFault, Gripper
from drivers.pybullet.charuco_board import BoardPlateSettings, add_charuco_board, board_on_table
from drivers.pybullet.objects import ContactSettings, ShapeSettings, create_table
from drivers.pybullet.rendering import RenderSettings, render
from drivers.pybullet.robot import T_TCP_CAMERA
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.calibration.charuco import CharucoBoardSpec
from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import CameraIntrinsics, RGBDFrame


@dataclass(frozen=True)
class SimCalibrationSettings:
    """The simulated calibration cell.

    Attributes:
        width_px: image width.
        height_px: image height.
        supersample: render this many times finer per axis and box-average (1: plain point sampling).
        noise_sigma: standard deviation of the image noise (grey levels of 0..255).
        mount_error_mm: distance of the true camera position from the drawings (mm).
        mount_error_deg: rotation of the true camera orientation from the drawings (deg).
        board: the board's layout.
        board_center_world: where the board's centre lies on the table (m).
        board_yaw_deg: the board's x axis from world +x (deg).
        plate: the plate's look.

    """

    width_px: int = 640
    height_px: int = 480
    supersample: int = 2
    noise_sigma: float = 0.0
    mount_error_mm: float = 5.0
    mount_error_deg: float = 2.0
    board: CharucoBoardSpec = field(default_factory=CharucoBoardSpec)
    board_center_world: tuple[float, float] = (0.0, 0.0)
    board_yaw_deg: float = 0.0
    plate: BoardPlateSettings = field(default_factory=BoardPlateSettings)


def mount_error(rng: np.random.Generator, *, distance_mm: float, angle_deg: float) -> Mat4:
    """Draw a rigid offset of the given size in a random direction about a random axis."""
    axis, direction = rng.normal(size=3), rng.normal(size=3)
    R = Rotation.from_rotvec(np.radians(angle_deg) * axis / np.linalg.norm(axis)).as_matrix()
    return make_transform(R, distance_mm / 1000.0 * direction / np.linalg.norm(direction))


class TrueMountCamera:
    """Wrist camera on its true mount; satisfies :class:`drivers.protocols.Camera`."""

    def __init__(
        self,
        world: SimWorld,
        T_tcp_camera_true: Mat4,
        *,
        settings: SimCalibrationSettings,
        rng: np.random.Generator,
    ) -> None:
        """Attach to the simulated arm (its TCP pose) with the true mount and the image settings."""
        self._world = world
        self._T_tcp_camera_true = T_tcp_camera_true.copy()
        self._settings = settings
        self._rng = rng
        self._intrinsics = CameraIntrinsics.femto_mega(settings.width_px, settings.height_px)
        self._fine = self._intrinsics.scaled(
            settings.width_px * settings.supersample, settings.height_px * settings.supersample
        )
        self._render = RenderSettings(renderer="tiny")
        self._seq = 0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the images (exact: the simulated lens has no distortion)."""
        return self._intrinsics

    def fault(self) -> DeviceFault | None:
        """Return None: the simulated camera never stalls."""
        return None

    def capture(self) -> RGBDFrame:
        """Render, box-average, add noise; the reported pose uses the nominal mount."""
        T_world_tcp = self._world.arm.tcp_pose()
        color, depth_m, _ = render(
            self._world.client_id, T_world_tcp @ self._T_tcp_camera_true, self._fine, self._render
        )
        s, H, W = self._settings.supersample, self._settings.height_px, self._settings.width_px
        image = color.reshape(H, s, W, s, 3).mean(axis=(1, 3))
        if self._settings.noise_sigma > 0.0:
            image = image + self._rng.normal(0.0, self._settings.noise_sigma, image.shape)
        self._seq += 1
        return RGBDFrame(
            np.clip(np.round(image), 0, 255).astype(np.uint8),
            np.ascontiguousarray(depth_m[s // 2 :: s, s // 2 :: s]),
            self._intrinsics,
            T_world_tcp @ self._world.arm.T_tcp_camera,
            self._world.now_s(),
            self._seq,
        )


@dataclass(frozen=True)
class CalibrationTruth:
    """What only the checker may read.

    Attributes:
        T_tcp_camera: the camera's true mount on the TCP.

    """

    T_tcp_camera: Mat4


class SimCalibrationCell:
    """The simulated world with the board and the true-mount camera.

    Satisfies :class:`drivers.protocols.World`.
    """

    def __init__(self, settings: SimCalibrationSettings, seed: int) -> None:
        """Build the cell; the true mount is drawn from ``seed`` and kept in :attr:`truth` for the checker."""
        self._sim = SimWorld(SimWorldConfig(), seed=seed)
        rng = np.random.default_rng(seed)
        create_table(self._sim.client_id, contact=ContactSettings(), shape=ShapeSettings())
        add_charuco_board(
            self._sim.client_id,
            settings.board,
            board_on_table(
                settings.board,
                settings.board_center_world,
                settings.board_yaw_deg,
                thickness_m=settings.plate.thickness_m,
            ),
            settings=settings.plate,
        )
        T_true = T_TCP_CAMERA @ mount_error(
            rng, distance_mm=settings.mount_error_mm, angle_deg=settings.mount_error_deg
        )
        self.truth = CalibrationTruth(T_tcp_camera=T_true)
        self.arm: Arm = self._sim.arm
        self.gripper: Gripper = self._sim.gripper
        self.camera: Camera = TrueMountCamera(self._sim, T_true, settings=settings, rng=rng)

    def now_s(self) -> float:
        """Sim time (s)."""
        return self._sim.now_s()

    def step(self, dt_s: float) -> None:
        """Advance physics."""
        self._sim.step(dt_s)

    def teleport_to_joints(self, q: NDArray[np.float64]) -> None:
        """Put the arm at ``q`` at rest without simulating the motion (stands in for jogging it by hand)."""
        self._sim.teleport_to_joints(q)

    def close(self) -> None:
        """Disconnect from PyBullet."""
        self._sim.close()
