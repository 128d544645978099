"""``McapRecorder``: an observer writing ``DIR/run.mcap`` (Foxglove) and serving it live, on run time.

Leaves never write files: they put values on the blackboard under the well-known keys below, and the
recorder logs a key on the tick it is written (``TickInfo.written``), with ``log_time`` = run time in ns
(foxglove-sdk would default to the wall clock). With a :class:`RobotFeed` it also reads the robot, as a
person watching it would, without commanding anything: the joint state every tick (the TF tree of the
robot's URDF, computed from the joints like a real robot's state publisher), the gripper, and the
camera's latest frame whenever the tree did not capture one, so images cover the whole run, grasp
execution included. The same channels go to a foxglove-sdk WebSocket server when ``live`` is given.

=================  ============================  =====================================================
key                type                          topics
=================  ============================  =====================================================
``frame``          ``core.types.RGBDFrame``      /camera/color (CompressedImage, JPEG), /camera/depth
                                                 (RawImage 16UC1, mm), /camera/annotations (O' boxes
                                                 projected), /camera/calibration: at most once per
                                                 ``image_period_s``; /camera/points (PointCloud,
                                                 world) at most once per ``cloud_period_s``
``T_world_tcp``    4x4 ndarray                   /tf (world -> tcp), only without a robot feed
``objects``        list[``SceneObject``]         /objects (SceneUpdate: boxes + labels)
``target_id``      int (id in O')                highlights that object on /objects
``fused_grasps``   ``core.types.GraspSet``       /grasps (SceneUpdate arrows coloured by q),
                                                 /grasps/stats (q*, kappa* and their thresholds)
``field_samples``  ndarray (N, 6): xyz, v        /vnbv/field (SceneUpdate arrows)
``camera_path``    ndarray (N, 3) (m)            /vnbv/camera_path (SceneUpdate line strip)
``vlm_log``        list[dict] (question, answer  /vlm (JSON, one message per new entry), /log
                   and any other JSON fields)
``grasp_attempt``  dict (number, phase, held)    /grasp/attempts (JSON events), /log
=================  ============================  =====================================================

Every tick: /tree/state (JSON: tick, t_s, status, tip, nodes with status/feedback), /bt/scalars (JSON:
every bool/int/float blackboard value, for plots), /log (foxglove.Log: branch changes, nodes that
failed, arm errors, VLM questions, grasp attempts). With a robot feed, every tick: /tf (world ->
base -> every link, the fingers from the gripper width, tcp -> camera from the hand-eye calibration),
/robot/joint_states and /robot/gripper (JSON: width, force, held, moving); /robot/model (the URDF's
primitives as SceneEntities locked to the link frames) and the URDF as an MCAP attachment.
Latched content (robot model, calibration) is re-sent every ``latch_period_s`` for seeking players and
live clients that join late. The file is flushed every ``flush_period_s``, so a killed process loses at
most that much (``visograsp logs recover`` rewrites such a file with its index).
"""

from __future__ import annotations

import enum
import json
import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import (
    CameraCalibrationChannel,
    CompressedImageChannel,
    FrameTransformsChannel,
    ImageAnnotationsChannel,
    LogChannel,
    PointCloudChannel,
    RawImageChannel,
    SceneUpdateChannel,
)
from foxglove.messages import FrameTransforms, SceneUpdate
from py_trees.common import Status

from drivers.protocols import Arm, DeviceFault, DeviceFaultError, Gripper, MotionError
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, GraspSet, RGBDFrame
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive import foxglove_convert as fc
from visograsp_bt.executive.observers import TickInfo, summarise
from visograsp_bt.executive.robot_model import RobotModel

MCAP_FILE = "run.mcap"

TIME_EPS_S = 1e-9
"""Tolerance for comparing sums of tick periods with a period."""

JSON_TOPICS: Mapping[str, str] = {
    "/tree/state": "visograsp.TreeState",
    "/bt/scalars": "visograsp.BlackboardScalars",
    "/grasps/stats": "visograsp.GraspStats",
    "/grasp/attempts": "visograsp.GraspAttempt",
    "/vlm": "visograsp.VlmExchange",
    "/robot/joint_states": "visograsp.JointState",
    "/robot/gripper": "visograsp.GripperState",
}
"""JSON channels and their schema names."""

