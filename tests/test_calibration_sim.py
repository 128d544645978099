"""Hand-eye calibration on rendered ChArUco boards.

Detection accuracy, the solve against the simulator's true camera mount, the degenerate-set refusal,
manual sampling and the transform file round trip.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import cast

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drivers.protocols import Arm, MotionError, MotionState
from drivers.pybullet.calibration_cell import SimCalibrationCell, SimCalibrationSettings
from drivers.pybullet.charuco_board import board_on_table
from drivers.pybullet.kinematics import T_FLANGE_TCP
from drivers.pybullet.robot import T_TCP_CAMERA
from visograsp_bt.calibration.board_pose import opencv_camera_matrix
from visograsp_bt.calibration.charuco import CharucoBoardDetector, CharucoBoardSpec
from visograsp_bt.calibration.diversity import DegeneratePoseSetError
from visograsp_bt.calibration.session import (
    CalibrationAborted,
    CalibrationRig,
    SessionSettings,
    locate_board,
    plan_reachable_views,
    run_calibration,
)
from visograsp_bt.calibration.solve import HAND_EYE_METHODS
from visograsp_bt.cell.hand_eye import load_hand_eye
from visograsp_bt.cli import main
from visograsp_bt.core.transforms import Mat4, apply, invert, make_transform, rotation_angle_rad

SPEC = CharucoBoardSpec()
RIG = CalibrationRig(board=SPEC, T_tcp_camera_nominal=T_TCP_CAMERA, T_flange_tcp=T_FLANGE_TCP)


@pytest.mark.parametrize("supersample", [1, 2])
def test_rendered_board_is_detected_where_the_pinhole_model_puts_it(supersample: int) -> None:
    """Every corner of a rendered board is found, unbiased, where the pinhole model projects it."""
    settings = SimCalibrationSettings(supersample=supersample)
    cell = SimCalibrationCell(settings, seed=0)
    try:
        frame = cell.camera.capture()
        detection = CharucoBoardDetector(SPEC).detect(frame.color)
        T_world_camera = cell.arm.tcp_pose() @ cell.truth.T_tcp_camera
    finally:
        cell.close()
    assert frame.color.shape == (480, 640, 3)
    assert detection is not None and len(detection.ids) == 24  # every inner corner of the 7x5 board
    T_world_board = board_on_table(SPEC, (0.0, 0.0), 0.0, thickness_m=settings.plate.thickness_m)
    p_camera = apply(invert(T_world_camera) @ T_world_board, detection.object_points_board)
    K = opencv_camera_matrix(frame.intrinsics)
    projected = (p_camera @ K.T)[:, :2] / p_camera[:, 2:3]
    offset = detection.image_points_px - projected
    # No bias in either axis (TinyRenderer's images were 0.5 px off before rendering.SAMPLE_SHIFT_PX).
    assert np.all(np.abs(offset.mean(axis=0)) < 0.1)
    assert np.sqrt(np.mean(np.sum(offset**2, axis=1))) < (0.5 if supersample == 1 else 0.3)


def _errors(T_tcp_camera: Mat4, T_true: Mat4) -> tuple[float, float]:
    rot = float(np.degrees(rotation_angle_rad(T_tcp_camera[:3, :3], T_true[:3, :3])))
    return rot, 1000.0 * float(np.linalg.norm(T_tcp_camera[:3, 3] - T_true[:3, 3]))


def test_sim_command_meets_the_target_and_writes_a_loadable_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The --sim command meets 1 mm / 0.2 deg, its file loads back, and it is not overwritten unasked."""
    out = tmp_path / "hand_eye.yaml"
    argv = ["calibrate", "hand-eye", "--sim", "--poses", "6", "--seed", "1", "--out", str(out)]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["poses"] == 6 and result["method"] in HAND_EYE_METHODS
    assert result["rotation_error_deg"] <= 0.2 and result["translation_error_mm"] <= 1.0
    assert 0.0 < result["residual_mm"] < 1.0 and set(result["methods"]) == set(HAND_EYE_METHODS)
    calibration = load_hand_eye(out)
    np.testing.assert_allclose(calibration.T_flange_camera, result["T_flange_camera"], atol=1e-6)
    assert calibration.method == result["method"] and calibration.poses == 6
    assert calibration.residual_mm == pytest.approx(result["residual_mm"], abs=1e-4)
    before = out.read_bytes()
    assert main(argv) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before


