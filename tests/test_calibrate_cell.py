"""``visograsp calibrate hand-eye --cell`` against the fake URCap server, rtde modules and camera SDK."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from fake_camera_sdks import FakeDevice
from fake_rtde import FakeRobot
from test_robot_cmd import _activate, _cell, device, robot, server  # noqa: F401 (fixtures)
from urcap_server import FakeUrcapServer

from visograsp_bt.cli import main


def test_cell_run_connects_and_refuses_when_the_board_is_not_in_view(
    tmp_path: Path,
    server: FakeUrcapServer,  # noqa: F811
    robot: FakeRobot,  # noqa: F811
    device: FakeDevice,  # noqa: F811
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Through CellWorld and SafeArm to the first image: no board seen, exit 2, nothing moved or written."""
    _activate(server)
    cell = _cell(tmp_path, server.port, hand_eye=False)
    out = tmp_path / "new_hand_eye.yaml"
    argv = [
        "calibrate",
        "hand-eye",
        "--cell",
        str(cell),
        "--out",
        str(out),
        "--mount-xyz-mm",
        "0",
        "75",
        "-80",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "does not see the board from the start pose" in err and "Traceback" not in err
    assert not out.exists()
    assert not any(name in ("moveJ", "moveL", "speedL") for name, _ in robot.calls)


def test_cell_run_needs_a_target_file_and_a_rough_mount(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without --out or the cell's hand_eye, or without any mount for planned views, it exits 2 up front."""
    cell = _cell(tmp_path, 1, hand_eye=False)
    assert main(["calibrate", "hand-eye", "--cell", str(cell)]) == 2
    assert "field 'hand_eye' is not set: pass --out FILE" in capsys.readouterr().err
    assert main(["calibrate", "hand-eye", "--cell", str(cell), "--out", str(tmp_path / "he.yaml")]) == 2
    assert "planned views need the camera mount roughly" in capsys.readouterr().err
    data = yaml.safe_load(cell.read_text())
    data["hand_eye"] = "he.yaml"
    (tmp_path / "he.yaml").write_text("old")
    cell.write_text(yaml.safe_dump(data))
    assert main(["calibrate", "hand-eye", "--cell", str(cell), "--manual"]) == 2
    assert "he.yaml: exists; pass --overwrite" in capsys.readouterr().err
    assert (tmp_path / "he.yaml").read_text() == "old"