LOG = logging.getLogger(__name__)

LIVE_STOP_WAIT_S = 2.0
"""How long closing waits for the live server to stop (s)."""

SIM_PREFIX = "/sim/"
"""Topics of the simulation's ground truth (the referee's, never perception's) start with this."""

LOG_NAME_TREE, LOG_NAME_ARM, LOG_NAME_VLM, LOG_NAME_GRASP = "tree", "arm", "vlm", "grasp"


def json_schema(name: str) -> foxglove.Schema:
    """A permissive JSON schema (any object) with a readable name."""
    body = json.dumps({"title": name, "type": "object"}).encode()
    return foxglove.Schema(name=name, encoding="jsonschema", data=body)


@dataclass(frozen=True)
class RecorderParams:
    """Rates and sizes of the recording (not its content).

    A 320x240 frame costs about 0.3 MB in the file (JPEG colour, float depth), so 5 Hz is about 90 MB
    per simulated minute.
    """

    image_period_s: float = 0.2
    """Colour, depth and annotations at most once per this much run time (s); 0 records every tick."""
    cloud_period_s: float = 1.0
    """/camera/points at most once per this much run time (s)."""
    cloud_stride_px: int = fc.CLOUD_STRIDE_PX
    """Every n-th pixel goes into /camera/points."""
    max_grasp_arrows: int = 200
    """At most this many (best-quality) grasps are drawn on /grasps."""
    jpeg_quality: int = 90
    """JPEG quality of /camera/color (0-100)."""
    latch_period_s: float = 2.0
    """The robot model and the calibration are re-sent this often (s of run time)."""
    flush_period_s: float = 1.0
    """The file's current chunk is written out this often (s of run time): what a kill can lose."""

    def __post_init__(self) -> None:
        for name in ("image_period_s", "cloud_period_s", "latch_period_s", "flush_period_s"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"RecorderParams.{name} must be a finite number >= 0, got {value}")


@dataclass(frozen=True)
class RobotFeed:
    """What the recording reads from the robot besides the blackboard (it never commands it).

    Attributes:
        model: the robot's URDF (links, joints, primitive visuals).
        T_world_base: pose of the model's root link in the world (cell file / simulated base).
        arm: joint state, hand-eye calibration and motion state.
        gripper: width and object signal.
        arm_joint_names: URDF joint names in the order of ``arm.joint_state().positions``.
        finger_joint_names: URDF joints of the fingers, each at half the gripper width.
        tcp_link: the URDF link of the TCP.
        camera_link: the URDF link of the camera's optical frame; its pose comes from
            ``arm.T_tcp_camera`` (the calibration), not from the URDF's nominal mount.
        latest_frame: the camera's latest frame without side effects on what the tree sees (hardware:
            the camera's capture; simulation: ``SimCamera.peek``); None records only the tree's frames.
        gripper_force_n: the gripper's force reading (N), when the gripper reports one.

    """

    model: RobotModel
    T_world_base: Mat4
    arm: Arm
    gripper: Gripper
    arm_joint_names: tuple[str, ...]
    finger_joint_names: tuple[str, ...]
    tcp_link: str
    camera_link: str
    latest_frame: Callable[[], RGBDFrame] | None = None
    gripper_force_n: Callable[[], float] | None = None

    def transforms(self) -> list[tuple[str, str, Mat4]]:
        """World -> root and every joint's transform from the joint state and the gripper width now."""
        q = self.arm.joint_state().positions
        positions = dict(zip(self.arm_joint_names, (float(v) for v in q), strict=True))
        half = self.gripper.width_m() / 2
        positions |= {name: half for name in self.finger_joint_names}
        overrides = {self.camera_link: (self.tcp_link, self.arm.T_tcp_camera)}
        return [
            (fc.WORLD_FRAME, self.model.root_link, self.T_world_base),
            *self.model.link_transforms(positions, overrides),
        ]


