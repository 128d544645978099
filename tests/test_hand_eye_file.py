"""The hand-eye transform file: round trip, refusal to overwrite, malformed files named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visograsp_bt.cell.hand_eye import HandEyeCalibration, load_hand_eye, save_hand_eye
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.errors import UserInputError


def _calibration() -> HandEyeCalibration:
    R = Rotation.from_euler("xyz", [3.0, -170.0, 91.0], degrees=True).as_matrix()
    return HandEyeCalibration(
        T_flange_camera=make_transform(R, [0.032, -0.071, 0.045]),
        method="park",
        poses=15,
        residual_mm=0.42,
        rotation_residual_deg=0.05,
        created="2026-12-17T04:10:00+00:00",
    )


def test_round_trip_keeps_the_transform(tmp_path: Path) -> None:
    path = tmp_path / "hand_eye.yaml"
    save_hand_eye(path, _calibration())
    loaded = load_hand_eye(path)
    assert np.allclose(loaded.T_flange_camera, _calibration().T_flange_camera, atol=1e-8)
    assert (loaded.method, loaded.poses, loaded.residual_mm) == ("park", 15, 0.42)


def test_existing_file_is_not_overwritten_unless_asked(tmp_path: Path) -> None:
    path = tmp_path / "hand_eye.yaml"
    save_hand_eye(path, _calibration())
    with pytest.raises(UserInputError, match="exists"):
        save_hand_eye(path, _calibration())
    save_hand_eye(path, _calibration(), overwrite=True)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda t: t.replace("visograsp-hand-eye/1", "other/2"), "format"),
        (lambda t: t.replace("poses: 15", "poses: many"), "poses"),
        (lambda t: t.replace("residual_mm: 0.42", "residual_mm: .nan"), "residual_mm"),
        (lambda t: t.replace("- 0.032", "- [1, 2]", 1), "T_flange_camera"),
    ],
)
def test_malformed_fields_are_named(tmp_path: Path, edit: object, field: str) -> None:
    path = tmp_path / "hand_eye.yaml"
    save_hand_eye(path, _calibration())
    path.write_text(edit(path.read_text()))  # type: ignore[operator]
    with pytest.raises(UserInputError, match=field):
        load_hand_eye(path)


def test_a_non_rigid_matrix_is_refused(tmp_path: Path) -> None:
    calibration = _calibration()
    scaled = calibration.T_flange_camera.copy()
    scaled[:3, :3] *= 1.01
    path = tmp_path / "hand_eye.yaml"
    save_hand_eye(path, HandEyeCalibration(**{**calibration.__dict__, "T_flange_camera": scaled}))
    with pytest.raises(UserInputError, match="rigid"):
        load_hand_eye(path)
