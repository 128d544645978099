"""Cell files: the validated YAML contract for one physical robot cell (devices, frames, limits).

A cell file says where the devices are (robot and gripper addresses, camera model and serial), how the
frames relate (TCP on the flange, the table frame in the robot base frame, the hand-eye file), and what
the robot may do (workspace box in the table frame, joint limits, speed and acceleration caps, home and
start-view joints). Units: metres, seconds, degrees (joints and rpy, as the UR pendant shows them).
Bad files raise :class:`~visograsp_bt.errors.UserInputError` naming the file and the field
(``robot.host``, ``limits.joint_min_deg``); the CLI exits 2 on them. See ``cells/example.yaml``.
"""

from __future__ import annotations

import ipaddress
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from visograsp_bt.cell.hand_eye import HandEyeCalibration, load_hand_eye
from visograsp_bt.core.transforms import Mat4, invert, make_transform, rpy_deg_to_matrix
from visograsp_bt.errors import UserInputError

Finite = Annotated[float, Field(strict=False, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Joints = Annotated[list[Finite], Field(min_length=6, max_length=6)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Register = Annotated[int, Field(ge=0, le=255, strict=True)]
Port = Annotated[int, Field(ge=1, le=65535, strict=True)]
CameraModel = Literal["femto_mega", "realsense"]

_HOSTNAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")
_FIELD_MESSAGE = re.compile(r"^field '([^']+)'(.*)$", re.DOTALL)


def _check_host(value: str) -> str:
    try:
        ipaddress.ip_address(value)
    except ValueError:
        if not _HOSTNAME.match(value):
            raise ValueError(f"'{value}' is neither an IP address nor a host name") from None
    return value


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(_Strict):
    """A rigid transform as a translation (m) and roll, pitch, yaw (deg, extrinsic x-y-z)."""

    xyz_m: Vec3
    rpy_deg: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    def matrix(self) -> Mat4:
        """Return the 4x4 homogeneous transform."""
        return make_transform(rpy_deg_to_matrix(self.rpy_deg), self.xyz_m)


class Payload(_Strict):
    """What the arm carries beyond the flange: gripper, camera, brackets."""

    mass_kg: Annotated[float, Field(ge=0.0, le=50.0, allow_inf_nan=False)]
    cog_m: Vec3
    """Centre of gravity in the flange frame (m)."""


class RobotSection(_Strict):
    """The UR arm: its controller's address, the TCP on the flange, the payload."""

    model: Literal["ur3e", "ur5e", "ur10e", "ur16e", "ur20", "ur30"] = "ur10e"
    host: Annotated[str, Field(strict=True, min_length=1)]
    T_flange_tcp: Pose
    payload: Payload
    watchdog_hz: Annotated[float, Field(gt=0.0, le=500.0, allow_inf_nan=False)] | None = None
    """ur-rtde's watchdog: the control script stops unless the executive polls the arm this often."""

    @field_validator("host")
    @classmethod
    def _host(cls, v: str) -> str:
        return _check_host(v)


class GripperCalibrationSection(_Strict):
    """``POS`` readings of the 2F-85 fully open and closed on nothing, and the openings there."""

    open_position: Register = 0
    closed_position: Register = 227
    open_width_m: Annotated[float, Field(gt=0.0, le=0.2, allow_inf_nan=False)] = 0.085
    closed_width_m: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0

    @model_validator(mode="after")
    def _ordered(self) -> GripperCalibrationSection:
        if self.open_position >= self.closed_position:
            raise ValueError("field 'open_position' must be below 'closed_position' (0 = open, 255 = closed)")
        if self.closed_width_m >= self.open_width_m:
            raise ValueError("field 'closed_width_m' must be below 'open_width_m'")
        return self


class GripperSection(_Strict):
    """The Robotiq 2F-85 behind the URCap socket on the robot controller."""

    host: Annotated[str, Field(strict=True, min_length=1)] | None = None
    """Defaults to the robot's host (the URCap runs on the controller)."""
    port: Port = 63352
    speed: Register = 128
    calibration: GripperCalibrationSection = Field(default_factory=GripperCalibrationSection)

    @field_validator("host")
    @classmethod
    def _host(cls, v: str | None) -> str | None:
        return None if v is None else _check_host(v)


class CameraSection(_Strict):
    """The wrist RGB-D camera."""

    model: CameraModel
    serial: Annotated[str, Field(strict=True, min_length=1)] | None = None
    """The device's serial number; None takes the only camera connected."""
    width: Annotated[int, Field(gt=0, le=4096, strict=True)] = 640
    height: Annotated[int, Field(gt=0, le=4096, strict=True)] = 480
    fps: Annotated[int, Field(gt=0, le=120, strict=True)] = 30
    max_frame_age_s: Positive = 0.5
    """A latest frame older than this is a stalled camera (a driver fault)."""


class WorkspaceSection(_Strict):
    """The box the TCP must stay in and the point views aim at, both in the table frame (m)."""

    min_m: Vec3
    max_m: Vec3
    center_m: Vec3
    """Workspace centre the initial and planned views look at (never the target's true position); its x
    and y lie inside the box, its z may lie below it (the table top)."""

    @model_validator(mode="after")
    def _box(self) -> WorkspaceSection:
        if any(lo >= hi for lo, hi in zip(self.min_m, self.max_m, strict=True)):
            raise ValueError(f"field 'min_m' {self.min_m} must lie below 'max_m' {self.max_m} on every axis")
        lo_xy, c_xy, hi_xy = self.min_m[:2], self.center_m[:2], self.max_m[:2]
        if any(not lo <= c <= hi for lo, c, hi in zip(lo_xy, c_xy, hi_xy, strict=True)):
            raise ValueError(f"field 'center_m' {self.center_m} lies outside the workspace box in x or y")
        return self


class LimitsSection(_Strict):
    """Caps every command is checked against before it is sent (``drivers.safety``)."""

    max_tcp_speed_mps: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]
    max_tcp_acceleration_mps2: Annotated[float, Field(gt=0.0, le=5.0, allow_inf_nan=False)]
    max_tcp_angular_speed_radps: Annotated[float, Field(gt=0.0, le=3.2, allow_inf_nan=False)]
    max_joint_speed_radps: Annotated[float, Field(gt=0.0, le=3.2, allow_inf_nan=False)]
    max_joint_acceleration_radps2: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)]
    joint_min_deg: Joints
    joint_max_deg: Joints

    @model_validator(mode="after")
    def _joints(self) -> LimitsSection:
        for i, (lo, hi) in enumerate(zip(self.joint_min_deg, self.joint_max_deg, strict=True)):
            if not -360.0 <= lo < hi <= 360.0:
                raise ValueError(
                    f"field 'joint_min_deg'/'joint_max_deg': joint {i} range [{lo}, {hi}] must be increasing "
                    "within the UR's [-360, 360] deg"
                )
        return self


