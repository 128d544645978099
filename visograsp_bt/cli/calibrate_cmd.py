"""``visograsp calibrate hand-eye``: eye-in-hand calibration of the wrist camera with a ChArUco board.

``--sim`` runs the procedure in the simulated cell (a board on the table, a camera on a seeded true mount
that only the checker knows) and prints one JSON object with the errors against that mount. ``--cell``
runs it on the robot named by a cell file and writes the transform file the cell file names. Both take
the same path: locate the board from the start pose, visit ``--poses`` planned views (or, with
``--manual``, wherever the user jogs the arm), solve with every ``cv2.calibrateHandEye`` method and keep
the one that holds the board stillest in the base frame. Progress goes to stderr, the result to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from visograsp_bt.calibration.charuco import CharucoBoardSpec
from visograsp_bt.calibration.session import (
    CalibrationAborted,
    CalibrationRig,
    CalibrationRun,
    SessionSettings,
    run_calibration,
)
from visograsp_bt.cell.hand_eye import save_hand_eye
from visograsp_bt.cell.schema import LoadedCell, load_cell
from visograsp_bt.core.transforms import Mat4, invert, make_transform, rotation_angle_rad, rpy_deg_to_matrix
from visograsp_bt.errors import UserInputError

DEFAULT_POSES = 12
"""Planned views when ``--poses`` is not given."""

EXIT_FAULT = 1
"""Exit code when the arm faulted or timed out (it has been stopped)."""


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``calibrate hand-eye``."""
    parser = subparsers.add_parser("calibrate", help="calibrate the cell (hand-eye)")
    sub = parser.add_subparsers(dest="calibrate_command", metavar="WHAT")
    sub.required = True
    he = sub.add_parser(
        "hand-eye",
        help="eye-in-hand calibration of the wrist camera with a ChArUco board",
        description="Eye-in-hand calibration of the wrist camera with a ChArUco board.",
    )
    where = he.add_mutually_exclusive_group(required=True)
    where.add_argument("--sim", action="store_true", help="in simulation, checked against the true mount")
    where.add_argument("--cell", type=Path, metavar="FILE", help="on the robot of this cell file")
    how = he.add_mutually_exclusive_group()
    how.add_argument(
        "--poses", type=int, default=None, help=f"planned views to visit (default {DEFAULT_POSES})"
    )
    how.add_argument(
        "--manual", action="store_true", help="sample where the user jogs the arm (Enter per pose)"
    )
    he.add_argument(
        "--noise", type=float, default=0.0, metavar="SIGMA", help="--sim: image noise (grey levels)"
    )
    he.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the view plan (--sim: also of the true-mount error and the noise)",
    )
    he.add_argument("--out", type=Path, default=None, help="transform file to write (--sim: optional)")
    he.add_argument("--overwrite", action="store_true", help="replace an existing transform file")
    he.add_argument(
        "--mount-xyz-mm",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="--cell: camera optical centre in the TCP frame from the drawings (aims the views; "
        "default: the cell's current hand-eye file)",
    )
    he.add_argument(
        "--mount-rpy-deg",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("R", "P", "Y"),
        help="--cell: camera optical frame orientation in the TCP frame from the drawings (deg)",
    )
    he.add_argument("--board", default="7x5", metavar="XxY", help="board squares along x and y (default 7x5)")
    he.add_argument("--square-mm", type=float, default=40.0, help="square side as printed (mm)")
    he.add_argument("--marker-mm", type=float, default=30.0, help="marker side as printed (mm)")
    he.add_argument("--dictionary", default="DICT_5X5_100", help="ArUco dictionary (default DICT_5X5_100)")
    he.set_defaults(func=hand_eye)


