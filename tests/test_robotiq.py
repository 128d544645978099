"""The Robotiq 2F-85 driver against a fake URCap socket server on 127.0.0.1 (tests/urcap_server.py)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
from urcap_server import FakeUrcapServer

from drivers.protocols import FaultKind, Gripper
from drivers.robotiq.gripper import (
    OBJ_STOPPED_CLOSING,
    Activation,
    RobotiqConfig,
    RobotiqGripper,
    WidthCalibration,
)
from drivers.robotiq.urcap import UrcapClient, UrcapError

POLL_S = 0.01
WAIT_LIMIT_S = 3.0


@pytest.fixture
def server() -> Iterator[FakeUrcapServer]:
    with FakeUrcapServer() as s:
        yield s


def _gripper(server: FakeUrcapServer, **config: object) -> RobotiqGripper:
    client = UrcapClient("127.0.0.1", server.port, timeout_s=0.3)
    client.connect()
    return RobotiqGripper(client, RobotiqConfig(**config))  # type: ignore[arg-type]


def _poll_until(condition: Callable[[], bool]) -> float:
    start = time.monotonic()
    while not condition():
        assert time.monotonic() - start < WAIT_LIMIT_S, "condition never met"
        time.sleep(POLL_S)
    return time.monotonic() - start


def _activated(server: FakeUrcapServer) -> RobotiqGripper:
    gripper = _gripper(server)
    gripper.start_activation()
    _poll_until(lambda: gripper.poll_activation() is Activation.ACTIVE)
    return gripper


def test_activation_is_reset_then_rising_edge_and_does_not_block(server: FakeUrcapServer) -> None:
    gripper = _gripper(server)
    assert isinstance(gripper, Gripper)
    t0 = time.monotonic()
    # Expect: RESETTING at once (ACT 0 sent), then ACTIVATING (ACT 1), then ACTIVE once STA reads 3
    assert gripper.start_activation() is Activation.RESETTING
    assert time.monotonic() - t0 < 0.1
    seen = [gripper.poll_activation()]

    def active() -> bool:
        seen.append(gripper.poll_activation())
        return seen[-1] is Activation.ACTIVE

    _poll_until(active)
    assert Activation.ACTIVATING in seen
    assert time.monotonic() - t0 >= server.activation_s
    sets = [r for r in server.requests if r.startswith("SET")]
    assert sets[0] == "SET ACT 0 ATR 0" and sets[1] == "SET ACT 1" and sets[2] == "SET GTO 1"
    assert gripper.status().activated
    # an activated gripper is not reset again
    assert _gripper(server).start_activation() is Activation.ACTIVE


def test_close_on_object_reports_held_and_width_from_position(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    server.object_position = 120
    gripper.close(force_n=60.0)
    assert gripper.is_moving()  # taken but not yet there: PRE lags, then OBJ 0
    _poll_until(lambda: not gripper.is_moving())
    assert gripper.object_held()
    status = gripper.status()
    assert status.position == 120 and status.object_status == OBJ_STOPPED_CLOSING and status.object_detected
    expected = WidthCalibration().width_m(120)
    assert gripper.width_m() == pytest.approx(expected) and 0.03 < expected < 0.05
    close_line = [r for r in server.requests if r.startswith("SET POS 255")][0]
    assert close_line == f"SET POS 255 SPE 128 FOR {RobotiqConfig().force_register(60.0)} GTO 1"
    # the object slips out: the fingers close on, the held signal clears
    server.object_position = None
    _poll_until(lambda: not gripper.is_moving())
    assert not gripper.object_held()
    assert gripper.width_m() == pytest.approx(0.0, abs=1e-9)


def test_open_to_width_goes_through_the_calibration(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    gripper.open(0.04)
    _poll_until(lambda: not gripper.is_moving())
    assert gripper.width_m() == pytest.approx(0.04, abs=0.0005)
    assert not gripper.object_held()
    gripper.open()
    _poll_until(lambda: not gripper.is_moving())
    assert gripper.width_m() == pytest.approx(gripper.max_width_m)


def test_calibration_round_trip_and_force_map() -> None:
    cal = WidthCalibration(open_position=3, closed_position=228, open_width_m=0.086, closed_width_m=0.001)
    for width in (0.001, 0.02, 0.05, 0.086):
        assert cal.width_m(cal.position_for(width)) == pytest.approx(width, abs=0.0004)
    assert cal.position_for(1.0) == 3 and cal.position_for(-1.0) == 228
    with pytest.raises(ValueError):
        WidthCalibration(open_position=200, closed_position=100)
    config = RobotiqConfig()
    assert config.force_register(0.0) == 0 and config.force_register(1000.0) == 255
    assert config.force_register(127.5) == 128


def test_gripper_fault_register_is_a_driver_fault(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    assert gripper.fault() is None
    server.inject_fault(0x0E)
    fault = gripper.fault()
    assert fault is not None and fault.kind is FaultKind.DEVICE_ERROR and "0x0E" in fault.message
    assert "overcurrent" in fault.message


def test_move_without_activation_faults_instead_of_waiting(server: FakeUrcapServer) -> None:
    gripper = _gripper(server, request_timeout_s=0.1)
    gripper.close(force_n=40.0)
    _poll_until(lambda: not gripper.is_moving())
    fault = gripper.fault()
    assert fault is not None
    assert "activat" in fault.message


def test_dropped_connection_is_a_fault_not_a_hang(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    width_before = gripper.width_m()
    server.drop()
    t0 = time.monotonic()
    assert gripper.width_m() == width_before  # last known value
    assert not gripper.is_moving() and not gripper.object_held()
    fault = gripper.fault()
    assert time.monotonic() - t0 < 1.0
    assert fault is not None and fault.kind is FaultKind.CONNECTION_LOST
    gripper.close(force_n=40.0)  # refused silently while faulted: nothing is sent
    assert gripper.reconnect() and gripper.fault() is None
    assert gripper.status().activated


def test_silent_controller_times_out(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    server.silent = True
    t0 = time.monotonic()
    gripper.open()
    fault = gripper.fault()
    assert 0.25 < time.monotonic() - t0 < 1.0
    assert fault is not None and fault.kind is FaultKind.TIMEOUT


def test_estop_answer_is_an_emergency_stop_fault(server: FakeUrcapServer) -> None:
    gripper = _activated(server)
    server.estop = True
    with pytest.raises(UrcapError) as info:
        gripper.status()
    assert info.value.kind is FaultKind.EMERGENCY_STOP
    fault = gripper.fault()
    assert fault is not None and fault.kind is FaultKind.EMERGENCY_STOP


def test_activation_timeout_fails_with_a_fault() -> None:
    with FakeUrcapServer(activation_s=5.0) as server:
        gripper = _gripper(server, activation_timeout_s=0.1)
        gripper.start_activation()
        _poll_until(lambda: gripper.poll_activation() is Activation.FAILED)
        fault = gripper.fault()
        assert fault is not None and fault.kind is FaultKind.TIMEOUT


def test_answers_without_newline_are_read_too() -> None:
    with FakeUrcapServer(get_line_end="") as server:
        gripper = _activated(server)
        assert gripper.status().activated


def test_connect_refused_is_connection_lost() -> None:
    with FakeUrcapServer() as server:
        port = server.port
    client = UrcapClient("127.0.0.1", port, timeout_s=0.2)
    with pytest.raises(UrcapError) as info:
        client.connect()
    assert info.value.kind is FaultKind.CONNECTION_LOST
