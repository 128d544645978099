"""Conversions from the shared value types (``visograsp_bt.core``) to Foxglove messages.

Frames: ``world`` (the table frame), the camera's optical frame (``camera_optical`` unless the robot's
model names it otherwise), ``tcp`` and the robot's links. Pure functions, no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    CameraCalibration,
    Color,
    CompressedImage,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    ImageAnnotations,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    PackedElementField,
    PackedElementFieldNumericType,
    Point2,
    Point3,
    PointCloud,
    PointsAnnotation,
    PointsAnnotationType,
    Pose,
    Quaternion,
    RawImage,
    SceneEntity,
    SpherePrimitive,
    TextAnnotation,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import (
    GraspSet,
    OrientedBox,
    RGBDFrame,
    SceneObject,
    approach_directions,
    backproject_pixels,
)
from visograsp_bt.executive.robot_model import RobotModel

WORLD_FRAME = "world"
CAMERA_FRAME = "camera_optical"
"""Default optical frame id (the URDF link name of the simulated robot's camera)."""
TCP_FRAME = "tcp"

CLOUD_STRIDE_PX = 4
"""Every n-th pixel (in both directions) of the depth image goes into the recorded point cloud."""

GRASP_ARROW_M = 0.06
"""Length of a grasp arrow (m); it ends at the grasp centre, pointing along the approach."""

FIELD_ARROW_SCALE_S = 0.2
"""Field arrows are drawn as velocity * this (s), giving metres."""

ARROW_SHAFT_M = 0.004
ARROW_HEAD_M = 0.012
TEXT_SIZE_M = 0.02
TEXT_LIFT_M = 0.03
"""Object labels float this far above the box top (m)."""

PATH_THICKNESS_M = 0.004
OBJECT_RGBA = (0.2, 0.5, 1.0, 0.35)
TARGET_RGBA = (1.0, 0.8, 0.0, 0.5)
FIELD_RGBA = (0.6, 0.2, 0.9, 0.9)
PATH_RGBA = (1.0, 0.4, 0.0, 1.0)
TEXT_RGBA = (1.0, 1.0, 1.0, 1.0)
TRUTH_RGBA = (0.1, 0.9, 0.3, 0.25)
TRUTH_TARGET_RGBA = (0.1, 0.9, 0.3, 0.5)


def timestamp(t_s: float) -> Timestamp:
    """A Foxglove timestamp from seconds on the run's clock."""
    ns = int(round(t_s * 1e9))
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _color(rgba: Sequence[float]) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def quality_color(q: float) -> Color:
    """Red (q = 0) through yellow to green (q = 1)."""
    q = min(1.0, max(0.0, float(q)))
    return Color(r=min(1.0, 2.0 * (1.0 - q)), g=min(1.0, 2.0 * q), b=0.0, a=1.0)


IDENTITY_QUAT = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def _quat_from_matrix(R: NDArray[np.float64]) -> Quaternion:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def position_pose(p: NDArray[np.float64]) -> Pose:
    """A Foxglove pose at a position with the identity orientation."""
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=IDENTITY_QUAT)


def pose(T: Mat4) -> Pose:
    """A Foxglove pose from a 4x4 transform."""
    t = T[:3, 3]
    return Pose(
        position=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
        orientation=_quat_from_matrix(T[:3, :3]),
    )


