"""The calibration procedure on any arm and camera that implement :mod:`drivers.protocols`.

The same code runs on the simulated cell and on the robot. It uses only what a real cell offers: colour
images with their intrinsics, the arm's reported TCP pose and motion state, and the nominal camera mount
(for aiming the planned views only; the solve never sees it). Motions are started and polled, with the
world's clock advanced by :meth:`World.step` (physics in simulation, waiting on hardware); a fault stops
the arm before anything else happens.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from drivers.protocols import MotionError, MotionState, World
from visograsp_bt.calibration.board_pose import BoardPose, BoardPoseSettings, estimate_board_pose
from visograsp_bt.calibration.charuco import CharucoBoardDetector, CharucoBoardSpec
from visograsp_bt.calibration.diversity import DiversityLimits
from visograsp_bt.calibration.planner import ViewPlanSettings, plan_board_views
from visograsp_bt.calibration.solve import CalibrationSample, HandEyeSolution, solve_hand_eye
from visograsp_bt.cell.hand_eye import HandEyeCalibration
from visograsp_bt.core.transforms import Mat4, invert
from visograsp_bt.errors import UserInputError

REFUSALS = frozenset({MotionError.UNREACHABLE, MotionError.OUTSIDE_WORKSPACE, MotionError.JOINT_LIMIT})
"""Motion errors that refuse a target before anything moves: that view is skipped."""

STILL_RADPS = 1e-3
"""Joint speeds below this count as standing still (manual mode samples only a still arm)."""


@dataclass(frozen=True)
class CalibrationRig:
    """What the cell says about the camera and the board before calibration.

    Attributes:
        board: the printed board's layout.
        T_tcp_camera_nominal: the camera mount from the drawings or an earlier calibration; it only aims
            the planned views (None: manual sampling only).
        T_flange_tcp: the TCP in the flange frame (the file stores ``T_flange_camera``).

    """

    board: CharucoBoardSpec
    T_tcp_camera_nominal: Mat4 | None
    T_flange_tcp: Mat4


@dataclass(frozen=True)
class SessionSettings:
    """Timing and acceptance of the procedure.

    Attributes:
        poll_s: world time between motion-state polls (s).
        motion_timeout_s: longest a move to a view may take (s).
        settle_s: wait after a move before the image is taken (vibration, frame latency) (s).
        candidate_factors: plans of ``factor * N`` views are tried in turn until N are reachable.
        plan: where views may be.
        pose: board pose acceptance.
        limits: what the pose set needs.

    """

    poll_s: float = 0.05
    motion_timeout_s: float = 30.0
    settle_s: float = 0.5
    candidate_factors: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0)
    plan: ViewPlanSettings = field(default_factory=ViewPlanSettings)
    pose: BoardPoseSettings = field(default_factory=BoardPoseSettings)
    limits: DiversityLimits = field(default_factory=DiversityLimits)


class CalibrationAborted(Exception):
    """The arm faulted or timed out during the procedure; it has been stopped."""


@dataclass
class Collection:
    """The samples gathered and why other views gave none.

    Attributes:
        samples: the usable poses.
        skipped: one line per view without a sample.

    """

    samples: list[CalibrationSample] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


Log = Callable[[str], None]


def observe(
    world: World, detector: CharucoBoardDetector, settings: BoardPoseSettings
) -> CalibrationSample | str:
    """Take an image now and pair the board pose in it with the arm's reported TCP pose (or say why not)."""
    T_base_tcp = world.arm.tcp_pose()
    frame = world.camera.capture()
    detection = detector.detect(frame.color)
    if detection is None:
        return "no board corner detected"
    if detector.corners_collinear(detection):
        return "board corners collinear"
    pose = estimate_board_pose(detection, world.camera.intrinsics, settings=settings)
    if not isinstance(pose, BoardPose):
        return pose
    return CalibrationSample(T_base_tcp, pose.T_camera_board, pose.reprojection_rms_px, pose.corners)


