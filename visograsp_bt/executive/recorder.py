"""``McapRecorder``: an observer writing ``DIR/run.mcap`` (Foxglove) from the blackboard, on sim time.

Leaves never write files: they put values on the blackboard under the well-known keys below, and the
recorder logs a key on the tick it is written (``TickInfo.written``), with ``log_time`` = run time in ns
(foxglove-sdk would default to the wall clock). The tree state and numeric blackboard values are
logged every tick.

=================  ============================  =====================================================
key                type                          topics
=================  ============================  =====================================================
``frame``          ``core.types.RGBDFrame``      /camera/color (CompressedImage, JPEG), /camera/depth
                                                 (RawImage 32FC1, m), /camera/
                                                 calibration (when the intrinsics change),
                                                 /camera/points (PointCloud, world): at most once
                                                 per ``frame_period_s``; /tf (world -> camera) always
``T_world_tcp``    4x4 ndarray                   /tf (world -> tcp)
``objects``        list[``SceneObject``]         /objects (SceneUpdate: boxes + labels)
``target_id``      int (id in O')                highlights that object on /objects
``fused_grasps``   ``core.types.GraspSet``       /grasps (SceneUpdate arrows coloured by q), /grasps/stats
``field_samples``  ndarray (N, 6): xyz, v        /vnbv/field (SceneUpdate arrows)
``camera_path``    ndarray (N, 3) (m)            /vnbv/camera_path (SceneUpdate line strip)
``vlm_log``        list[dict] (question, answer  /vlm (JSON, one message per new entry)
                   and any other JSON fields)
=================  ============================  =====================================================

Every tick: /tree/state (JSON: tick, t_s, status, tip, nodes with status/feedback) and /bt/scalars
(JSON: every bool/int/float blackboard value, for plots).
"""

from __future__ import annotations

import enum
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import (
    CameraCalibrationChannel,
    CompressedImageChannel,
    FrameTransformsChannel,
    PointCloudChannel,
    RawImageChannel,
    SceneUpdateChannel,
)
from foxglove.messages import FrameTransforms, SceneUpdate

from visograsp_bt.core.types import CameraIntrinsics, GraspSet, RGBDFrame
from visograsp_bt.executive import foxglove_convert as fc
from visograsp_bt.executive.observers import TickInfo, summarise

MCAP_FILE = "run.mcap"

TIME_EPS_S = 1e-9
"""Tolerance for comparing sums of tick periods with a period."""

JSON_TOPICS: Mapping[str, str] = {
    "/tree/state": "visograsp.TreeState",
    "/bt/scalars": "visograsp.BlackboardScalars",
    "/grasps/stats": "visograsp.GraspStats",
    "/vlm": "visograsp.VlmExchange",
}
"""JSON channels and their schema names."""


def _json_schema(name: str) -> foxglove.Schema:
    """A permissive JSON schema (any object) with a readable name."""
    body = json.dumps({"title": name, "type": "object"}).encode()
    return foxglove.Schema(name=name, encoding="jsonschema", data=body)