def _jog_through(cell: SimCalibrationCell, tcp_poses: list[Mat4]) -> Callable[[str], str]:
    """Act as a user who jogs the arm to each pose in turn, presses Enter there, then types q."""
    remaining = list(tcp_poses)

    def ask(prompt: str) -> str:
        if not remaining:
            return "q"
        q = cell.arm.solve_ik(remaining.pop(0))
        assert q is not None
        cell.teleport_to_joints(q)
        return ""

    return ask


def test_manual_sampling_of_jogged_poses_recovers_the_true_mount() -> None:
    """Manual mode samples where the arm was jogged and recovers the true mount."""
    cell = SimCalibrationCell(SimCalibrationSettings(), seed=2)
    try:
        settings = SessionSettings()
        T_base_board = locate_board(cell, RIG, CharucoBoardDetector(SPEC), settings)
        views = plan_reachable_views(cell, RIG, T_base_board, 6, seed=5, settings=settings)
        run = run_calibration(
            cell,
            RIG,
            poses=None,
            seed=0,
            settings=settings,
            log=lambda _: None,
            ask=_jog_through(cell, views),
        )
        truth = cell.truth.T_tcp_camera
    finally:
        cell.close()
    assert len(run.collection.samples) == 6
    rot, trans = _errors(invert(T_FLANGE_TCP) @ run.calibration.T_flange_camera, truth)
    assert rot <= 0.2 and trans <= 1.0
    assert rot < _errors(T_TCP_CAMERA, truth)[0] / 5  # far closer than the drawings (2 deg off)


def test_rendered_views_rolled_about_the_optical_axis_only_are_refused() -> None:
    """Rendered views that only roll about the optical axis are refused as degenerate."""
    cell = SimCalibrationCell(SimCalibrationSettings(), seed=3)
    try:
        T_world_camera = cell.arm.tcp_pose() @ T_TCP_CAMERA
        rolled = [
            T_world_camera
            @ make_transform(Rotation.from_euler("z", angle, degrees=True).as_matrix())
            @ invert(T_TCP_CAMERA)
            for angle in (-30.0, 0.0, 20.0, 45.0)
        ]
        with pytest.raises(DegeneratePoseSetError, match="nearly one axis.*perpendicular"):
            run_calibration(
                cell,
                RIG,
                poses=None,
                seed=0,
                settings=SessionSettings(),
                log=lambda _: None,
                ask=_jog_through(cell, rolled),
            )
    finally:
        cell.close()


class _ArmThatFaults:
    """The simulated arm, except that every motion ends in a protective stop."""

    def __init__(self, arm: Arm) -> None:
        self._arm = arm
        self.stops = 0
        self.T_tcp_camera = arm.T_tcp_camera

    def __getattr__(self, name: str) -> object:
        return getattr(self._arm, name)

    def motion_state(self) -> MotionState:
        return MotionState(
            active=False, reached=False, error=MotionError.COLLISION, message="protective stop"
        )

    def stop(self) -> None:
        self.stops += 1
        self._arm.stop()


def test_a_protective_stop_stops_the_arm_and_aborts() -> None:
    """A fault during a move stops the arm and aborts the calibration with the driver's message."""
    cell = SimCalibrationCell(SimCalibrationSettings(), seed=4)
    arm = _ArmThatFaults(cell.arm)
    cell.arm = cast(Arm, arm)
    try:
        with pytest.raises(CalibrationAborted, match="COLLISION: protective stop"):
            run_calibration(cell, RIG, poses=5, seed=0, settings=SessionSettings(), log=lambda _: None)
    finally:
        cell.close()
    assert arm.stops == 1