def wait_for_motion(world: World, settings: SessionSettings) -> MotionState:
    """Step the world until the current motion ends; stop the arm and raise on timeout."""
    t_end = world.now_s() + settings.motion_timeout_s
    state = world.arm.motion_state()
    while state.active:
        if world.now_s() > t_end:
            world.arm.stop()
            raise CalibrationAborted(
                f"motion did not finish within {settings.motion_timeout_s:g} s; arm stopped"
            )
        world.step(settings.poll_s)
        state = world.arm.motion_state()
    return state


def _move(world: World, start: MotionState, settings: SessionSettings) -> str | None:
    """Finish a started motion: None when reached, a reason when refused; raises on a fault."""
    if start.error in REFUSALS:
        return start.message or start.error.name
    state = wait_for_motion(world, settings) if start.active else start
    if state.reached:
        world.step(settings.settle_s)
        return None
    world.arm.stop()
    raise CalibrationAborted(f"motion failed ({state.error.name}: {state.message}); arm stopped")


def _nominal_mount(rig: CalibrationRig) -> Mat4:
    if rig.T_tcp_camera_nominal is None:
        raise UserInputError(
            "planned views need the camera mount roughly (from the drawings); or sample manually"
        )
    return rig.T_tcp_camera_nominal


def locate_board(
    world: World, rig: CalibrationRig, detector: CharucoBoardDetector, settings: SessionSettings
) -> Mat4:
    """Board pose in the base frame from the current view through the nominal mount (for aiming views).

    Raises:
        UserInputError: the board is not seen well enough from here, or the rig has no nominal mount.

    """
    T_tcp_camera = _nominal_mount(rig)
    sample = observe(world, detector, settings.pose)
    if isinstance(sample, str):
        raise UserInputError(
            f"the camera does not see the board from the start pose ({sample}); "
            "move the arm so that the whole board is in view, 0.3-0.6 m away"
        )
    return sample.T_base_tool @ T_tcp_camera @ sample.T_camera_board


def plan_reachable_views(
    world: World, rig: CalibrationRig, T_base_board: Mat4, count: int, *, seed: int, settings: SessionSettings
) -> list[Mat4]:
    """TCP poses of ``count`` well-spread views the arm can reach (fewer if the plans run out)."""
    T_tcp_camera = _nominal_mount(rig)
    T_camera_tcp = invert(T_tcp_camera)
    reference = (world.arm.tcp_pose() @ T_tcp_camera)[:3, 3] - T_base_board[:3, 3]
    reachable: list[Mat4] = []
    for factor in settings.candidate_factors:
        views = plan_board_views(
            T_base_board,
            rig.board.center_board,
            reference,
            int(np.ceil(factor * count)),
            seed=seed,
            settings=settings.plan,
        )
        tcp_poses = [T_base_camera @ T_camera_tcp for T_base_camera in views]
        reachable = [T for T in tcp_poses if world.arm.solve_ik(T) is not None]
        if len(reachable) >= count:
            keep = np.round(np.linspace(0, len(reachable) - 1, count)).astype(int)
            return [reachable[i] for i in keep]
    return reachable


def collect_planned(
    world: World, rig: CalibrationRig, count: int, *, seed: int, settings: SessionSettings, log: Log
) -> Collection:
    """Visit ``count`` planned views from the current (start) pose, sample each, return to the start."""
    detector = CharucoBoardDetector(rig.board)
    T_base_board = locate_board(world, rig, detector, settings)
    q_start = world.arm.joint_state().positions.copy()
    targets = plan_reachable_views(world, rig, T_base_board, count, seed=seed, settings=settings)
    if len(targets) < count:
        log(f"only {len(targets)} of {count} planned views are reachable")
    collection = Collection()
    for i, T_base_tcp in enumerate(targets, start=1):
        refused = _move(world, world.arm.move_to_pose(T_base_tcp), settings)
        sample = observe(world, detector, settings.pose) if refused is None else refused
        if isinstance(sample, str):
            collection.skipped.append(f"view {i}: {sample}")
            log(f"view {i}/{len(targets)}: skipped ({sample})")
        else:
            collection.samples.append(sample)
            log(
                f"view {i}/{len(targets)}: {sample.corners} corners, "
                f"reprojection {sample.reprojection_rms_px:.2f} px"
            )
    if _move(world, world.arm.move_to_joints(q_start), settings) is not None:
        log("could not return to the start pose")
    return collection


