"""McapRecorder: fake blackboard data in; read back with mcap + mcap_protobuf: topics, counts, sim times."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from py_trees.common import Status

from drivers.fake import FakeWorld
from visograsp_bt.core.types import GraspSet, OrientedBox, SceneObject
from visograsp_bt.executive.foxglove_layout import LAYOUT_FILE, layout_json
from visograsp_bt.executive.observers import TickInfo
from visograsp_bt.executive.recorder import McapRecorder, RecorderParams
from visograsp_bt.executive.sim_recording import SimTruthRecorder

TICKS = 6
PERIOD_S = 0.1
START_S = 2.0
NUM_BINS = 19


def fake_blackboard(i: int, world: FakeWorld, rng: np.random.Generator) -> dict[str, Any]:
    n = 5
    grasps = GraspSet(
        contacts=rng.normal(size=(n, 3)) * 0.05,
        baseline_mu=np.tile([0.0, 1.0, 0.0], (n, 1)),
        kappa=np.linspace(5.0, 40.0, n),
        approach_scores=rng.uniform(0, 1, (n, NUM_BINS)),
        widths=np.full(n, 0.04),
        quality=np.linspace(0.1, 0.9, n),
    )
    box = OrientedBox(np.array([0.0, 0.0, 0.05]), np.eye(3), np.array([0.06, 0.06, 0.1]))
    objects = [SceneObject(7, "red cup", "red", "plain", "", box, np.zeros((0, 3)))]
    written: dict[str, Any] = {"frame": world.camera.capture(), "fused_grasps": grasps, "q_best": 0.9}
    if i % 2 == 0:
        written |= {
            "objects": objects,
            "target_id": 7,
            "camera_path": rng.normal(size=(i + 2, 3)),
            "field_samples": rng.normal(size=(4, 6)),
        }
    if i == 3:
        written["vlm_log"] = [
            {"question": "what hides the target?", "answer": "red cup"},
            {"question": "removal order?", "answer": ["red cup"]},
        ]
    return written


def record(directory: Path, image_period_s: float = 0.0) -> None:
    world = FakeWorld(start_s=START_S)
    rng = np.random.default_rng(0)
    params = RecorderParams(image_period_s=image_period_s, cloud_period_s=0.0)
    recorder = McapRecorder(directory, params, thresholds={"q_max": 0.5, "kappa_max": 30.0})
    for i in range(TICKS):
        written = fake_blackboard(i, world, rng)
        info = TickInfo(i + 1, world.now_s(), 1.0, Status.RUNNING, "Root", (), {}, (), written, written)
        recorder.on_tick(info)
        world.step(PERIOD_S)
    recorder.close()
    recorder.close()  # idempotent


def test_recording_reads_back_with_sim_log_times(tmp_path: Path) -> None:
    record(tmp_path)
    with (tmp_path / "run.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        topic_of = {c.id: c.topic for c in summary.channels.values()}
        counts = {topic_of[i]: n for i, n in summary.statistics.channel_message_counts.items()}
        times: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
    assert counts == {
        "/camera/color": TICKS,
        "/camera/depth": TICKS,
        "/camera/calibration": 1,
        "/camera/points": TICKS,
        "/camera/annotations": TICKS,
        "/tf": TICKS,
        "/grasps": TICKS,
        "/grasps/stats": TICKS,
        "/objects": 3,
        "/vnbv/camera_path": 3,
        "/vnbv/field": 3,
        "/vlm": 2,
        "/log": 3,  # the branch "Root" once, two VLM questions
        "/tree/state": TICKS,
        "/bt/scalars": TICKS,
    }
    sim_ns = [round((START_S + i * PERIOD_S) * 1e9) for i in range(TICKS)]
    assert times["/camera/color"] == sim_ns and times["/tree/state"] == sim_ns
    assert times["/objects"] == sim_ns[::2] and times["/vlm"] == [sim_ns[3]] * 2


def test_decoded_messages_carry_the_data(tmp_path: Path) -> None:
    record(tmp_path)
    with (tmp_path / "run.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {}
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/camera/color", "/camera/depth", "/objects", "/grasps", "/camera/points"]
        ):
            decoded.setdefault(channel.topic, msg)
    color, depth = decoded["/camera/color"], decoded["/camera/depth"]
    assert color.format == "jpeg"
    image = cv2.imdecode(np.frombuffer(color.data, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (48, 64, 3) and abs(int(image.mean()) - 128) <= 2
    assert (depth.width, depth.height) == (64, 48)
    assert depth.encoding == "16UC1" and np.all(np.frombuffer(depth.data, "<u2") == 400)  # mm
    assert color.timestamp.seconds == int(START_S) and color.timestamp.nanos == 0
    entity = decoded["/objects"].entities[0]
    assert entity.id == "object/7" and "red cup" in entity.texts[0].text and len(entity.cubes) == 1
    arrows = decoded["/grasps"].entities[0].arrows
    assert len(arrows) == 5 and arrows[0].color.g > arrows[-1].color.g  # sorted best first, greener
    cloud = decoded["/camera/points"]
    assert cloud.point_stride == 16 and len(cloud.data) == 16 * (64 // 4) * (48 // 4)


def test_json_channels_hold_tree_state_and_vlm(tmp_path: Path) -> None:
    record(tmp_path)
    with (tmp_path / "run.mcap").open("rb") as f:
        messages = [
            (c.topic, json.loads(m.data))
            for _, c, m in make_reader(f).iter_messages(
                topics=["/tree/state", "/vlm", "/bt/scalars", "/grasps/stats"]
            )
        ]
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for topic, data in messages:
        by_topic.setdefault(topic, []).append(data)
    assert by_topic["/tree/state"][0]["tip"] == "Root" and by_topic["/tree/state"][-1]["tick"] == TICKS
    assert [m["answer"] for m in by_topic["/vlm"]] == ["red cup", ["red cup"]]
    assert by_topic["/bt/scalars"][0]["q_best"] == 0.9
    stats = by_topic["/grasps/stats"][0]
    assert stats["count"] == 5 and stats["best_q"] == 0.9 and stats["best_kappa"] == 40.0
    assert stats["q_max"] == 0.5 and stats["kappa_max"] == 30.0  # the thresholds, for the plots


def test_frame_period_thins_images_but_not_transforms(tmp_path: Path) -> None:
    record(tmp_path, image_period_s=0.25)
    with (tmp_path / "run.mcap").open("rb") as f:
        times: dict[str, list[int]] = {}
        for _, channel, message in make_reader(f).iter_messages(topics=["/camera/color", "/tf"]):
            times.setdefault(channel.topic, []).append(message.log_time)
    sim_ns = [round((START_S + i * PERIOD_S) * 1e9) for i in range(TICKS)]
    # Expect: images at t = 2.0 and 2.3 (the first tick >= 0.25 s later); 2.4 and 2.5 are too soon after 2.3
    assert times["/camera/color"] == [sim_ns[0], sim_ns[3]]
    assert times["/tf"] == sim_ns


def test_shipped_layout_is_current_and_names_recorded_topics(tmp_path: Path) -> None:
    assert LAYOUT_FILE.read_text(encoding="utf-8") == layout_json()
    recorder = McapRecorder(tmp_path)
    SimTruthRecorder(recorder, referee=None, supervisor=None)  # type: ignore[arg-type]  # registers /sim/
    declared = set(recorder.topics)
    recorder.close()
    referenced = {m.split(".")[0] for m in re.findall(r'"(/[a-z_/]+(?:\.[a-z_]+)?)"', layout_json())}
    assert {"/robot/model", "/camera/annotations", "/log", "/sim/objects"} <= referenced <= declared
    # Expect: the plotted fields are those the recorder writes
    fields = {m for m in re.findall(r'"/[a-z_/]+\.([a-z_]+)"', layout_json())}
    assert fields <= {"best_q", "q_max", "best_kappa", "kappa_max", "width_m", "force_n", "status", "held"}
    assert '"/sim/objects":{"visible":false}' in layout_json().replace(" ", "")