def _arrow_poses(starts: NDArray[np.float64], directions: NDArray[np.float64]) -> list[Pose]:
    """Poses whose +x axis (an arrow's axis in Foxglove) points along each direction (vectorised)."""
    x = directions / np.maximum(np.linalg.norm(directions, axis=1, keepdims=True), 1e-12)
    helper = np.where(np.abs(x[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    quats = (
        Rotation.from_matrix(np.stack([x, y, np.cross(x, y)], axis=2)).as_quat()
        if len(x)
        else np.zeros((0, 4))
    )
    return [
        Pose(
            position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )
        for p, q in zip(starts, quats, strict=True)
    ]


def transform(T_parent_child: Mat4, parent: str, child: str, t_s: float) -> FrameTransform:
    """A frame transform of ``child`` in ``parent``."""
    p = T_parent_child[:3, 3]
    return FrameTransform(
        timestamp=timestamp(t_s),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        rotation=_quat_from_matrix(T_parent_child[:3, :3]),
    )


def jpeg_image(frame: RGBDFrame, quality: int, frame_id: str = CAMERA_FRAME) -> CompressedImage:
    """The frame's RGB image as JPEG."""
    ok, data = cv2.imencode(
        ".jpg", cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError("JPEG encoding of the colour image failed")
    return CompressedImage(
        timestamp=timestamp(frame.stamp_s), frame_id=frame_id, data=data.tobytes(), format="jpeg"
    )


DEPTH_UNIT_M = 0.001
"""/camera/depth is 16UC1 in millimetres (as depth cameras stream it): half the bytes of 32FC1, and it
compresses several times better; 0 = no reading."""


def depth_image(frame: RGBDFrame, frame_id: str = CAMERA_FRAME) -> RawImage:
    """The frame's depth image as 16UC1 millimetres (0 where invalid)."""
    h, w = frame.depth_m.shape
    d = np.nan_to_num(np.asarray(frame.depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    mm = np.clip(np.round(d / DEPTH_UNIT_M), 0, np.iinfo(np.uint16).max).astype("<u2")
    return RawImage(
        timestamp=timestamp(frame.stamp_s),
        frame_id=frame_id,
        width=w,
        height=h,
        encoding="16UC1",
        step=2 * w,
        data=mm.tobytes(),
    )


def calibration(frame: RGBDFrame, frame_id: str = CAMERA_FRAME) -> CameraCalibration:
    """Pinhole calibration of the frame (no distortion)."""
    k = frame.intrinsics
    return CameraCalibration(
        timestamp=timestamp(frame.stamp_s),
        frame_id=frame_id,
        width=k.width,
        height=k.height,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def point_cloud(frame: RGBDFrame, stride_px: int = CLOUD_STRIDE_PX) -> PointCloud:
    """A coloured world-frame cloud from every ``stride_px``-th pixel of the frame (Eq. 2)."""
    mask = np.zeros(frame.depth_m.shape, dtype=bool)
    mask[::stride_px, ::stride_px] = True
    d = frame.depth_m
    mask &= np.isfinite(d) & (d > 0)
    xyz = backproject_pixels(frame.depth_m, frame.intrinsics, frame.T_world_camera, mask).astype(np.float32)
    rgb = frame.color[mask]
    packed = np.zeros(len(xyz), dtype=[("xyz", np.float32, 3), ("rgba", np.uint8, 4)])
    packed["xyz"] = xyz
    packed["rgba"][:, :3] = rgb
    packed["rgba"][:, 3] = 255
    f32, u8 = PackedElementFieldNumericType.Float32, PackedElementFieldNumericType.Uint8
    fields = [PackedElementField(name=n, offset=4 * i, type=f32) for i, n in enumerate("xyz")]
    fields += [
        PackedElementField(name=n, offset=12 + i, type=u8)
        for i, n in enumerate(("red", "green", "blue", "alpha"))
    ]
    return PointCloud(
        timestamp=timestamp(frame.stamp_s),
        frame_id=WORLD_FRAME,
        pose=position_pose(np.zeros(3)),
        point_stride=16,
        fields=fields,
        data=packed.tobytes(),
    )


def box_entity(entity_id: str, box: OrientedBox, rgba: Sequence[float], text: str, t_s: float) -> SceneEntity:
    """An oriented box with a floating label."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = box.R_world_box, box.center_world
    top = np.array([box.center_world[0], box.center_world[1], box.max_z + TEXT_LIFT_M])
    e = box.extent_m
    return SceneEntity(
        timestamp=timestamp(t_s),
        frame_id=WORLD_FRAME,
        id=entity_id,
        cubes=[
            CubePrimitive(
                pose=pose(T), size=Vector3(x=float(e[0]), y=float(e[1]), z=float(e[2])), color=_color(rgba)
            )
        ],
        texts=[
            TextPrimitive(
                pose=position_pose(top),
                billboard=True,
                font_size=TEXT_SIZE_M,
                color=_color(TEXT_RGBA),
                text=text,
            )
        ],
    )


def object_entities(objects: Sequence[SceneObject], target_id: int | None, t_s: float) -> list[SceneEntity]:
    """One entity per object of O': its oriented box and a label (the current target highlighted)."""
    return [
        box_entity(
            f"object/{obj.object_id}",
            obj.box,
            TARGET_RGBA if obj.object_id == target_id else OBJECT_RGBA,
            f"{obj.object_id}: {obj.label} ({obj.n_views} views)",
            t_s,
        )
        for obj in objects
    ]


def truth_entities(boxes: Mapping[str, OrientedBox], target: str, t_s: float) -> list[SceneEntity]:
    """The simulation's true boxes (referee), labelled "truth: LABEL", the target highlighted."""
    return [
        box_entity(
            f"sim/{label}", box, TRUTH_TARGET_RGBA if label == target else TRUTH_RGBA, f"truth: {label}", t_s
        )
        for label, box in boxes.items()
    ]


def grasp_entity(grasps: GraspSet, t_s: float, max_arrows: int) -> SceneEntity:
    """The ``max_arrows`` best grasps as arrows ending at their centres along their best approach bin."""
    order = np.argsort(-grasps.quality)[:max_arrows]
    arrows = []
    if len(order):
        best_bin = np.argmax(grasps.approach_scores[order], axis=1)
        dirs = approach_directions(grasps.baseline_mu[order], grasps.approach_scores.shape[1])
        approach = dirs[np.arange(len(order)), best_bin]
        poses = _arrow_poses(grasps.centers[order] - GRASP_ARROW_M * approach, approach)
        for p, q in zip(poses, grasps.quality[order], strict=True):
            arrows.append(
                ArrowPrimitive(
                    pose=p,
                    shaft_length=GRASP_ARROW_M - ARROW_HEAD_M,
                    shaft_diameter=ARROW_SHAFT_M,
                    head_length=ARROW_HEAD_M,
                    head_diameter=2 * ARROW_SHAFT_M,
                    color=quality_color(float(q)),
                )
            )
    return SceneEntity(timestamp=timestamp(t_s), frame_id=WORLD_FRAME, id="grasps", arrows=arrows)


def field_entity(samples: NDArray[np.float64], t_s: float) -> SceneEntity:
    """V-NBV field samples (N, 6) = position (m) and velocity as arrows."""
    rows = np.asarray(samples, dtype=float).reshape(-1, 6)
    v = rows[:, 3:] * FIELD_ARROW_SCALE_S
    lengths = np.linalg.norm(v, axis=1)
    keep = lengths > 1e-9
    color = _color(FIELD_RGBA)
    arrows = [
        ArrowPrimitive(
            pose=p,
            shaft_length=float(n),
            shaft_diameter=ARROW_SHAFT_M / 2,
            head_length=ARROW_HEAD_M / 2,
            head_diameter=ARROW_SHAFT_M,
            color=color,
        )
        for p, n in zip(_arrow_poses(rows[keep, :3], v[keep]), lengths[keep], strict=True)
    ]
    return SceneEntity(timestamp=timestamp(t_s), frame_id=WORLD_FRAME, id="vnbv_field", arrows=arrows)


def path_entity(points: NDArray[np.float64], t_s: float) -> SceneEntity:
    """The camera path (N, 3) as a line strip."""
    pts = [
        Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        for p in np.asarray(points, dtype=float).reshape(-1, 3)
    ]
    line = LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=position_pose(np.zeros(3)),
        thickness=PATH_THICKNESS_M,
        points=pts,
        color=_color(PATH_RGBA),
    )
    return SceneEntity(timestamp=timestamp(t_s), frame_id=WORLD_FRAME, id="camera_path", lines=[line])


BOX_EDGES = ((0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7))
"""Corner pairs of a box's 12 edges (corners indexed by the bits x, y, z of their sign)."""

ANNOTATION_LINE_PX = 2.0
ANNOTATION_FONT_PX = 12.0


def _box_corners(obj: SceneObject) -> NDArray[np.float64]:
    box = obj.box
    signs = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)], dtype=float) * 2 - 1
    return box.center_world + (signs * box.extent_m / 2) @ box.R_world_box.T


def image_annotations(
    frame: RGBDFrame, objects: Sequence[SceneObject], target_id: int | None
) -> ImageAnnotations:
    """O' boxes projected into the frame (Eq. 2's pinhole model): 12 edges and a label per object.

    Objects with a corner behind the camera are left out (their projection would wrap around).
    """
    k = frame.intrinsics
    T_camera_world = np.linalg.inv(frame.T_world_camera)
    stamp = timestamp(frame.stamp_s)
    lines, texts = [], []
    for obj in objects:
        corners = _box_corners(obj) @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        if np.any(corners[:, 2] <= 1e-3):
            continue
        uv = np.column_stack(
            [k.fx * corners[:, 0] / corners[:, 2] + k.cx, k.fy * corners[:, 1] / corners[:, 2] + k.cy]
        )
        rgba = TARGET_RGBA if obj.object_id == target_id else OBJECT_RGBA
        color = _color((rgba[0], rgba[1], rgba[2], 1.0))
        points = [Point2(x=float(uv[i, 0]), y=float(uv[i, 1])) for edge in BOX_EDGES for i in edge]
        lines.append(
            PointsAnnotation(
                timestamp=stamp,
                type=PointsAnnotationType.LineList,
                points=points,
                outline_color=color,
                thickness=ANNOTATION_LINE_PX,
            )
        )
        top = int(np.argmin(uv[:, 1]))
        texts.append(
            TextAnnotation(
                timestamp=stamp,
                position=Point2(x=float(uv[top, 0]), y=float(uv[top, 1])),
                text=f"{obj.object_id}: {obj.label}",
                font_size=ANNOTATION_FONT_PX,
                text_color=color,
                background_color=_color((0.0, 0.0, 0.0, 0.5)),
            )
        )
    return ImageAnnotations(points=lines, texts=texts)


def robot_entities(model: RobotModel, t_s: float) -> list[SceneEntity]:
    """The model's primitive visuals, one entity per link, locked to the link's TF frame."""
    cubes: dict[str, list[CubePrimitive]] = {}
    cylinders: dict[str, list[CylinderPrimitive]] = {}
    spheres: dict[str, list[SpherePrimitive]] = {}
    for v in model.visuals:
        size = Vector3(x=v.size_m[0], y=v.size_m[1], z=v.size_m[2])
        p, color = pose(v.T_link_visual), _color(v.rgba)
        if v.kind == "box":
            cubes.setdefault(v.link, []).append(CubePrimitive(pose=p, size=size, color=color))
        elif v.kind == "cylinder":
            cylinders.setdefault(v.link, []).append(
                CylinderPrimitive(pose=p, size=size, bottom_scale=1.0, top_scale=1.0, color=color)
            )
        else:
            spheres.setdefault(v.link, []).append(SpherePrimitive(pose=p, size=size, color=color))
    links = dict.fromkeys(v.link for v in model.visuals)
    return [
        SceneEntity(
            timestamp=timestamp(t_s),
            frame_id=link,
            id=f"robot/{link}",
            frame_locked=True,
            cubes=cubes.get(link, []),
            cylinders=cylinders.get(link, []),
            spheres=spheres.get(link, []),
        )
        for link in links
    ]


LOG_LEVELS = {
    "debug": LogLevel.Debug,
    "info": LogLevel.Info,
    "warning": LogLevel.Warning,
    "error": LogLevel.Error,
}


def log_message(t_s: float, level: str, name: str, message: str) -> Log:
    """A foxglove.Log line (level: debug, info, warning or error)."""
    return Log(timestamp=timestamp(t_s), level=LOG_LEVELS[level], message=message, name=name)