@dataclass(frozen=True)
class LiveOptions:
    """Where ``visograsp run --live`` serves the recording's channels (foxglove-sdk WebSocket server)."""

    host: str = "127.0.0.1"
    port: int = 8765
    """0 picks a free port (see :attr:`McapRecorder.live_port`)."""
    backlog_messages: int = 64
    """Messages queued per client; a client that reads slower loses the oldest (the tick never waits).
    foxglove-sdk's default of 1024 would hold up to about 300 MB of images per stalled client."""


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class _Every:
    """True at the first call and then once per ``period_s`` of run time."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.last_s: float | None = None

    def due(self, t_s: float) -> bool:
        if self.last_s is not None and t_s - self.last_s < self.period_s - TIME_EPS_S:
            return False
        self.last_s = t_s
        return True


class McapRecorder:
    """Observer writing ``DIR/run.mcap`` and/or serving live; see the module docstring.

    Args:
        directory: run folder (created if needed); an existing ``run.mcap`` is overwritten. None: no
            file (live view only).
        params: rates and sizes.
        robot: the robot to read every tick (joint state, gripper, latest frame); None: the blackboard only.
        thresholds: the tree's execution thresholds (e.g. ``q_max``, ``kappa_max``), logged beside q* and
            kappa* on /grasps/stats for the plots.
        live: serve the channels over a foxglove-sdk WebSocket server as well.

    Raises:
        UserInputError: the live port cannot be bound.

    """

    def __init__(
        self,
        directory: Path | str | None,
        params: RecorderParams | None = None,
        *,
        robot: RobotFeed | None = None,
        thresholds: Mapping[str, float] | None = None,
        live: LiveOptions | None = None,
    ) -> None:
        self.params = params or RecorderParams()
        self.robot = robot
        self.thresholds = {k: float(v) for k, v in (thresholds or {}).items()}
        self.context = foxglove.Context()
        ctx = self.context
        self.path: Path | None = None
        self._writer: foxglove.MCAPWriter | None = None
        self._server: foxglove.WebSocketServer | None = None
        if live is not None:  # first: a busy port must not leave a file behind
            try:
                self._server = foxglove.start_server(
                    name="visograsp",
                    host=live.host,
                    port=live.port,
                    context=ctx,
                    message_backlog_size=live.backlog_messages,
                )
            except Exception as exc:  # noqa: BLE001 - foxglove raises its own error types
                raise UserInputError(f"--live: cannot serve on {live.host}:{live.port} ({exc})") from exc
        if directory is not None:
            self.path = Path(directory) / MCAP_FILE
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = foxglove.open_mcap(self.path, allow_overwrite=True, context=ctx)
        self._open = True
        self._color = CompressedImageChannel("/camera/color", context=ctx)
        self._depth = RawImageChannel("/camera/depth", context=ctx)
        self._annotations = ImageAnnotationsChannel("/camera/annotations", context=ctx)
        self._calib = CameraCalibrationChannel("/camera/calibration", context=ctx)
        self._cloud = PointCloudChannel("/camera/points", context=ctx)
        self._tf = FrameTransformsChannel("/tf", context=ctx)
        self._log = LogChannel("/log", context=ctx)
        self._model = SceneUpdateChannel("/robot/model", context=ctx)
        self._objects = SceneUpdateChannel("/objects", context=ctx)
        self._grasps = SceneUpdateChannel("/grasps", context=ctx)
        self._field = SceneUpdateChannel("/vnbv/field", context=ctx)
        self._path = SceneUpdateChannel("/vnbv/camera_path", context=ctx)
        self._topics = [
            c.topic()
            for c in (
                self._color,
                self._depth,
                self._annotations,
                self._calib,
                self._cloud,
                self._tf,
                self._log,
                self._model,
                self._objects,
                self._grasps,
                self._field,
                self._path,
            )
        ]
        self._json = {topic: self.json_channel(topic, name) for topic, name in JSON_TOPICS.items()}
        self._vlm_logged = 0
        self._last_intrinsics: CameraIntrinsics | None = None
        self._image_clock = _Every(self.params.image_period_s)
        self._cloud_clock = _Every(self.params.cloud_period_s)
        self._latch_clock = _Every(self.params.latch_period_s)
        self._flush_clock = _Every(self.params.flush_period_s)
        self._last_frame: RGBDFrame | None = None
        self._branch: str | None = None
        self._arm_error = MotionError.NONE
        self._held: bool | None = None
        self._attached = False
        self._faults: dict[str, str] = {}

    @property
    def live_port(self) -> int | None:
        """The port the live view listens on (None without live view)."""
        return self._server.port if self._server is not None else None

    @property
    def topics(self) -> tuple[str, ...]:
        """Every topic this recording may carry (a topic appears in the file with its first message)."""
        return tuple(sorted(self._topics))

    def json_channel(self, topic: str, schema_name: str) -> foxglove.Channel:
        """A JSON channel on this recording (for other observers, e.g. the simulation's ``/sim/`` topics)."""
        self._topics.append(topic)
        return foxglove.Channel(
            topic, schema=json_schema(schema_name), message_encoding="json", context=self.context
        )

    def scene_channel(self, topic: str) -> SceneUpdateChannel:
        """A SceneUpdate channel on this recording."""
        self._topics.append(topic)
        return SceneUpdateChannel(topic, context=self.context)

    def on_tick(self, info: TickInfo) -> None:
        """Log what was written this tick, the robot's state and the tree state."""
        if not self._open:
            return
        t_s, t_ns = info.sim_time_s, _ns(info.sim_time_s)
        written, bb = info.written, info.blackboard
        if self.robot is not None:
            try:
                self._log_robot(t_s, t_ns)
            except DeviceFaultError as exc:  # hardware: a faulted device has no state to record
                self._log_fault(t_s, exc.fault)
        elif "T_world_tcp" in written:
            tf = fc.transform(np.asarray(written["T_world_tcp"]), fc.WORLD_FRAME, fc.TCP_FRAME, t_s)
            self._tf.log(FrameTransforms(transforms=[tf]), log_time=t_ns)
        self._log_images(written.get("frame"), bb, t_s, t_ns)
        if "objects" in written or ("target_id" in written and "objects" in bb):
            entities = fc.object_entities(bb.get("objects") or [], bb.get("target_id"), t_s)
            self._objects.log(SceneUpdate(entities=entities), log_time=t_ns)
        if isinstance(written.get("fused_grasps"), GraspSet):
            self._log_grasps(written["fused_grasps"], t_s, t_ns)
        if "field_samples" in written:
            self._field.log(
                SceneUpdate(entities=[fc.field_entity(written["field_samples"], t_s)]), log_time=t_ns
            )
        if "camera_path" in written:
            self._path.log(SceneUpdate(entities=[fc.path_entity(written["camera_path"], t_s)]), log_time=t_ns)
        if "vlm_log" in written:
            self._log_vlm(written["vlm_log"], t_s, t_ns)
        if isinstance(written.get("grasp_attempt"), Mapping):
            self._log_attempt(written["grasp_attempt"], t_s, t_ns)
        self._log_tree(info, t_s, t_ns)
        if self._writer is not None and self._flush_clock.due(t_s):
            self._writer.flush()

    def log_text(self, t_s: float, level: str, name: str, message: str) -> None:
        """A line on /log (level: debug, info, warning, error)."""
        if self._open:
            self._log.log(fc.log_message(t_s, level, name, message), log_time=_ns(t_s))

    def _log_robot(self, t_s: float, t_ns: int) -> None:
        robot = self.robot
        assert robot is not None
        if not self._attached:
            self._attached = True
            if self._writer is not None:
                self._writer.attach(
                    log_time=t_ns,
                    create_time=t_ns,
                    name=f"robot/{robot.model.name or 'robot'}.urdf",
                    media_type="application/xml",
                    data=robot.model.urdf.encode(),
                )
        tfs = [fc.transform(T, parent, child, t_s) for parent, child, T in robot.transforms()]
        self._tf.log(FrameTransforms(transforms=tfs), log_time=t_ns)
        if self._latch_clock.due(t_s):
            self._model.log(SceneUpdate(entities=fc.robot_entities(robot.model, t_s)), log_time=t_ns)
            if self._last_frame is not None:
                self._calib.log(fc.calibration(self._last_frame, robot.camera_link), log_time=t_ns)
        joints = robot.arm.joint_state()
        self._json["/robot/joint_states"].log(
            {
                "t_s": t_s,
                "name": list(robot.arm_joint_names),
                "position": [float(v) for v in joints.positions],
                "velocity": [float(v) for v in joints.velocities],
            },
            log_time=t_ns,
        )
        g = robot.gripper
        held = bool(g.object_held())
        state: dict[str, Any] = {"t_s": t_s, "width_m": g.width_m(), "held": held, "moving": g.is_moving()}
        if robot.gripper_force_n is not None:
            state["force_n"] = float(robot.gripper_force_n())
        self._json["/robot/gripper"].log(state, log_time=t_ns)
        if self._held is not None and held != self._held:
            self.log_text(t_s, "info", "gripper", "object detected" if held else "object signal cleared")
        self._held = held
        for device, name in ((robot.arm, "arm"), (robot.gripper, "gripper")):
            fault = device.fault()
            if fault is not None:
                self._log_fault(t_s, fault)
            else:
                self._faults.pop(name, None)
        motion = robot.arm.motion_state()
        if motion.error != self._arm_error and motion.error is not MotionError.NONE:
            self.log_text(t_s, "error", LOG_NAME_ARM, f"{motion.error.name}: {motion.message}")
        self._arm_error = motion.error

    def _log_fault(self, t_s: float, fault: DeviceFault) -> None:
        """Log a device's fault when it appears or changes (not every tick it lasts)."""
        message = f"{fault.kind.value}: {fault.message}"
        if self._faults.get(fault.device) != message:
            self.log_text(t_s, "error", fault.device, message)
            self._faults[fault.device] = message

    def _camera_frame_id(self) -> str:
        return self.robot.camera_link if self.robot is not None else fc.CAMERA_FRAME

    def _log_images(self, tree_frame: Any, bb: Mapping[str, Any], t_s: float, t_ns: int) -> None:
        if isinstance(tree_frame, RGBDFrame) and self.robot is None:
            tf = fc.transform(tree_frame.T_world_camera, fc.WORLD_FRAME, fc.CAMERA_FRAME, tree_frame.stamp_s)
            self._tf.log(FrameTransforms(transforms=[tf]), log_time=t_ns)
        if not self._image_clock.due(t_s):
            return
        frame = tree_frame if isinstance(tree_frame, RGBDFrame) else None
        if frame is None and self.robot is not None and self.robot.latest_frame is not None:
            try:
                frame = self.robot.latest_frame()
            except DeviceFaultError as exc:
                self._log_fault(t_s, exc.fault)
        if frame is None:
            self._image_clock.last_s = None  # nothing to record yet: the next frame is due at once
            return
        self._last_frame = frame
        frame_id = self._camera_frame_id()
        self._color.log(fc.jpeg_image(frame, self.params.jpeg_quality, frame_id), log_time=t_ns)
        self._depth.log(fc.depth_image(frame, frame_id), log_time=t_ns)
        self._annotations.log(
            fc.image_annotations(frame, bb.get("objects") or [], bb.get("target_id")), log_time=t_ns
        )
        if frame.intrinsics != self._last_intrinsics:
            self._calib.log(fc.calibration(frame, frame_id), log_time=t_ns)
            self._last_intrinsics = frame.intrinsics
        if self._cloud_clock.due(t_s):
            self._cloud.log(fc.point_cloud(frame, self.params.cloud_stride_px), log_time=t_ns)

    def _log_grasps(self, grasps: GraspSet, t_s: float, t_ns: int) -> None:
        entity = fc.grasp_entity(grasps, t_s, self.params.max_grasp_arrows)
        self._grasps.log(SceneUpdate(entities=[entity]), log_time=t_ns)
        stats: dict[str, Any] = {"t_s": t_s, "count": len(grasps), **self.thresholds}
        if len(grasps):
            best = int(np.argmax(grasps.quality))
            stats |= {
                "best_q": float(grasps.quality[best]),
                "best_kappa": float(grasps.kappa[best]),
                "max_kappa": float(np.max(grasps.kappa)),
            }
        self._json["/grasps/stats"].log(stats, log_time=t_ns)

    def _log_vlm(self, entries: Any, t_s: float, t_ns: int) -> None:
        entries = list(entries or [])
        for entry in entries[self._vlm_logged :]:
            message = dict(entry) if isinstance(entry, Mapping) else {"text": str(entry)}
            self._json["/vlm"].log(
                {"t_s": t_s, **{k: _jsonable(v) for k, v in message.items()}}, log_time=t_ns
            )
            question, answer = message.get("question", message.get("text", "")), message.get("answer", "")
            self.log_text(t_s, "info", LOG_NAME_VLM, f"asked: {question} -> {_jsonable(answer)}")
        self._vlm_logged = len(entries)

    def _log_attempt(self, attempt: Mapping[str, Any], t_s: float, t_ns: int) -> None:
        event = {"t_s": t_s, **{str(k): _jsonable(v) for k, v in attempt.items()}}
        self._json["/grasp/attempts"].log(event, log_time=t_ns)
        phase, number = attempt.get("phase", "?"), attempt.get("number", "?")
        if phase == "finished":
            outcome = "object held" if attempt.get("held") else "nothing held"
            self.log_text(t_s, "info", LOG_NAME_GRASP, f"attempt {number} finished: {outcome}")
        else:
            self.log_text(
                t_s, "info", LOG_NAME_GRASP, f"attempt {number} {phase} (object {attempt.get('object_id')})"
            )

    def _log_tree(self, info: TickInfo, t_s: float, t_ns: int) -> None:
        branch = info.tip.rsplit("/", 1)[0] if "/" in info.tip else info.tip
        if branch != self._branch:
            self.log_text(t_s, "info", LOG_NAME_TREE, f"branch: {branch or '-'}")
            self._branch = branch
        for change in info.changes:
            if change.status is Status.FAILURE and change.feedback:
                self.log_text(t_s, "warning", LOG_NAME_TREE, f"{change.path} failed: {change.feedback}")
        self._json["/tree/state"].log(_tree_state(info), log_time=t_ns)
        self._json["/bt/scalars"].log({"t_s": t_s, **_scalars(info.blackboard)}, log_time=t_ns)

    def close(self) -> None:
        """Finish the MCAP file and stop the live server (idempotent); the file is readable afterwards."""
        self._open = False
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._server is not None:
            server, self._server = self._server, None
            # foxglove-sdk's stop waits for every client's queue to drain, which a stalled client never
            # does: stop in the background and go on after a bounded wait.
            stopper = threading.Thread(target=server.stop, name="foxglove-live-stop", daemon=True)
            stopper.start()
            stopper.join(LIVE_STOP_WAIT_S)
            if stopper.is_alive():
                LOG.warning("live view: a client is not reading; its connection is dropped at exit")


def _tree_state(info: TickInfo) -> dict[str, Any]:
    nodes = [
        {"path": n.path, "status": info.statuses[n.path].name, "feedback": n.node.feedback_message}
        for n in info.nodes
    ]
    return {
        "tick": info.tick,
        "t_s": info.sim_time_s,
        "status": info.root_status.name,
        "tip": info.tip,
        "nodes": nodes,
    }


def _scalars(bb: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in bb.items():
        if isinstance(value, enum.Enum):
            out[key] = value.name
        elif isinstance(value, bool | int | float | np.bool_ | np.integer | np.floating):
            v = value.item() if isinstance(value, np.generic) else value
            out[key] = v if not isinstance(v, float) or np.isfinite(v) else str(v)
    return out


def _jsonable(value: Any) -> Any:
    if value is None or isinstance(value, str | bool | int | float):
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return summarise(value)
