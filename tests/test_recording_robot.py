"""The recording of the robot: TF from joint state against PyBullet, the model, steady images, peek."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from py_trees.common import Status
from scipy.spatial.transform import Rotation

from drivers.fake import FakeWorld
from drivers.protocols import DeviceFault, DeviceFaultError, FaultKind
from drivers.pybullet.assets.ur10e_2f85 import ARM_JOINT_NAMES, FINGER_JOINTS, urdf_text
from drivers.pybullet.camera import SimCameraConfig
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import from_pos_quat
from visograsp_bt.executive.observers import TickInfo
from visograsp_bt.executive.recorder import McapRecorder, RecorderParams, RobotFeed
from visograsp_bt.executive.robot_model import RobotModel
from visograsp_bt.executive.sim_recording import sim_robot_feed

PERIOD_S = 0.1
TICKS = 10


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, np.ndarray]]]:
    """One second of a moving arm and a closing gripper, recorded with no frame from the tree.

    Returns the folder and, per tick, PyBullet's world pose of every link (the ground truth to compare with).
    """
    directory = tmp_path_factory.mktemp("rec")
    world = SimWorld(SimWorldConfig(), seed=0)
    try:
        names = {
            pb.getJointInfo(world.robot_body_id, j, physicsClientId=world.client_id)[12].decode(): j
            for j in range(pb.getNumJoints(world.robot_body_id, physicsClientId=world.client_id))
        }
        recorder = McapRecorder(directory, robot=sim_robot_feed(world), thresholds={"q_max": 0.5})
        world.arm.move_to_joints(
            world.arm.joint_state().positions + np.array([0.3, -0.2, 0.2, 0.1, 0.3, -0.4])
        )
        world.gripper.teleport(0.085)
        world.gripper.close(40.0)
        truth = []
        for i in range(TICKS):
            poses = {}
            for link, j in names.items():
                state = pb.getLinkState(
                    world.robot_body_id, j, computeForwardKinematics=True, physicsClientId=world.client_id
                )
                poses[link] = from_pos_quat(state[4], state[5])
            truth.append(poses)
            info = TickInfo(i + 1, world.now_s(), 1.0, Status.RUNNING, "Root/A", (), {}, (), {}, {})
            recorder.on_tick(info)
            world.step(PERIOD_S)
        recorder.close()
    finally:
        world.close()
    return directory, truth


def read(directory: Path) -> tuple[dict[str, list[Any]], dict[str, list[int]], list[Any]]:
    factory = DecoderFactory()
    with (directory / "run.mcap").open("rb") as f:
        reader = make_reader(f)
        messages: dict[str, list[Any]] = {}
        times: dict[str, list[int]] = {}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                decoder = factory.decoder_for(channel.message_encoding, schema)
                assert decoder is not None
                decoded = decoder(message.data)
            messages.setdefault(channel.topic, []).append(decoded)
            times.setdefault(channel.topic, []).append(message.log_time)
        attachments = list(reader.iter_attachments())
    return messages, times, attachments


def compose(transforms: Any) -> dict[str, np.ndarray]:
    edges = {}
    for tf in transforms:
        T = np.eye(4)
        r = tf.rotation
        T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
        assert tf.child_frame_id not in edges, f"{tf.child_frame_id} has two parents"
        edges[tf.child_frame_id] = (tf.parent_frame_id, T)
    poses = {"world": np.eye(4)}

    def pose(frame: str) -> np.ndarray:
        if frame not in poses:
            parent, T = edges[frame]
            poses[frame] = pose(parent) @ T
        return poses[frame]

    return {frame: pose(frame) for frame in edges}


def test_tf_every_tick_holds_every_link_where_pybullet_has_it(
    recording: tuple[Path, list[dict[str, np.ndarray]]],
) -> None:
    directory, truth = recording
    messages, times, _ = read(directory)
    assert len(messages["/tf"]) == TICKS
    links = set(RobotModel.from_urdf(urdf_text()).links)
    for tick, (message, true_poses) in enumerate(zip(messages["/tf"], truth, strict=True)):
        poses = compose(message.transforms)
        assert links <= set(poses), f"tick {tick}: missing {links - set(poses)}"
        for link, T_true in true_poses.items():
            # Expect: the URDF kinematics of the joint state agree with PyBullet; the fingers follow the
            # width (each finger at half of it), which PyBullet's two finger joints match to about a mm.
            tol = 2e-3 if "finger" in link else 1e-5
            assert np.abs(poses[link][:3, 3] - T_true[:3, 3]).max() < tol, (tick, link)
            assert np.abs(poses[link][:3, :3] - T_true[:3, :3]).max() < max(tol, 1e-5), (tick, link)


def test_robot_model_and_urdf_are_in_the_file(recording: tuple[Path, list[dict[str, np.ndarray]]]) -> None:
    directory, _ = recording
    messages, _, attachments = read(directory)
    model = RobotModel.from_urdf(urdf_text())
    entities = messages["/robot/model"][0].entities
    drawn = {e.frame_id for e in entities}
    assert drawn == {v.link for v in model.visuals} and all(e.frame_locked for e in entities)
    cylinders = [c for e in entities for c in e.cylinders]
    assert cylinders and all(c.top_scale == 1.0 and c.bottom_scale == 1.0 for c in cylinders)
    assert [a.name for a in attachments] == ["robot/ur10e_2f85.urdf"]
    assert attachments[0].data.decode() == model.urdf


def test_images_at_5_hz_without_tree_frames_and_gripper_state(
    recording: tuple[Path, list[dict[str, np.ndarray]]],
) -> None:
    directory, _ = recording
    messages, times, _ = read(directory)
    # Expect: every 0.2 s of run time from t = 0 (ticks 0, 2, 4, 6, 8), the cloud once a second
    assert times["/camera/color"] == [round(t * 1e9) for t in (0.0, 0.2, 0.4, 0.6, 0.8)]
    assert len(times["/camera/depth"]) == 5 and len(times["/camera/points"]) == 1
    assert messages["/camera/color"][0].frame_id == "camera_optical"
    gripper = messages["/robot/gripper"]
    assert len(gripper) == TICKS and gripper[0]["width_m"] > gripper[-1]["width_m"]  # closing
    assert {"width_m", "held", "moving", "force_n"} <= set(gripper[-1]) and gripper[-1]["force_n"] > 0


def test_peek_does_not_change_what_the_tree_captures() -> None:
    config = SimWorldConfig(camera=SimCameraConfig(depth_noise=True))
    plain, peeked = SimWorld(config, seed=3), SimWorld(config, seed=3)
    try:
        peeked.camera.peek()
        a, b = plain.camera.capture(), peeked.camera.capture()
        assert a.seq == b.seq == 1
        assert np.array_equal(a.depth_m, b.depth_m) and np.array_equal(a.color, b.color)
        assert np.array_equal(
            plain.camera.last_segmentation().instance_ids, peeked.camera.last_segmentation().instance_ids
        )
        seen = peeked.camera.peek()
        assert seen.seq == 1 and peeked.camera.last_segmentation().seq == 1
    finally:
        plain.close()
        peeked.close()


def test_params_refuse_negative_or_nan_periods() -> None:
    with pytest.raises(ValueError, match="image_period_s"):
        RecorderParams(image_period_s=-1.0)
    with pytest.raises(ValueError, match="flush_period_s"):
        RecorderParams(flush_period_s=float("nan"))


def test_faulted_devices_are_logged_and_the_recording_goes_on(tmp_path: Path) -> None:
    world = FakeWorld()
    fault = DeviceFault("camera", FaultKind.STALLED, "no frame for 0.5 s")

    def stalled_camera() -> Any:
        raise DeviceFaultError(fault)

    feed = RobotFeed(
        model=RobotModel.from_urdf(urdf_text()),
        T_world_base=np.eye(4),
        arm=world.arm,
        gripper=world.gripper,
        arm_joint_names=ARM_JOINT_NAMES,
        finger_joint_names=FINGER_JOINTS,
        tcp_link="tcp",
        camera_link="camera_optical",
        latest_frame=stalled_camera,
    )
    recorder = McapRecorder(tmp_path, robot=feed)
    world.arm.injected_fault = DeviceFault("arm", FaultKind.PROTECTIVE_STOP, "force limit")
    for i in range(4):
        recorder.on_tick(TickInfo(i + 1, world.now_s(), 1.0, Status.RUNNING, "Root", (), {}, (), {}, {}))
        world.step(PERIOD_S)
    recorder.close()
    messages, _, _ = read(tmp_path)
    errors = [m.message for m in messages["/log"] if m.level == 4]  # foxglove.Log ERROR
    # Expect: each fault logged once when it appears (the arm's every tick, the camera's when a frame is due)
    assert sorted(errors) == ["protective_stop: force limit", "stalled: no frame for 0.5 s"]
    assert len(messages["/tf"]) == 4 and "/camera/color" not in messages