def hand_eye(args: argparse.Namespace) -> int:
    """Run ``calibrate hand-eye``: 0 done, 2 bad input or a degenerate pose set, 1 arm fault."""
    try:
        board = _board(args)
        poses = _poses(args)
        if args.out is not None and args.out.exists() and not args.overwrite:
            raise UserInputError(f"{args.out}: exists; pass --overwrite to replace the hand-eye calibration")
        if args.sim:
            return _sim(args, board, poses)
        return _robot(args, board, poses)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    except CalibrationAborted as exc:
        print(f"visograsp: calibration aborted: {exc}", file=sys.stderr)
        return EXIT_FAULT


def _board(args: argparse.Namespace) -> CharucoBoardSpec:
    try:
        sx, sy = (int(v) for v in str(args.board).lower().split("x"))
    except ValueError:
        raise UserInputError(f"--board: expected squares as XxY (e.g. 7x5), got {args.board!r}") from None
    for name, value in (("--square-mm", args.square_mm), ("--marker-mm", args.marker_mm)):
        if not np.isfinite(value) or value <= 0.0:
            raise UserInputError(f"{name}: must be a positive number of millimetres, got {value}")
    return CharucoBoardSpec(sx, sy, args.square_mm / 1000.0, args.marker_mm / 1000.0, args.dictionary)


def _poses(args: argparse.Namespace) -> int | None:
    if not args.sim and args.noise != 0.0:
        raise UserInputError("--noise: only for --sim (a real camera brings its own)")
    if args.sim and args.mount_xyz_mm is not None:
        raise UserInputError("--mount-xyz-mm: only for --cell (the simulator has the drawings)")
    if not np.isfinite(args.noise) or args.noise < 0.0:
        raise UserInputError(f"--noise: must be a non-negative number of grey levels, got {args.noise}")
    if args.manual:
        if args.sim:
            raise UserInputError("--manual needs a robot to jog (--cell FILE); --sim plans its views")
        return None
    poses = DEFAULT_POSES if args.poses is None else int(args.poses)
    minimum = SessionSettings().limits.min_poses
    if poses < minimum:
        raise UserInputError(f"--poses: hand-eye calibration needs at least {minimum}, got {poses}")
    return poses


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _report(run: CalibrationRun) -> dict[str, Any]:
    best = run.solution.best
    d = run.solution.diversity
    return {
        "poses": run.calibration.poses,
        "method": best.method,
        "residual_mm": round(best.consistency.position_rms_mm, 4),
        "rotation_residual_deg": round(best.consistency.rotation_rms_deg, 4),
        "methods": {
            m.method: {
                "residual_mm": round(m.consistency.position_rms_mm, 4),
                "rotation_residual_deg": round(m.consistency.rotation_rms_deg, 4),
            }
            for m in run.solution.methods
        },
        "failed_methods": list(run.solution.failed),
        "agreement": {
            "max_rotation_deg": round(run.solution.max_rotation_disagreement_deg, 4),
            "max_translation_mm": round(run.solution.max_translation_disagreement_mm, 4),
        },
        "diversity": {
            "max_pair_angle_deg": round(d.max_pair_angle_deg, 2),
            "informative_pairs": d.informative_pairs,
            "axis_spread": round(d.axis_spread, 4),
        },
        "skipped": run.collection.skipped,
        "T_flange_camera": np.round(run.calibration.T_flange_camera, 6).tolist(),
    }


def _errors(T_tcp_camera: Mat4, T_tcp_camera_true: Mat4) -> dict[str, float]:
    T_delta = invert(T_tcp_camera_true) @ T_tcp_camera
    return {
        "rotation_error_deg": round(float(np.degrees(rotation_angle_rad(np.eye(3), T_delta[:3, :3]))), 4),
        "translation_error_mm": round(1000.0 * float(np.linalg.norm(T_delta[:3, 3])), 4),
    }


