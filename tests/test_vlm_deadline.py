"""A stalled model server must not stall the robot loop: whole-call deadlines, off-thread calls, cancel.

The stalled server is real: a socket server on 127.0.0.1 that answers one byte a second (bounded).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard
from py_trees.common import Status

from behaviours.background import BackgroundCall, cancel_all
from behaviours.perception import UpdateObjectList
from drivers.fake import FakeWorld
from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
from visograsp_bt.perception.interfaces import ObjectDescription, OccluderAnswer, RemovalOrder
from visograsp_bt.perception.occlusion_reasoning import HeuristicReasoner
from visograsp_bt.perception.vlm_http import (
    HttpVLMConfig,
    OpenAICompatibleVLM,
    VLMCancelledError,
    VLMUnavailableError,
)

IMAGE = np.zeros((24, 32, 3), np.uint8)
TRICKLE_BYTES_MAX = 30
"""The trickling server stops after this many bytes (bounds the test even if the client never gives up)."""


class TrickleServer:
    """Accepts connections and answers each with a valid-looking HTTP response, one byte per ``period_s``."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self.connections = 0
        self.closed_early = threading.Event()
        self._sock = socket.create_server(("127.0.0.1", 0))
        self._stop = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    def _serve(self) -> None:
        self._sock.settimeout(0.05)
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return  # closed
            self.connections += 1
            threading.Thread(target=self._trickle, args=(conn,), daemon=True).start()

    def _trickle(self, conn: socket.socket) -> None:
        body = b'{"choices": [{"message": {"content": "{}"}}]}'
        reply = b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(body)
        with conn:
            conn.recv(65536)
            for i in range(min(TRICKLE_BYTES_MAX, len(reply + body))):
                try:
                    conn.sendall((reply + body)[i : i + 1])
                except OSError:
                    self.closed_early.set()  # the client gave up
                    return
                if self._stop.wait(self.period_s):
                    return

    def close(self) -> None:
        self._stop.set()
        time.sleep(0.1)  # let the accept loop see the flag
        self._sock.close()


@pytest.fixture
def trickle() -> Iterator[TrickleServer]:
    server = TrickleServer()
    yield server
    server.close()


class Reasoner:
    """Stands in for the heuristic reasoner as the fallback."""

    def describe(self, image: np.ndarray, target: str) -> list[ObjectDescription]:
        return []

    def find_occluder(self, image: np.ndarray, target: str, objects: Any) -> OccluderAnswer:
        return OccluderAnswer("mug", source="heuristic")

    def removal_order(self, image: np.ndarray, target: str, objects: Any) -> RemovalOrder:
        return RemovalOrder(("mug",), source="heuristic")


def make_vlm(port: int, fallback: Any = None, **overrides: Any) -> OpenAICompatibleVLM:
    settings: dict[str, Any] = {
        "base_url": f"http://127.0.0.1:{port}/v1",
        "timeout_s": 5.0,  # longer than the whole call may take: only the deadline can end it
        "call_deadline_s": 1.0,
        "max_retries": 2,
        "backoff_s": 0.01,
        "unavailable_cooldown_s": 0.0,
        **overrides,
    }
    return OpenAICompatibleVLM(HttpVLMConfig(**settings), fallback=fallback)


def test_a_trickling_server_cannot_hold_a_call_past_its_deadline(trickle: TrickleServer) -> None:
    vlm = make_vlm(trickle.port)
    t0 = time.monotonic()
    with pytest.raises(VLMUnavailableError, match="deadline"):
        vlm.describe(IMAGE, "mug")
    # Expect: about the 1 s deadline, although each byte arrives within the 5 s read timeout
    assert time.monotonic() - t0 < 2.0
    assert vlm.calls[-1].outcome == "error"
    assert trickle.closed_early.wait(2.0)  # the socket was shut down, not left to trickle on


