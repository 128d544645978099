"""``visograsp robot check`` and ``CellWorld`` against fakes: URCap server, rtde modules, camera SDK."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from fake_camera_sdks import FakeDevice, orbbec_module
from fake_rtde import FakeRobot, fake_modules
from urcap_server import FakeUrcapServer

from drivers.cell_world import CellWorld
from drivers.protocols import MotionError, World
from drivers.robotiq.gripper import Activation, RobotiqConfig, RobotiqGripper
from drivers.robotiq.urcap import UrcapClient
from visograsp_bt.cell.hand_eye import HandEyeCalibration, save_hand_eye
from visograsp_bt.cell.schema import load_cell
from visograsp_bt.cli import main
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.errors import UserInputError

EXAMPLE = Path(__file__).resolve().parents[1] / "cells" / "example.yaml"


@pytest.fixture
def server() -> Iterator[FakeUrcapServer]:
    with FakeUrcapServer() as s:
        yield s


@pytest.fixture
def robot(monkeypatch: pytest.MonkeyPatch) -> FakeRobot:
    fake = FakeRobot()
    fake.offset = (-0.75, 0.0, 0.3)  # puts the toy TCP over the example cell's table
    control, receive = fake_modules(fake)
    monkeypatch.setitem(sys.modules, "rtde_control", control)
    monkeypatch.setitem(sys.modules, "rtde_receive", receive)
    return fake


@pytest.fixture
def device(monkeypatch: pytest.MonkeyPatch) -> FakeDevice:
    fake = FakeDevice(width=64, height=48)
    monkeypatch.setitem(sys.modules, "pyorbbecsdk", orbbec_module(fake))
    return fake


def _cell(tmp_path: Path, port: int, *, hand_eye: bool = True) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["robot"]["host"] = "127.0.0.1"
    data["gripper"]["port"] = port
    data["camera"].update(width=64, height=48)
    if hand_eye:
        T = make_transform(t=[0.0, 0.08, 0.1])
        save_hand_eye(
            tmp_path / "he.yaml", HandEyeCalibration(T, "park", 10, 0.4, 0.1, "2026-12-17T04:00:00Z")
        )
        data["hand_eye"] = "he.yaml"
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _activate(server: FakeUrcapServer) -> None:
    client = UrcapClient("127.0.0.1", server.port)
    client.connect()
    gripper = RobotiqGripper(client, RobotiqConfig())
    gripper.start_activation()
    deadline = time.monotonic() + 3.0
    while gripper.poll_activation() is not Activation.ACTIVE:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    client.close()


def test_check_reports_every_device(
    tmp_path: Path,
    server: FakeUrcapServer,
    robot: FakeRobot,
    device: FakeDevice,
    capsys: pytest.CaptureFixture[str],
) -> None:
    robot.q = np.radians([0.0, -68.8, 91.7, -112.9, -90.0, 0.0])
    assert main(["robot", "check", "--cell", str(_cell(tmp_path, server.port)), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True and "park" in report["hand_eye"]["status"]
    arm, gripper, camera = (report["devices"][k] for k in ("arm", "gripper", "camera"))
    assert arm["ok"] and arm["joints_deg"] == pytest.approx([0.0, -68.8, 91.7, -112.9, -90.0, 0.0])
    assert gripper["ok"] and gripper["activated"] is False and "not activated" in gripper["problem"]
    assert camera["ok"] and camera["image"] == "64x48" and camera["median_depth_m"] == 0.5
    assert not any(name in ("moveJ", "moveL", "speedL") for name, _ in robot.calls)
    assert not any(r.startswith("SET") for r in server.requests)  # a check moves nothing


def test_check_fails_when_a_device_is_missing_or_faulted(
    tmp_path: Path,
    server: FakeUrcapServer,
    robot: FakeRobot,
    device: FakeDevice,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    cell = str(_cell(tmp_path, server.port, hand_eye=False))
    robot.safety_mode = 3
    assert main(["robot", "check", "--cell", cell]) == 1
    out = capsys.readouterr().out
    assert "arm      FAIL protective_stop" in out and "camera   OK" in out and "not calibrated yet" in out
    robot.safety_mode = 1
    monkeypatch.setitem(sys.modules, "pyorbbecsdk", None)
    assert main(["robot", "check", "--cell", cell]) == 1
    assert "pyorbbecsdk2" in capsys.readouterr().out
    server.shutdown()
    assert main(["robot", "check", "--cell", cell, "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert "cannot connect" in report["devices"]["gripper"]["problem"] and report["devices"]["arm"]["ok"]


def test_bad_cell_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["camera"]["model"] = "kinect"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["robot", "check", "--cell", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "field 'camera.model'" in err
    data["camera"]["model"] = "realsense"
    data["hand_eye"] = "missing.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["robot", "check", "--cell", str(path)]) == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_cell_world_dry_run_sends_no_motion(
    tmp_path: Path, server: FakeUrcapServer, robot: FakeRobot, device: FakeDevice
) -> None:
    loaded = load_cell(_cell(tmp_path, server.port))
    with pytest.raises(RuntimeError, match="not activated"):
        CellWorld.connect(loaded)
    _activate(server)
    robot.q = np.radians(loaded.cell.joints.home_deg)
    world = CellWorld.connect(loaded, dry_run=True)
    try:
        assert isinstance(world, World)
        sets_before = [r for r in server.requests if r.startswith("SET")]
        state = world.arm.move_to_joints(np.radians(loaded.cell.joints.start_view_deg))
        assert state.error is MotionError.NONE and "dry run" in state.message
        world.gripper.close(40.0)
        world.gripper.open()
        assert not any(name in ("moveJ", "moveL", "speedL") for name, _ in robot.calls)
        assert [r for r in server.requests if r.startswith("SET")] == sets_before
        frame = world.camera.capture()
        assert np.allclose(frame.T_world_camera, world.ur.tcp_pose() @ loaded.T_tcp_camera())
    finally:
        world.close()
    assert ("stopJ", (loaded.cell.limits.max_joint_acceleration_radps2,)) in robot.calls


def test_cell_world_without_hand_eye_only_when_asked(
    tmp_path: Path, server: FakeUrcapServer, robot: FakeRobot, device: FakeDevice
) -> None:
    loaded = load_cell(_cell(tmp_path, server.port, hand_eye=False))
    _activate(server)
    with pytest.raises(UserInputError, match="'hand_eye' is not set"):
        CellWorld.connect(loaded)
    world = CellWorld.connect(loaded, require_hand_eye=False)
    try:
        assert np.allclose(world.camera.capture().T_world_camera, world.ur.tcp_pose())
    finally:
        world.close()


def test_cell_world_gripper_fault_stops_the_arm(
    tmp_path: Path, server: FakeUrcapServer, robot: FakeRobot, device: FakeDevice
) -> None:
    loaded = load_cell(_cell(tmp_path, server.port))
    _activate(server)
    robot.q = np.radians(loaded.cell.joints.home_deg)
    world = CellWorld.connect(loaded)
    try:
        server.inject_fault(0x0E)
        n = len(robot.calls)
        fault = world.safety.poll()
        assert fault is not None and fault.device == "gripper"
        assert ("stopJ", (loaded.cell.limits.max_joint_acceleration_radps2,)) in robot.calls[n:]
        assert (
            world.arm.move_to_joints(np.radians(loaded.cell.joints.home_deg)).error
            is MotionError.DRIVER_FAULT
        )
    finally:
        world.close()
