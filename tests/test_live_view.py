"""``--live``: a WebSocket client on 127.0.0.1 subscribes and receives; a stalled client costs nothing."""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status
from ws_client import FoxgloveClient, MessageData

from drivers.fake import FakeWorld
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.observers import TickInfo
from visograsp_bt.executive.recorder import LiveOptions, McapRecorder, RecorderParams

PERIOD_S = 0.1


def tick(recorder: McapRecorder, world: FakeWorld, i: int) -> float:
    """One tick with a fresh frame; returns the recorder's time for it (ms)."""
    written = {"frame": world.camera.capture(), "q_best": 0.1 * i}
    info = TickInfo(i + 1, world.now_s(), 1.0, Status.RUNNING, "Root/Seek", (), {}, (), written, written)
    t0 = time.perf_counter()
    recorder.on_tick(info)
    world.step(PERIOD_S)
    return (time.perf_counter() - t0) * 1e3


def advertised(client: FoxgloveClient, topics: set[str]) -> dict[str, int]:
    """Topic -> channel id, once every one of ``topics`` was advertised."""
    channels: dict[str, int] = {}
    while not topics <= set(channels):
        message = client.recv()
        if isinstance(message, dict) and message.get("op") == "advertise":
            channels |= {c["topic"]: int(c["id"]) for c in message["channels"]}
    return channels


def test_client_subscribes_and_receives_the_recorded_channels(tmp_path: Path) -> None:
    recorder = McapRecorder(tmp_path, RecorderParams(image_period_s=0.0), live=LiveOptions(port=0))
    world = FakeWorld()
    assert recorder.live_port
    client = FoxgloveClient("127.0.0.1", recorder.live_port)
    try:
        channels = advertised(client, {"/tree/state", "/camera/color", "/log"})
        client.send_json(
            {
                "op": "subscribe",
                "subscriptions": [
                    {"id": 1, "channelId": channels["/tree/state"]},
                    {"id": 2, "channelId": channels["/camera/color"]},
                ],
            }
        )
        received: list[MessageData] = []
        reader = threading.Thread(target=lambda: _collect(client, received, 6), daemon=True)
        reader.start()
        i = 0
        while reader.is_alive() and i < 200:  # the subscription takes effect after a moment
            tick(recorder, world, i)
            i += 1
            time.sleep(0.02)
        reader.join(timeout=5)
    finally:
        client.close()
        recorder.close()
    states = [json.loads(m.payload) for m in received if m.subscription_id == 1]
    images = [m for m in received if m.subscription_id == 2]
    assert len(states) >= 3 and images and all(m.payload for m in images)
    ticks = [s["tick"] for s in states]
    assert ticks == sorted(ticks) and all(s["tip"] == "Root/Seek" for s in states)
    # Expect: live messages carry the run's clock, as in the file
    assert all(
        m.log_time_ns == round(s["t_s"] * 1e9)
        for m, s in zip([m for m in received if m.subscription_id == 1], states, strict=True)
    )
    assert (tmp_path / "run.mcap").stat().st_size > 0  # recording at the same time


def _collect(client: FoxgloveClient, out: list[MessageData], wanted_states: int) -> None:
    while sum(1 for m in out if m.subscription_id == 1) < wanted_states:
        message = client.recv()
        if isinstance(message, MessageData):
            out.append(message)


def test_a_stalled_client_does_not_slow_the_tick() -> None:
    ticks = 150
    params = RecorderParams(image_period_s=0.0, cloud_period_s=0.0)

    def run(stalled: bool) -> list[float]:
        recorder = McapRecorder(None, params, live=LiveOptions(port=0))
        world = FakeWorld(image_size=(640, 480))
        client = None
        try:
            if stalled:
                assert recorder.live_port
                client = FoxgloveClient("127.0.0.1", recorder.live_port)
                channels = advertised(client, {"/camera/depth", "/camera/points", "/camera/color"})
                client.send_json(
                    {
                        "op": "subscribe",
                        "subscriptions": [
                            {"id": k, "channelId": channels[t]}
                            for k, t in enumerate(("/camera/depth", "/camera/points", "/camera/color"))
                        ],
                    }
                )
                time.sleep(0.5)  # subscribed; from now on the client reads nothing
            return [tick(recorder, world, i) for i in range(ticks)]
        finally:
            recorder.close()
            if client is not None:
                client.close()

    alone, stalled = run(False), run(True)
    # Expect: 150 ticks of 640x480 depth + cloud (about 2.5 MB each) fill any socket buffer within a few
    # ticks; the server drops the client's oldest messages instead of blocking the caller.
    assert np.median(stalled) < 2.0 * np.median(alone) + 5.0, (np.median(alone), np.median(stalled))
    assert max(stalled) < 1000.0


def test_a_busy_port_is_a_clear_error(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(UserInputError, match=f"--live: cannot serve on 127.0.0.1:{port}"):
            McapRecorder(tmp_path, live=LiveOptions(port=port))
        assert not (tmp_path / "run.mcap").exists()  # nothing left behind