class JointsSection(_Strict):
    """Named joint positions (deg)."""

    home_deg: Joints
    start_view_deg: Joints
    """The initial view of every run (the paper's 45 deg view of the workspace centre)."""


class Cell(_Strict):
    """One robot cell (see the module docstring)."""

    name: Annotated[str, Field(strict=True, min_length=1)]
    robot: RobotSection
    gripper: GripperSection = Field(default_factory=GripperSection)
    camera: CameraSection
    hand_eye: Annotated[str, Field(strict=True, min_length=1)] | None = None
    """The hand-eye transform file (``visograsp calibrate hand-eye``), relative to the cell file;
    None before the first calibration (``robot check`` works, runs refuse)."""
    T_base_table: Pose
    """The table frame (the run's world frame: table-top centre, z up) in the robot base frame."""
    workspace: WorkspaceSection
    limits: LimitsSection
    joints: JointsSection

    @model_validator(mode="after")
    def _named_joints_within_limits(self) -> Cell:
        lo, hi = self.limits.joint_min_deg, self.limits.joint_max_deg
        for name in ("home_deg", "start_view_deg"):
            q = getattr(self.joints, name)
            bad = [i for i, v in enumerate(q) if not lo[i] <= v <= hi[i]]
            if bad:
                raise ValueError(
                    f"field 'joints.{name}': joint(s) {bad} outside limits.joint_min_deg/joint_max_deg"
                )
        return self

    @property
    def gripper_host(self) -> str:
        """The URCap's host: ``gripper.host``, else the robot's."""
        return self.gripper.host or self.robot.host

    def T_world_base(self) -> Mat4:
        """Return the robot base in the table (world) frame."""
        return invert(self.T_base_table.matrix())

    def joint_limits_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the lower and upper joint limits (rad)."""
        return np.radians(self.limits.joint_min_deg), np.radians(self.limits.joint_max_deg)


class LoadedCell:
    """A validated cell file with its path (relative file names resolve against its folder)."""

    def __init__(self, cell: Cell, path: Path) -> None:
        self.cell, self.path = cell, path

    def hand_eye_path(self) -> Path | None:
        """Return the hand-eye file's path, or None when the cell names none."""
        if self.cell.hand_eye is None:
            return None
        path = Path(self.cell.hand_eye)
        return path if path.is_absolute() else self.path.parent / path

    def hand_eye(self) -> HandEyeCalibration:
        """Load the hand-eye calibration the cell names.

        Raises:
            UserInputError: the cell names none, or the file is missing or invalid.

        """
        path = self.hand_eye_path()
        if path is None:
            raise UserInputError(
                f"{self.path}: field 'hand_eye' is not set: run 'visograsp calibrate hand-eye' "
                "and name its file"
            )
        return load_hand_eye(path)

    def T_tcp_camera(self) -> Mat4:
        """Return the camera optical frame in the TCP frame: ``invert(T_flange_tcp) @ T_flange_camera``."""
        return invert(self.cell.robot.T_flange_tcp.matrix()) @ self.hand_eye().T_flange_camera


def _describe(err: dict[str, Any]) -> str:
    loc = ".".join(str(p) for p in err["loc"])
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return f"field '{loc}': unknown field"
    named = _FIELD_MESSAGE.match(msg)
    if named is not None:  # a section's own check names its field: prefix the section
        inner = named.group(1)
        field = f"{loc}.{inner}" if loc and not inner.startswith(f"{loc}.") else inner
        return f"field '{field}'{named.group(2)}"
    return f"field '{loc}': {msg}" if loc else msg


def parse_cell(text: str, source: str = "<string>") -> Cell:
    """Parse and validate a cell document.

    Raises:
        UserInputError: bad YAML or a field that violates the contract; the message names ``source``
            and the field.

    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserInputError(f"{source}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise UserInputError(f"{source}: a cell file must be a mapping (see cells/example.yaml)")
    try:
        return Cell.model_validate(data)
    except ValidationError as exc:
        raise UserInputError(f"{source}: " + "; ".join(_describe(dict(e)) for e in exc.errors())) from None


def load_cell(path: str | Path) -> LoadedCell:
    """Load and validate a cell file.

    Raises:
        UserInputError: missing or unreadable file, or an invalid cell (see :func:`parse_cell`).

    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserInputError(f"{p}: no such cell file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserInputError(f"{p}: cannot read the cell file: {exc}") from None
    return LoadedCell(parse_cell(text, source=str(p)), p)
