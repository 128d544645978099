"""The hand-eye solve: ``cv2.calibrateHandEye`` with every method it offers, and the board's consistency.

Eye-in-hand: the board is fixed in the base frame, the camera rides on the tool. For pose ``i``,
``T_base_board = T_base_tool_i @ X @ T_camera_board_i`` with ``X = T_tool_camera`` unknown; each method
solves ``A X = X B`` from the relative motions. The residual of a solution is how well the board stays
put: the RMS distance of each pose's board origin from their mean (mm) and the RMS angle of each board
orientation from their chordal mean (deg).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from visograsp_bt.calibration.diversity import DiversityLimits, PoseDiversity, check_pose_diversity
from visograsp_bt.core.transforms import Mat3, Mat4, make_transform, rotation_angle_rad

HAND_EYE_METHODS: dict[str, int] = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
"""The solvers of ``cv2.calibrateHandEye`` (OpenCV 4.x) by the name written into the transform file."""


@dataclass(frozen=True)
class CalibrationSample:
    """One arm pose with the board seen from it.

    Attributes:
        T_base_tool: the tool pose the arm reported when the image was taken.
        T_camera_board: the board pose in that image.
        reprojection_rms_px: PnP reprojection error of the board (px).
        corners: board corners used.

    """

    T_base_tool: Mat4
    T_camera_board: Mat4
    reprojection_rms_px: float
    corners: int


@dataclass(frozen=True)
class BoardConsistency:
    """How well one hand-eye transform keeps the board still in the base frame.

    Attributes:
        position_rms_mm: RMS distance of the board origins from their mean (mm).
        rotation_rms_deg: RMS angle of the board orientations from their mean (deg).
        T_base_board: the mean board pose.

    """

    position_rms_mm: float
    rotation_rms_deg: float
    T_base_board: Mat4


@dataclass(frozen=True)
class MethodResult:
    """One solver's answer.

    Attributes:
        method: its name (a key of :data:`HAND_EYE_METHODS`).
        T_tool_camera: the camera optical frame in the tool frame.
        consistency: the board's consistency with it.

    """

    method: str
    T_tool_camera: Mat4
    consistency: BoardConsistency


@dataclass(frozen=True)
class HandEyeSolution:
    """Every method's answer and which is kept.

    Attributes:
        best: the method with the smallest board position residual.
        methods: all methods that returned a rigid transform, in :data:`HAND_EYE_METHODS` order.
        failed: methods that returned nothing usable.
        diversity: the pose set's rotation diversity.
        max_rotation_disagreement_deg: largest rotation difference between two methods (deg).
        max_translation_disagreement_mm: largest translation difference between two methods (mm).

    """

    best: MethodResult
    methods: tuple[MethodResult, ...]
    failed: tuple[str, ...]
    diversity: PoseDiversity
    max_rotation_disagreement_deg: float
    max_translation_disagreement_mm: float


def mean_rotation(rotations: Sequence[Mat3]) -> Mat3:
    """Chordal L2 mean of rotation matrices (the rotation nearest to their average)."""
    U, _, Vt = np.linalg.svd(np.sum(rotations, axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return np.asarray(U @ D @ Vt)


def board_consistency(samples: Sequence[CalibrationSample], T_tool_camera: Mat4) -> BoardConsistency:
    """Map the board into the base frame from every sample through ``T_tool_camera``, and its spread."""
    T_base_board = [s.T_base_tool @ T_tool_camera @ s.T_camera_board for s in samples]
    positions = np.array([T[:3, 3] for T in T_base_board])
    mean_p = positions.mean(axis=0)
    R_mean = mean_rotation([T[:3, :3] for T in T_base_board])
    angles = np.array([rotation_angle_rad(R_mean, T[:3, :3]) for T in T_base_board])
    return BoardConsistency(
        position_rms_mm=float(1000.0 * np.sqrt(np.mean(np.sum((positions - mean_p) ** 2, axis=1)))),
        rotation_rms_deg=float(np.degrees(np.sqrt(np.mean(angles**2)))),
        T_base_board=make_transform(R_mean, mean_p),
    )


def _is_rigid(T: Mat4) -> bool:
    R = T[:3, :3]
    return bool(np.all(np.isfinite(T)) and np.abs(R.T @ R - np.eye(3)).max() < 1e-6 and np.linalg.det(R) > 0)


def _solve_one(samples: Sequence[CalibrationSample], method: int) -> Mat4 | None:
    try:
        R, t = cv2.calibrateHandEye(
            [s.T_base_tool[:3, :3] for s in samples],
            [s.T_base_tool[:3, 3] for s in samples],
            [s.T_camera_board[:3, :3] for s in samples],
            [s.T_camera_board[:3, 3] for s in samples],
            method=method,
        )
    except cv2.error:
        return None
    # Re-orthonormalise the 3x3 (some methods return it through quaternions in float32 precision).
    T = make_transform(mean_rotation([np.asarray(R, dtype=float)]), np.asarray(t, dtype=float).reshape(3))
    return T if _is_rigid(T) else None


def solve_hand_eye(
    samples: Sequence[CalibrationSample], *, limits: DiversityLimits | None = None
) -> HandEyeSolution:
    """Solve ``T_tool_camera`` with every method; keep the one whose board stays stillest.

    Raises:
        DegeneratePoseSetError: too few poses or too little rotation diversity (the message says what to add).
        ValueError: no method returned a rigid transform.

    """
    diversity = check_pose_diversity([s.T_base_tool for s in samples], limits=limits)
    results, failed = [], []
    for name, flag in HAND_EYE_METHODS.items():
        T = _solve_one(samples, flag)
        if T is None:
            failed.append(name)
        else:
            results.append(MethodResult(name, T, board_consistency(samples, T)))
    if not results:
        raise ValueError("no cv2.calibrateHandEye method returned a rigid transform")
    best = min(results, key=lambda r: r.consistency.position_rms_mm)
    rot, trans = 0.0, 0.0
    for i, a in enumerate(results):
        for b in results[i + 1 :]:
            rot = max(rot, np.degrees(rotation_angle_rad(a.T_tool_camera[:3, :3], b.T_tool_camera[:3, :3])))
            trans = max(
                trans, 1000.0 * float(np.linalg.norm(a.T_tool_camera[:3, 3] - b.T_tool_camera[:3, 3]))
            )
    return HandEyeSolution(best, tuple(results), tuple(failed), diversity, float(rot), float(trans))
