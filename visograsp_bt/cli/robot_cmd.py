"""``visograsp robot check --cell FILE [--json]``: connect to every device of a cell and print its state.

It validates the cell file (exit 2 naming the file and field when it is bad), then connects to the UR
arm (joints, TCP in the table frame, safety mode), the gripper URCap (activation, position, object,
fault) and the wrist camera (intrinsics, a first frame's depth), and reports the hand-eye file. Nothing
moves. Exit 0 only when every device answered without a fault, else 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.cameras.streaming import StreamingCamera
from drivers.cell_world import camera_source, robotiq_config, ur_config
from drivers.robotiq.gripper import RobotiqGripper
from drivers.robotiq.urcap import UrcapClient, UrcapError
from drivers.sdk_import import DriverUnavailableError
from drivers.ur.arm import UrArm
from visograsp_bt.cell.schema import LoadedCell, load_cell
from visograsp_bt.errors import UserInputError

EXIT_USAGE = 2
EXIT_DEVICE = 1
FIRST_FRAME_TIMEOUT_S = 5.0


@dataclass
class DeviceReport:
    """What one device said."""

    ok: bool
    state: dict[str, Any] = field(default_factory=dict)
    problem: str = ""


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``robot check``."""
    parser = subparsers.add_parser("robot", help="bring up the robot cell of a cell file")
    sub = parser.add_subparsers(dest="robot_command", metavar="ACTION")
    sub.required = True
    check = sub.add_parser("check", help="connect to each device, print its state; exit 0 only if all answer")
    check.add_argument("--cell", type=Path, required=True, help="the cell file (see cells/example.yaml)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.set_defaults(func=robot_check)


def robot_check(args: argparse.Namespace) -> int:
    """Check every device of the cell; see the module docstring."""
    try:
        loaded = load_cell(args.cell)
        hand_eye = _hand_eye(loaded)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return EXIT_USAGE
    T_tcp_camera = loaded.T_tcp_camera() if loaded.cell.hand_eye is not None else np.eye(4)
    reports = {
        "arm": _guard(lambda: _check_arm(loaded, T_tcp_camera)),
        "gripper": _guard(lambda: _check_gripper(loaded)),
        "camera": _guard(lambda: _check_camera(loaded)),
    }
    ok = all(r.ok for r in reports.values())
    if args.json:
        document = {
            "cell": str(args.cell),
            "ok": ok,
            "hand_eye": hand_eye,
            "devices": {k: {"ok": r.ok, "problem": r.problem, **r.state} for k, r in reports.items()},
        }
        print(json.dumps(document))
    else:
        print(f"cell {loaded.cell.name} ({args.cell})")
        for name, r in reports.items():
            detail = ", ".join(f"{k} {v}" for k, v in r.state.items())
            text = "; ".join(part for part in (r.problem, detail) if part)
            print(f"  {name:8s} {'OK  ' if r.ok else 'FAIL'} {text}")
        print(f"  hand-eye {hand_eye['status']}")
    return 0 if ok else EXIT_DEVICE


def _hand_eye(loaded: LoadedCell) -> dict[str, Any]:
    if loaded.cell.hand_eye is None:
        return {"status": "not calibrated yet (field 'hand_eye' unset): run 'visograsp calibrate hand-eye'"}
    calibration = loaded.hand_eye()
    return {
        "status": f"{loaded.hand_eye_path()} ({calibration.method}, {calibration.poses} poses, "
        f"residual {calibration.residual_mm:.2f} mm, {calibration.rotation_residual_deg:.2f} deg)",
        "residual_mm": calibration.residual_mm,
    }


def _guard(check: Callable[[], DeviceReport]) -> DeviceReport:
    try:
        return check()
    except DriverUnavailableError as exc:
        return DeviceReport(False, problem=str(exc))
    except (UrcapError, RuntimeError, OSError) as exc:
        return DeviceReport(False, problem=f"no answer: {exc}")


def _check_arm(loaded: LoadedCell, T_tcp_camera: np.ndarray) -> DeviceReport:
    cell = loaded.cell
    ur = UrArm.connect(ur_config(cell, T_tcp_camera))
    try:
        fault = ur.fault()
        q = ur.joint_state().positions
        T_world_tcp = ur.tcp_pose()
    finally:
        ur.close()
    state: dict[str, Any] = {
        "joints_deg": [round(float(v), 2) for v in np.degrees(q)],
        "tcp_world_m": [round(float(v), 4) for v in T_world_tcp[:3, 3]],
    }
    lo, hi = cell.limits.joint_min_deg, cell.limits.joint_max_deg
    outside = [i for i, v in enumerate(np.degrees(q)) if not lo[i] <= v <= hi[i]]
    if outside:
        state["joints_outside_cell_limits"] = outside
    if fault is not None:
        return DeviceReport(False, state, f"{fault.kind.value}: {fault.message}")
    if not np.all(np.isfinite(q)):
        return DeviceReport(False, state, "no joint state")
    return DeviceReport(True, state)


def _check_gripper(loaded: LoadedCell) -> DeviceReport:
    cell = loaded.cell
    client = UrcapClient(cell.gripper_host, cell.gripper.port)
    client.connect()
    try:
        status = RobotiqGripper(client, robotiq_config(cell)).status()
    finally:
        client.close()
    state = status.to_dict()
    if status.fault:
        return DeviceReport(False, state, f"gripper fault 0x{status.fault:02X}")
    if not status.activated:
        return DeviceReport(True, state, "answers, not activated (visograsp gripper ... activate)")
    return DeviceReport(True, state)


def _check_camera(loaded: LoadedCell) -> DeviceReport:
    cell = loaded.cell
    camera = StreamingCamera(
        camera_source(cell), pose=lambda: np.eye(4), max_frame_age_s=cell.camera.max_frame_age_s
    )
    try:
        if not camera.wait_for_frame(FIRST_FRAME_TIMEOUT_S):
            fault = camera.fault()
            return DeviceReport(False, problem=fault.message if fault else "no frame")
        frame = camera.capture()
    finally:
        camera.close()
    k = frame.intrinsics
    depth = frame.depth_m[np.isfinite(frame.depth_m) & (frame.depth_m > 0)]
    state = {
        "model": cell.camera.model,
        "image": f"{k.width}x{k.height}",
        "fx_fy_cx_cy": [round(v, 1) for v in (k.fx, k.fy, k.cx, k.cy)],
        "valid_depth": round(depth.size / frame.depth_m.size, 3),
        "median_depth_m": round(float(np.median(depth)), 3) if depth.size else None,
    }
    return DeviceReport(True, state)
