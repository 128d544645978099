"""Hand-eye solve, pose-diversity check and view planner on synthetic poses (no rendering)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visograsp_bt.calibration.charuco import CharucoBoardSpec
from visograsp_bt.calibration.diversity import DegeneratePoseSetError, check_pose_diversity
from visograsp_bt.calibration.planner import plan_board_views
from visograsp_bt.calibration.solve import HAND_EYE_METHODS, CalibrationSample, solve_hand_eye
from visograsp_bt.cli import main
from visograsp_bt.core.transforms import invert, make_transform, rotation_angle_rad
from visograsp_bt.errors import UserInputError

T_TOOL_CAMERA = make_transform(Rotation.from_rotvec([0.02, -0.03, 0.01]).as_matrix(), [0.004, 0.075, -0.08])
T_BASE_BOARD = make_transform(np.diag([1.0, -1.0, -1.0]), [0.6, 0.1, 0.0])


def _samples(
    T_base_tool: list[np.ndarray], *, noise_m: float = 0.0, seed: int = 0
) -> list[CalibrationSample]:
    """Board poses each camera would see, with optional noise on the board position and orientation."""
    rng = np.random.default_rng(seed)
    out = []
    for T in T_base_tool:
        T_camera_board = invert(T_TOOL_CAMERA) @ invert(T) @ T_BASE_BOARD
        if noise_m > 0.0:
            dR = Rotation.from_rotvec(rng.normal(0.0, noise_m / 0.4, 3)).as_matrix()
            T_camera_board = make_transform(dR, rng.normal(0.0, noise_m, 3)) @ T_camera_board
        out.append(CalibrationSample(T, T_camera_board, 0.1, 24))
    return out


def _spread_poses(n: int, seed: int = 1) -> list[np.ndarray]:
    """Tool poses whose cameras look at the board from well-spread views (the planner's)."""
    views = plan_board_views(T_BASE_BOARD, [0.14, 0.1, 0.0], [-1.0, 0.0, 0.0], n, seed=seed)
    return [T_base_camera @ invert(T_TOOL_CAMERA) for T_base_camera in views]


def test_every_method_recovers_an_exact_transform() -> None:
    """All five methods return the true mount from exact board poses; the board stays put."""
    solution = solve_hand_eye(_samples(_spread_poses(8)))
    assert {m.method for m in solution.methods} == set(HAND_EYE_METHODS)
    for m in solution.methods:
        np.testing.assert_allclose(m.T_tool_camera, T_TOOL_CAMERA, atol=1e-9)
        assert m.consistency.position_rms_mm < 1e-6
    assert solution.max_translation_disagreement_mm < 1e-6
    np.testing.assert_allclose(solution.best.consistency.T_base_board, T_BASE_BOARD, atol=1e-9)


def test_noisy_board_poses_give_small_error_and_matching_residual() -> None:
    """With 0.5 mm board noise the error stays small and the residual reflects the noise."""
    solution = solve_hand_eye(_samples(_spread_poses(15), noise_m=0.0005, seed=3))
    best = solution.best
    assert np.degrees(rotation_angle_rad(best.T_tool_camera[:3, :3], T_TOOL_CAMERA[:3, :3])) < 0.2
    assert np.linalg.norm(best.T_tool_camera[:3, 3] - T_TOOL_CAMERA[:3, 3]) < 0.002
    # The residual sees the noise: board spread of the order of the 0.5 mm per axis put in.
    assert 0.2 < best.consistency.position_rms_mm < 3.0
    assert best.consistency.position_rms_mm == min(m.consistency.position_rms_mm for m in solution.methods)


def test_pure_translations_are_refused_with_what_to_add() -> None:
    """Poses that only translate are refused with advice to tilt and roll the camera."""
    T0 = _spread_poses(1)[0]
    poses = [make_transform(T0[:3, :3], T0[:3, 3] + [0.05 * i, 0.02 * i, 0.0]) for i in range(6)]
    with pytest.raises(DegeneratePoseSetError, match="differ too little in rotation.*tilt the camera"):
        solve_hand_eye(_samples(poses))


def test_rotations_about_one_axis_are_refused_naming_the_axis() -> None:
    """Poses rotated about one tool axis only are refused, naming that axis."""
    T0 = _spread_poses(1)[0]
    poses = [
        T0 @ make_transform(Rotation.from_euler("z", 20.0 * i, degrees=True).as_matrix()) for i in range(6)
    ]
    with pytest.raises(
        DegeneratePoseSetError, match=r"nearly one axis \(tool-frame axis \[[+-]0.00, [+-]0.00, \+1.00\]"
    ):
        check_pose_diversity(poses)


def test_too_few_poses_are_refused() -> None:
    """Fewer than the minimum number of poses is refused."""
    with pytest.raises(DegeneratePoseSetError, match="at least 4 poses"):
        check_pose_diversity(_spread_poses(3))


def test_planned_views_look_at_the_board_from_spread_tilts_and_rolls() -> None:
    """Planned views aim at the board centre within the tilt and distance band, well spread."""
    center = T_BASE_BOARD[:3, :3] @ np.array([0.14, 0.1, 0.0]) + T_BASE_BOARD[:3, 3]
    views = plan_board_views(T_BASE_BOARD, [0.14, 0.1, 0.0], [-1.0, 0.0, 0.0], 12, seed=0)
    normal = -T_BASE_BOARD[:3, 2]
    tilts, distances = [], []
    for T in views:
        to_center = center - T[:3, 3]
        distances.append(np.linalg.norm(to_center))
        np.testing.assert_allclose(T[:3, 2], to_center / np.linalg.norm(to_center), atol=1e-9)
        tilts.append(np.degrees(np.arccos(float(-T[:3, 2] @ normal))))
    assert 15.0 - 1e-6 <= min(tilts) and max(tilts) <= 40.0 + 1e-6 and max(tilts) - min(tilts) > 15.0
    assert 0.35 - 1e-9 <= min(distances) and max(distances) <= 0.5 + 1e-9
    d = check_pose_diversity(views)
    assert d.axis_spread > 0.1 and d.informative_pairs > 50


def test_board_spec_refuses_bad_layouts() -> None:
    """Board layouts OpenCV cannot use are refused naming the problem."""
    with pytest.raises(UserInputError, match="marker size"):
        CharucoBoardSpec(marker_m=0.05)
    with pytest.raises(UserInputError, match="dictionary"):
        CharucoBoardSpec(dictionary="DICT_NOPE")
    with pytest.raises(UserInputError, match="more than DICT_4X4_50"):
        CharucoBoardSpec(squares_x=12, squares_y=10, dictionary="DICT_4X4_50")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--sim", "--poses", "2"], "--poses: hand-eye calibration needs at least 4"),
        (["--sim", "--noise", "-1"], "--noise: must be a non-negative"),
        (["--sim", "--manual"], "--manual needs a robot"),
        (["--sim", "--board", "7by5"], "--board: expected squares as XxY"),
        (["--sim", "--square-mm", "0"], "--square-mm: must be a positive"),
        (["--cell", "cells/none.yaml", "--noise", "2"], "--noise: only for --sim"),
        (["--cell", "cells/none.yaml"], "cells/none.yaml: no such cell file"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Bad command-line values exit 2 with a message and no traceback."""
    assert main(["calibrate", "hand-eye", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
