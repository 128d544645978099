"""The hand-eye transform file: where the wrist camera sits on the flange (eye-in-hand calibration).

Written by ``visograsp calibrate hand-eye`` and named by the cell file. YAML, one mapping::

    format: visograsp-hand-eye/1
    T_flange_camera:            # 4x4, maps points in the camera optical frame into the flange frame (m)
      - [r00, r01, r02, tx]
      - [r10, r11, r12, ty]
      - [r20, r21, r22, tz]
      - [0, 0, 0, 1]
    method: park                # the cv2.calibrateHandEye method whose result this is
    poses: 15                   # arm poses used
    residual_mm: 0.4            # board consistency in the base frame over all poses (RMS, mm)
    rotation_residual_deg: 0.05
    created: "2026-12-17T04:10:00+00:00"

The flange frame (not the TCP) is stored so that a changed TCP offset in the cell file does not
invalidate the calibration: ``T_tcp_camera = invert(T_flange_tcp) @ T_flange_camera``.
Bad files raise :class:`~visograsp_bt.errors.UserInputError` naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.errors import UserInputError

FORMAT_TAG = "visograsp-hand-eye/1"
"""Value of the file's ``format`` field."""

ORTHONORMAL_TOLERANCE = 1e-6
"""Largest |R^T R - I| entry accepted for the rotation part (rounding of 9-digit decimals)."""


@dataclass(frozen=True)
class HandEyeCalibration:
    """One eye-in-hand calibration result.

    Attributes:
        T_flange_camera: camera optical frame in the flange frame (4x4, metres).
        method: name of the solver that produced it (e.g. ``park``, ``tsai``).
        poses: number of arm poses the solve used.
        residual_mm: RMS spread of the board origin in the base frame over all poses (mm).
        rotation_residual_deg: RMS spread of the board orientation in the base frame (deg).
        created: ISO-8601 time of the calibration.
    """

    T_flange_camera: Mat4
    method: str
    poses: int
    residual_mm: float
    rotation_residual_deg: float
    created: str


def save_hand_eye(path: Path, calibration: HandEyeCalibration, *, overwrite: bool = False) -> None:
    """Write ``calibration`` to ``path``; an existing file is kept unless ``overwrite``.

    Raises:
        UserInputError: the file exists and ``overwrite`` is false, or its folder is not writable.
    """
    if path.exists() and not overwrite:
        raise UserInputError(f"{path}: exists; pass --overwrite to replace the hand-eye calibration")
    document = {
        "format": FORMAT_TAG,
        "T_flange_camera": [[float(f"{v:.9g}") for v in row] for row in calibration.T_flange_camera],
        "method": calibration.method,
        "poses": int(calibration.poses),
        "residual_mm": float(calibration.residual_mm),
        "rotation_residual_deg": float(calibration.rotation_residual_deg),
        "created": calibration.created,
    }
    try:
        path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    except OSError as exc:
        raise UserInputError(f"{path}: cannot write the hand-eye calibration ({exc.strerror})") from exc


def load_hand_eye(path: Path) -> HandEyeCalibration:
    """Read and validate a hand-eye transform file.

    Raises:
        UserInputError: missing or unreadable file, wrong format tag, a missing or malformed field,
            a matrix that is not a rigid transform.
    """
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserInputError(f"{path}: cannot read the hand-eye calibration ({exc.strerror})") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise UserInputError(f"{path}: not a YAML hand-eye calibration file ({exc})") from exc
    if not isinstance(document, dict):
        raise UserInputError(f"{path}: expected a mapping with 'format' and 'T_flange_camera'")
    if document.get("format") != FORMAT_TAG:
        raise UserInputError(f"{path}: field 'format' must be '{FORMAT_TAG}', got {document.get('format')!r}")
    return HandEyeCalibration(
        T_flange_camera=_rigid_transform(path, document.get("T_flange_camera")),
        method=_field(path, document, "method", str),
        poses=_field(path, document, "poses", int),
        residual_mm=_finite(path, document, "residual_mm"),
        rotation_residual_deg=_finite(path, document, "rotation_residual_deg"),
        created=_field(path, document, "created", str),
    )


def _field(path: Path, document: dict[str, Any], name: str, kind: type) -> Any:
    value = document.get(name)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise UserInputError(f"{path}: field '{name}' must be a {kind.__name__}, got {value!r}")
    return value


def _finite(path: Path, document: dict[str, Any], name: str) -> float:
    value = document.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise UserInputError(f"{path}: field '{name}' must be a finite number, got {value!r}")
    return float(value)


def _rigid_transform(path: Path, value: Any) -> Mat4:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise UserInputError(f"{path}: field 'T_flange_camera' must be a 4x4 matrix of finite numbers")
    R = T[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > ORTHONORMAL_TOLERANCE
        or np.linalg.det(R) < 0.0
        or np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > 0.0
    ):
        raise UserInputError(
            f"{path}: field 'T_flange_camera' is not a rigid transform (rotation not orthonormal "
            "with determinant +1, or last row not [0, 0, 0, 1])"
        )
    return T