def _sim(args: argparse.Namespace, board: CharucoBoardSpec, poses: int | None) -> int:
    from drivers.pybullet.calibration_cell import SimCalibrationCell, SimCalibrationSettings
    from drivers.pybullet.kinematics import T_FLANGE_TCP
    from drivers.pybullet.robot import T_TCP_CAMERA

    sim_settings = SimCalibrationSettings(noise_sigma=float(args.noise), board=board)
    cell = SimCalibrationCell(sim_settings, seed=args.seed)
    try:
        rig = CalibrationRig(board=board, T_tcp_camera_nominal=T_TCP_CAMERA, T_flange_tcp=T_FLANGE_TCP)
        run = run_calibration(
            cell, rig, poses=poses, seed=args.seed, settings=SessionSettings(), log=_progress
        )
    finally:
        cell.close()
    result: dict[str, Any] = {}
    T_true = cell.truth.T_tcp_camera
    result.update(_errors(run.solution.best.T_tool_camera, T_true))
    result.update(_report(run))
    for m in run.solution.methods:
        result["methods"][m.method].update(_errors(m.T_tool_camera, T_true))
    result["image"] = [sim_settings.width_px, sim_settings.height_px]
    result["noise_sigma"] = float(args.noise)
    result["seed"] = args.seed
    result["mount_error"] = {"mm": sim_settings.mount_error_mm, "deg": sim_settings.mount_error_deg}
    if args.out is not None:
        save_hand_eye(args.out, run.calibration, overwrite=args.overwrite)
        result["out"] = str(args.out)
    print(json.dumps(result))
    return 0


def _ask(prompt: str) -> str:
    try:
        return input(prompt)
    except EOFError:
        return "q"


def _nominal_mount(args: argparse.Namespace, loaded: LoadedCell, poses: int | None) -> Mat4 | None:
    """Return the mount that aims the planned views: the drawings (flags), else the current calibration."""
    if args.mount_xyz_mm is not None:
        values = [*args.mount_xyz_mm, *args.mount_rpy_deg]
        if not np.all(np.isfinite(values)):
            raise UserInputError("--mount-xyz-mm/--mount-rpy-deg: must be finite numbers")
        return make_transform(rpy_deg_to_matrix(args.mount_rpy_deg), np.asarray(args.mount_xyz_mm) / 1000.0)
    current = loaded.hand_eye_path()
    if current is not None and current.exists():
        return loaded.T_tcp_camera()
    if poses is None:
        return None
    raise UserInputError(
        "planned views need the camera mount roughly: pass --mount-xyz-mm X Y Z [--mount-rpy-deg R P Y] "
        "(the camera's optical frame in the TCP frame, from the drawings), or sample with --manual"
    )


def _robot(args: argparse.Namespace, board: CharucoBoardSpec, poses: int | None) -> int:
    from drivers.cell_world import CellWorld
    from drivers.robotiq.urcap import UrcapError

    loaded = load_cell(args.cell)
    out = args.out if args.out is not None else loaded.hand_eye_path()
    if out is None:
        raise UserInputError(
            f"{args.cell}: field 'hand_eye' is not set: pass --out FILE for the transform file "
            "(then name it in the cell file's hand_eye)"
        )
    if out.exists() and not args.overwrite:
        raise UserInputError(f"{out}: exists; pass --overwrite to replace the hand-eye calibration")
    rig = CalibrationRig(board, _nominal_mount(args, loaded, poses), loaded.cell.robot.T_flange_tcp.matrix())
    try:
        world = CellWorld.connect(loaded, require_hand_eye=False)
    except (UrcapError, RuntimeError, OSError) as exc:  # DriverUnavailableError is a RuntimeError
        print(f"visograsp: cannot connect to the cell of {args.cell}: {exc}", file=sys.stderr)
        return EXIT_FAULT
    try:
        run = run_calibration(
            world, rig, poses=poses, seed=args.seed, settings=SessionSettings(), log=_progress, ask=_ask
        )
    finally:
        world.close()
    save_hand_eye(out, run.calibration, overwrite=args.overwrite)
    result = _report(run)
    result["out"] = str(out)
    print(json.dumps(result))
    return 0
