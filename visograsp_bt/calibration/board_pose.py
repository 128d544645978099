"""The board pose in one image: solvePnP on the detected ChArUco corners with the camera intrinsics.

:class:`~visograsp_bt.core.types.CameraIntrinsics` follow the project's pixel convention (pixel ``(u, v)``
covers ``[u, u+1) x [v, v+1)``, as ``core.types.backproject_pixels`` lifts it); OpenCV puts pixel centres
at integers, so its camera matrix has the principal point half a pixel lower (:func:`opencv_camera_matrix`).
Images are taken as undistorted (the intrinsics carry no distortion model).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from visograsp_bt.calibration.charuco import CharucoDetection
from visograsp_bt.core.transforms import Mat4, make_transform
from visograsp_bt.core.types import CameraIntrinsics

PIXEL_CENTRE_PX = 0.5
"""Where the project's pixel convention puts a pixel's centre (OpenCV: 0)."""


def opencv_camera_matrix(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Return the 3x3 camera matrix in OpenCV's pixel convention."""
    K = intrinsics.K.copy()
    K[0, 2] -= PIXEL_CENTRE_PX
    K[1, 2] -= PIXEL_CENTRE_PX
    return K


@dataclass(frozen=True)
class BoardPoseSettings:
    """Acceptance of a board pose.

    Attributes:
        min_corners: fewest chessboard corners for a pose (a few more than the 4 PnP needs, for stability).
        max_reprojection_px: largest RMS reprojection error accepted (px); above it the detection is
            wrong or the intrinsics do not fit the image.

    """

    min_corners: int = 8
    max_reprojection_px: float = 2.0


@dataclass(frozen=True)
class BoardPose:
    """The board seen in one image.

    Attributes:
        T_camera_board: board frame in the camera optical frame.
        reprojection_rms_px: RMS distance of the corners from their reprojection (px).
        corners: chessboard corners used.

    """

    T_camera_board: Mat4
    reprojection_rms_px: float
    corners: int


def estimate_board_pose(
    detection: CharucoDetection,
    intrinsics: CameraIntrinsics,
    *,
    settings: BoardPoseSettings | None = None,
) -> BoardPose | str:
    """Board pose from the detected corners, or the reason there is none.

    IPPE (the planar-target PnP solution) gives the start, Levenberg-Marquardt refines it on all corners.

    Returns:
        The pose, or a sentence saying why it was rejected (too few corners, bad reprojection).

    """
    settings = settings or BoardPoseSettings()
    n = len(detection.ids)
    if n < settings.min_corners:
        return f"{n} board corners seen, need {settings.min_corners}"
    K = opencv_camera_matrix(intrinsics)
    obj = detection.object_points_board.astype(np.float64)
    img = detection.image_points_px.astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return "solvePnP found no board pose"
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, axis=1))))
    if rms > settings.max_reprojection_px:
        return f"board reprojection error {rms:.2f} px exceeds {settings.max_reprojection_px} px"
    R, _ = cv2.Rodrigues(rvec)
    T_camera_board = make_transform(R, tvec.reshape(3))
    if T_camera_board[2, 3] <= 0.0:
        return "board pose behind the camera"
    return BoardPose(T_camera_board, rms, n)
