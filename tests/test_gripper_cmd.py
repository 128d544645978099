"""``visograsp gripper`` against the fake URCap server on 127.0.0.1."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
from urcap_server import FakeUrcapServer

from drivers.robotiq.gripper import WidthCalibration
from visograsp_bt.cli import main


@pytest.fixture
def server() -> Iterator[FakeUrcapServer]:
    with FakeUrcapServer() as s:
        yield s


def _run(server: FakeUrcapServer, *action: str) -> int:
    return main(["gripper", "--host", "127.0.0.1", "--port", str(server.port), "--timeout", "3", *action])


def test_activate_close_open_status(server: FakeUrcapServer, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(server, "status", "--json") == 0
    before = json.loads(capsys.readouterr().out)
    assert before["activated"] is False
    assert _run(server, "activate") == 0
    assert "gripper activated" in capsys.readouterr().out
    server.object_position = 150
    assert _run(server, "close", "--force", "50") == 0
    capsys.readouterr()
    assert _run(server, "status", "--json") == 0
    status = json.loads(capsys.readouterr().out)
    assert status["activated"] is True and status["position"] == 150
    assert status["object_detected"] is True and status["fault"] == 0
    assert set(status) >= {"activated", "position", "object_detected", "fault"}
    assert _run(server, "open", "--width", "0.05") == 0
    assert "object none" in capsys.readouterr().out
    assert server.finger_position() == WidthCalibration().position_for(0.05) == 93


def test_fault_and_unreachable_gripper_exit_1(
    server: FakeUrcapServer, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run(server, "activate") == 0
    capsys.readouterr()
    server.inject_fault(0x0E)
    assert _run(server, "status", "--json") == 1
    assert json.loads(capsys.readouterr().out)["fault"] == 0x0E
    port = server.port
    server.shutdown()
    assert main(["gripper", "--host", "127.0.0.1", "--port", str(port), "status"]) == 1
    assert "cannot connect" in capsys.readouterr().err


def test_bad_arguments_exit_2(server: FakeUrcapServer) -> None:
    for bad in (["--port", "0"], ["--timeout", "-1"]):
        with pytest.raises(SystemExit) as info:
            main(["gripper", "--host", "127.0.0.1", *bad, "status"])
        assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        _run(server, "open", "--width", "nan")
    assert info.value.code == 2