def test_a_deadline_answer_goes_to_the_fallback_and_is_tagged(
    trickle: TrickleServer, caplog: pytest.LogCaptureFixture
) -> None:
    vlm = make_vlm(trickle.port, fallback=Reasoner())
    with caplog.at_level(logging.WARNING, logger="visograsp_bt.perception.vlm_http"):
        answer = vlm.find_occluder(IMAGE, "red cup", [_known("mug")])
    assert answer.occluder_label == "mug" and answer.source.startswith("fallback: ")
    assert "deadline" in answer.source
    assert vlm.calls[-1].outcome == "fallback"
    assert any("answered by the fallback Reasoner" in r.getMessage() for r in caplog.records)


def test_cancel_aborts_a_running_call_at_once(trickle: TrickleServer) -> None:
    vlm = make_vlm(trickle.port, call_deadline_s=60.0)
    call: BackgroundCall[Any] = BackgroundCall(lambda: vlm.describe(IMAGE, "mug"), blocking=False)
    _wait_for(lambda: trickle.connections >= 1, 2.0)
    t0 = time.monotonic()
    call.cancel()
    _wait_for(call.done, 1.0)
    assert time.monotonic() - t0 < 1.0
    with pytest.raises(VLMCancelledError):
        call.result()
    _wait_for(lambda: bool(vlm.calls), 1.0)
    assert vlm.calls[-1].outcome == "cancelled"


def test_shutdown_cancels_every_live_call(trickle: TrickleServer) -> None:
    vlm = make_vlm(trickle.port, call_deadline_s=60.0)
    running: BackgroundCall[Any] = BackgroundCall(lambda: vlm.describe(IMAGE, "mug"), blocking=False)
    queued: BackgroundCall[Any] = BackgroundCall(lambda: vlm.describe(IMAGE, "cup"), blocking=False)
    _wait_for(lambda: trickle.connections >= 1, 2.0)
    assert cancel_all() == 2
    _wait_for(lambda: running.done() and queued.done(), 1.0)
    assert trickle.connections == 1  # the queued question was never sent


class _VlmOnlyAmov3D:
    """The part of Amov3D that asks the VLM for descriptions."""

    def __init__(self, vlm: OpenAICompatibleVLM) -> None:
        self.vlm = vlm

    def update(self, frame: Any, target: str) -> Any:
        return self.vlm.describe(frame.color, target)


def test_the_description_question_runs_off_the_tick_thread(trickle: TrickleServer) -> None:
    Blackboard.storage.clear()
    Blackboard.set("/frame", _Frame())
    Blackboard.set("/target_label", "mug")
    leaf = UpdateObjectList("AMOV3D")
    leaf.setup(world=FakeWorld(), amov3d=_VlmOnlyAmov3D(make_vlm(trickle.port, call_deadline_s=60.0)),
               vlm_blocking=False)
    t0 = time.monotonic()
    statuses = [leaf.tick_once() or leaf.status for _ in range(3)]
    # Expect: three RUNNING ticks, each returning at once while the server trickles
    assert statuses == [Status.RUNNING] * 3
    assert time.monotonic() - t0 < 0.5
    leaf.shutdown()
    _wait_for(lambda: leaf._call is not None and leaf._call.done(), 1.0)
    Blackboard.clear()


def test_http_vlm_in_simulation_falls_back_to_the_heuristic_reasoner() -> None:
    def segmentation() -> Any:
        raise AssertionError("the fallback must not read the segmentation buffer")

    amov3d = build_amov3d(
        PerceptionConfig(vlm="http", http_vlm={"base_url": "http://127.0.0.1:9/v1"}),
        segmentation_source=segmentation,
    )
    assert isinstance(amov3d.vlm._fallback, HeuristicReasoner)  # type: ignore[attr-defined]


class _Frame:
    color = IMAGE


def _known(label: str) -> Any:
    from visograsp_bt.perception.interfaces import KnownObject

    return KnownObject(label, "blue", (0.1, 0.0, 0.05), (0.09, 0.09, 0.1), 0.1, 400)


def _wait_for(condition: Any, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, "condition not met in time"
        time.sleep(0.01)
