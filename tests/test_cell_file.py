"""Cell files: the example validates, relative hand-eye files resolve, bad fields are named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from visograsp_bt.cell.hand_eye import HandEyeCalibration, save_hand_eye
from visograsp_bt.cell.schema import load_cell
from visograsp_bt.core.transforms import invert, make_transform
from visograsp_bt.errors import UserInputError

EXAMPLE = Path(__file__).resolve().parents[1] / "cells" / "example.yaml"


def _write(tmp_path: Path, **changes: object) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    for dotted, value in changes.items():
        *parents, leaf = dotted.split("__")
        node = data
        for key in parents:
            node = node[key]
        node[leaf] = value
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_example_cell_validates() -> None:
    loaded = load_cell(EXAMPLE)
    cell = loaded.cell
    assert cell.gripper_host == cell.robot.host and cell.gripper.port == 63352
    assert cell.camera.model == "femto_mega"
    lo, hi = cell.joint_limits_rad()
    assert np.all(lo < hi)
    T_world_base = cell.T_world_base()
    assert np.allclose(T_world_base @ cell.T_base_table.matrix(), np.eye(4))
    assert loaded.hand_eye_path() is None


def test_hand_eye_file_resolves_against_the_cell_folder(tmp_path: Path) -> None:
    T_flange_camera = make_transform(t=[0.03, -0.07, 0.05])
    calibration = HandEyeCalibration(T_flange_camera, "park", 12, 0.5, 0.1, "2026-12-17T04:00:00Z")
    save_hand_eye(tmp_path / "he.yaml", calibration)
    loaded = load_cell(_write(tmp_path, hand_eye="he.yaml"))
    assert loaded.hand_eye_path() == tmp_path / "he.yaml"
    expected = invert(loaded.cell.robot.T_flange_tcp.matrix()) @ T_flange_camera
    assert np.allclose(loaded.T_tcp_camera(), expected)
    assert np.allclose(loaded.T_tcp_camera()[:3, 3], [0.03, -0.07, 0.05 - 0.174])


def test_missing_hand_eye_is_named(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match="'hand_eye' is not set"):
        load_cell(EXAMPLE).T_tcp_camera()
    with pytest.raises(UserInputError, match="missing.yaml"):
        load_cell(_write(tmp_path, hand_eye="missing.yaml")).T_tcp_camera()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"robot__host": "not a host!"}, "field 'robot.host'"),
        ({"robot__speed": 3}, "field 'robot.speed': unknown field"),
        ({"camera__model": "kinect"}, "field 'camera.model'"),
        ({"gripper__port": 70000}, "field 'gripper.port'"),
        ({"robot__payload__mass_kg": float("nan")}, "field 'robot.payload.mass_kg'"),
        ({"workspace__min_m": [0.5, -0.45, 0.0]}, "field 'workspace.min_m'"),
        ({"limits__joint_min_deg": [-200.0, -180.0, -160.0, -360.0, -270.0]}, "field 'limits.joint_min_deg'"),
        ({"joints__home_deg": [0.0, 10.0, 91.7, -112.9, -90.0, 0.0]}, "field 'joints.home_deg'"),
        ({"gripper__calibration__open_position": 230}, "field 'gripper.calibration.open_position'"),
        ({"limits__max_tcp_speed_mps": 5.0}, "field 'limits.max_tcp_speed_mps'"),
    ],
)
def test_bad_fields_are_named_with_the_file(tmp_path: Path, changes: dict[str, object], message: str) -> None:
    path = _write(tmp_path, **changes)
    with pytest.raises(UserInputError) as info:
        load_cell(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)


def test_unreadable_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match="no such cell file"):
        load_cell(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [1, 2\n")
    with pytest.raises(UserInputError, match="not valid YAML"):
        load_cell(bad)
    bad.write_text("- a list\n")
    with pytest.raises(UserInputError, match="must be a mapping"):
        load_cell(bad)