@dataclass(frozen=True)
class RecorderParams:
    """Tuning of the recording (sizes, not content)."""

    cloud_stride_px: int = fc.CLOUD_STRIDE_PX
    """Every n-th pixel goes into /camera/points."""
    max_grasp_arrows: int = 200
    """At most this many (best-quality) grasps are drawn on /grasps."""
    frame_period_s: float = 0.5
    """Images and clouds are recorded at most once per this much run time (s); 0 records every frame.
    A 640x480 frame costs about 1 MB in the file, so 10 Hz would fill 600 MB per simulated minute."""
    jpeg_quality: int = 90
    """JPEG quality of /camera/color (0-100)."""


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class McapRecorder:
    """Observer writing ``DIR/run.mcap``; see the module docstring for keys and topics.

    Args:
        directory: run folder (created if needed); an existing ``run.mcap`` is overwritten.
        params: recording sizes.
    """

    def __init__(self, directory: Path | str, params: RecorderParams | None = None) -> None:
        self.params = params or RecorderParams()
        self.path = Path(directory) / MCAP_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ctx = foxglove.Context()
        self._writer: foxglove.MCAPWriter | None = foxglove.open_mcap(
            self.path, allow_overwrite=True, context=self._ctx
        )
        ctx = self._ctx
        self._color = CompressedImageChannel("/camera/color", context=ctx)
        self._depth = RawImageChannel("/camera/depth", context=ctx)
        self._calib = CameraCalibrationChannel("/camera/calibration", context=ctx)
        self._cloud = PointCloudChannel("/camera/points", context=ctx)
        self._tf = FrameTransformsChannel("/tf", context=ctx)
        self._objects = SceneUpdateChannel("/objects", context=ctx)
        self._grasps = SceneUpdateChannel("/grasps", context=ctx)
        self._field = SceneUpdateChannel("/vnbv/field", context=ctx)
        self._path = SceneUpdateChannel("/vnbv/camera_path", context=ctx)
        self._json = {
            topic: foxglove.Channel(topic, schema=_json_schema(name), message_encoding="json", context=ctx)
            for topic, name in JSON_TOPICS.items()
        }
        self._vlm_logged = 0
        self._last_intrinsics: CameraIntrinsics | None = None
        self._last_image_s: float | None = None

    def on_tick(self, info: TickInfo) -> None:
        """Log what was written this tick, and the tree state."""
        if self._writer is None:
            return
        t_ns = _ns(info.sim_time_s)
        written, bb = info.written, info.blackboard
        if isinstance(written.get("frame"), RGBDFrame):
            self._log_frame(written["frame"], info.sim_time_s, t_ns)
        if "T_world_tcp" in written:
            tf = fc.transform(
                np.asarray(written["T_world_tcp"]), fc.WORLD_FRAME, fc.TCP_FRAME, info.sim_time_s
            )
            self._tf.log(FrameTransforms(transforms=[tf]), log_time=t_ns)
        if "objects" in written or ("target_id" in written and "objects" in bb):
            entities = fc.object_entities(bb.get("objects") or [], bb.get("target_id"), info.sim_time_s)
            self._objects.log(SceneUpdate(entities=entities), log_time=t_ns)
        if isinstance(written.get("fused_grasps"), GraspSet):
            self._log_grasps(written["fused_grasps"], info.sim_time_s, t_ns)
        if "field_samples" in written:
            self._field.log(
                SceneUpdate(entities=[fc.field_entity(written["field_samples"], info.sim_time_s)]),
                log_time=t_ns,
            )
        if "camera_path" in written:
            self._path.log(
                SceneUpdate(entities=[fc.path_entity(written["camera_path"], info.sim_time_s)]), log_time=t_ns
            )
        if "vlm_log" in written:
            self._log_vlm(written["vlm_log"], info.sim_time_s, t_ns)
        self._json["/tree/state"].log(_tree_state(info), log_time=t_ns)
        self._json["/bt/scalars"].log({"t_s": info.sim_time_s, **_scalars(bb)}, log_time=t_ns)

    def _log_frame(self, frame: RGBDFrame, t_s: float, t_ns: int) -> None:
        due = (
            self._last_image_s is None or t_s - self._last_image_s >= self.params.frame_period_s - TIME_EPS_S
        )
        if due:
            self._last_image_s = t_s
            self._color.log(fc.jpeg_image(frame, self.params.jpeg_quality), log_time=t_ns)
            self._depth.log(fc.depth_image(frame), log_time=t_ns)
            if frame.intrinsics != self._last_intrinsics:
                self._calib.log(fc.calibration(frame), log_time=t_ns)
                self._last_intrinsics = frame.intrinsics
            self._cloud.log(fc.point_cloud(frame, self.params.cloud_stride_px), log_time=t_ns)
        tf = fc.transform(frame.T_world_camera, fc.WORLD_FRAME, fc.CAMERA_FRAME, frame.stamp_s)
        self._tf.log(FrameTransforms(transforms=[tf]), log_time=t_ns)

    def _log_grasps(self, grasps: GraspSet, t_s: float, t_ns: int) -> None:
        entity = fc.grasp_entity(grasps, t_s, self.params.max_grasp_arrows)
        self._grasps.log(SceneUpdate(entities=[entity]), log_time=t_ns)
        stats: dict[str, Any] = {"t_s": t_s, "count": len(grasps)}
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
        self._vlm_logged = len(entries)

    def close(self) -> None:
        """Finish the MCAP file (idempotent); it is readable afterwards."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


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