def collect_manual(
    world: World, rig: CalibrationRig, ask: Callable[[str], str], *, settings: SessionSettings, log: Log
) -> Collection:
    """Sample wherever the user has jogged the arm: Enter samples, ``q`` ends (nothing moves the arm here)."""
    detector = CharucoBoardDetector(rig.board)
    collection = Collection()
    while True:
        answer = ask(
            f"{len(collection.samples)} poses so far; jog the arm to a new view of the board and press Enter "
            "(q + Enter to finish): "
        )
        if answer.strip().lower() in {"q", "quit"}:
            return collection
        if np.abs(world.arm.joint_state().velocities).max() > STILL_RADPS:
            log("the arm is moving; wait until it stands still")
            continue
        sample = observe(world, detector, settings.pose)
        if isinstance(sample, str):
            collection.skipped.append(
                f"pose {len(collection.samples) + len(collection.skipped) + 1}: {sample}"
            )
            log(f"no sample here: {sample}")
        else:
            collection.samples.append(sample)
            log(
                f"pose {len(collection.samples)}: {sample.corners} corners, "
                f"reprojection {sample.reprojection_rms_px:.2f} px"
            )


def calibration_result(
    samples: list[CalibrationSample], rig: CalibrationRig, *, settings: SessionSettings
) -> tuple[HandEyeSolution, HandEyeCalibration]:
    """Solve and package the result for the transform file.

    ``T_flange_camera = T_flange_tcp @ T_tcp_camera``.

    Raises:
        DegeneratePoseSetError: the poses cannot determine the transform (the message says what to add).

    """
    solution = solve_hand_eye(samples, limits=settings.limits)
    best = solution.best
    calibration = HandEyeCalibration(
        T_flange_camera=rig.T_flange_tcp @ best.T_tool_camera,
        method=best.method,
        poses=len(samples),
        residual_mm=best.consistency.position_rms_mm,
        rotation_residual_deg=best.consistency.rotation_rms_deg,
        created=datetime.now(UTC).isoformat(timespec="seconds"),
    )
    return solution, calibration


@dataclass(frozen=True)
class CalibrationRun:
    """The outcome of one calibration.

    Attributes:
        solution: every method's answer.
        calibration: what goes into the transform file.
        collection: the samples and the skipped views.

    """

    solution: HandEyeSolution
    calibration: HandEyeCalibration
    collection: Collection


def run_calibration(
    world: World,
    rig: CalibrationRig,
    *,
    poses: int | None,
    seed: int,
    settings: SessionSettings,
    log: Log,
    ask: Callable[[str], str] | None = None,
) -> CalibrationRun:
    """Collect samples (``poses`` planned views, or manual ones through ``ask`` if None) and solve.

    Raises:
        UserInputError: the board is not in view at the start, or the poses are degenerate
            (:class:`~visograsp_bt.calibration.diversity.DegeneratePoseSetError`).
        CalibrationAborted: the arm faulted; it has been stopped.

    """
    if poses is None:
        if ask is None:
            raise ValueError("manual calibration needs a prompt function")
        collection = collect_manual(world, rig, ask, settings=settings, log=log)
    else:
        collection = collect_planned(world, rig, poses, seed=seed, settings=settings, log=log)
    solution, calibration = calibration_result(collection.samples, rig, settings=settings)
    return CalibrationRun(solution, calibration, collection)
