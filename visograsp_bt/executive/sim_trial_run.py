"""One simulated trial of a tree on a scene: what ``visograsp run`` and ``visograsp bench`` execute.

Builds the world and the referee (:class:`drivers.pybullet.trial.SimTrial`), the services the leaves
use (AMOV3D, the grasp generator, the RT-UMGF buffer), loads the tree, runs it with the tick log, the
MCAP recording and the experimenter (:class:`TrialReferee`) attached, and writes ``result.json``.

On the sim clock the runner steps physics between ticks; on the wall clock the world steps itself in
real time on its own thread (:class:`drivers.pybullet.realtime.RealtimeSimWorld`) and the tree ticks
at 10 Hz of the wall clock, as on the robot. The decision logic receives only a
:class:`drivers.facade.WorldView` of the world's devices and these services; the referee's true boxes
are computed only for a tree with a leaf defined with them (Breyer's baseline).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.protocols import Arm, Camera, Gripper, World
from drivers.pybullet.camera import SimCameraConfig
from drivers.pybullet.depth_noise import FEMTO_MEGA_EDGES, FEMTO_MEGA_NOISE
from drivers.pybullet.occluded_check import hidden_rearrangement
from drivers.pybullet.realtime import RealtimeSimWorld
from drivers.pybullet.trial import SimTrial
from drivers.pybullet.world import SimWorldConfig
from drivers.safety import DryRunGripper, SafeArm, SafetyLimits
from visograsp_bt import REPO_ROOT
from visograsp_bt.core.types import OrientedBox
from visograsp_bt.core.view_change import ViewCounter
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.clock import Clock, SimClock, WallClock
from visograsp_bt.executive.loader import LoadedTree, load_tree
from visograsp_bt.executive.observers import Observer, TickInfo, TickLogger
from visograsp_bt.executive.progress import ProgressPrinter
from visograsp_bt.executive.recorder import LiveOptions
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.run_keys import PROVIDED_KEYS
from visograsp_bt.executive.runner import EndReason, run_tree
from visograsp_bt.executive.sim_recording import execution_thresholds, trial_recorders
from visograsp_bt.executive.trial_referee import RefereedWorld, TrialReferee
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.grasping.generator import GraspGenerator
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
from visograsp_bt.perception.profiles import DEFAULT_PROFILE, apply_profile, perception_profile
from visograsp_bt.planning.failure_memory import repeated_failures
from visograsp_bt.scenes.rearrange import rearrange_scene
from visograsp_bt.scenes.schema import Scene

DEFAULT_TREE = REPO_ROOT / "trees" / "viso_grasp.yaml"
"""The paper's strategy."""




@dataclass(frozen=True)
class TrialOptions:
    """Everything one trial needs besides the scene.

    Attributes:
        tree: tree file.
        seed: trial seed (initial-view jitter, depth noise, simulated-VLM confusions).
        overrides: ``--set`` parameter overrides of the tree.
        perception: AMOV3D backends.
        grasp_checkpoint: a learned grasp generator's checkpoint (local path); the geometric one when None.
        depth_noise: switch the simulated depth noise on (VGN's model).
        perception_profile: ``ideal`` or ``realistic`` (:mod:`visograsp_bt.perception.profiles`).
        rearrange_seed: re-arrange the scene with this seed before the trial
            (:func:`visograsp_bt.scenes.rearrange.rearrange_scene`); None: the scene as written.
        max_sim_time_s: sim-time budget of the trial (s).
        progress: print progress lines to stderr.
        record: write ``run.mcap``.
        live: also serve the recording's channels live (foxglove-sdk WebSocket server).
        clock: "sim" (the runner steps physics between ticks) or "wall" (the world moves by itself in
            real time; the budget is then wall seconds).
        dry_run: print the commands that would move the arm or gripper instead of sending them.
        clock_rate: on the wall clock, run seconds per wall second, in (0, 1]: below 1 the real-time
            world moves in slow motion, for a machine that cannot step physics in real time.

    """

    tree: Path = DEFAULT_TREE
    seed: int = 0
    overrides: Mapping[str, str] = field(default_factory=dict)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    grasp_checkpoint: str | None = None
    depth_noise: bool = False
    perception_profile: str = DEFAULT_PROFILE
    rearrange_seed: int | None = None
    max_sim_time_s: float = 240.0
    progress: bool = True
    record: bool = True
    live: LiveOptions | None = None
    clock: str = "sim"
    dry_run: bool = False
    clock_rate: float = 1.0


CLOCKS = ("sim", "wall")
"""Values of ``TrialOptions.clock``."""


class DryRunWorld:
    """``--dry-run``: the safety layer's dry run in front of the arm and the gripper of ``world``.

    Every motion and gripper command is checked and logged (``log``) and none is sent
    (:class:`drivers.safety.SafeArm`, :class:`drivers.safety.DryRunGripper`); state, camera and clock
    pass through.

    Args:
        world: the world.
        limits: the safety layer's limits (in simulation: :meth:`SimWorldConfig.safety_limits`).
        log: receives one line per command.
    """

    def __init__(self, world: World, limits: SafetyLimits, log: Callable[[str], None]) -> None:
        self._world = world
        self.arm: Arm = SafeArm(world.arm, limits, dry_run=True, log=log)
        self.gripper: Gripper = DryRunGripper(world.gripper, log=log)
        self.camera: Camera = world.camera

    def now_s(self) -> float:
        """Return the world's clock."""
        return self._world.now_s()

    def step(self, dt_s: float) -> None:
        """Advance the world (nothing is commanded)."""
        self._world.step(dt_s)

    def close(self) -> None:
        """Close the world."""
        self._world.close()


class _RunStats:
    """Observer counting views and VLM questions, and naming the current target for progress lines."""

    def __init__(self) -> None:
        self.views = 0
        self.vlm_calls = 0
        self.perception_updates = 0
        self.frame_tick_ms: list[float] = []
        self._views = ViewCounter()
        self.labels: dict[int, str] = {}

    def on_tick(self, info: TickInfo) -> None:
        """Count what this tick wrote."""
        written = info.written
        frame = written.get("frame")
        if frame is not None:
            self.frame_tick_ms.append(info.wall_ms)
            self._views.accept(frame.T_world_camera)
            self.views = self._views.count
        if "perception" in written:
            self.perception_updates += 1
        if "vlm_log" in written:
            self.vlm_calls += 1
        for obj in written.get("objects") or ():
            self.labels[obj.object_id] = obj.label

    def close(self) -> None:
        """Nothing to release."""


class _ProgressWithLabels(ProgressPrinter):
    """Progress lines with the current target's label instead of its id."""

    def __init__(self, stats: _RunStats) -> None:
        super().__init__(keys=("current_target_id", "grasp_attempt"))
        self.stats = stats

    def on_tick(self, info: TickInfo) -> None:
        """Print when the branch, the current target or the attempt changes."""
        current = info.blackboard.get("current_target_id")
        attempt = info.blackboard.get("grasp_attempt") or {}
        view = {
            **dict(info.blackboard),
            "current_target_id": current if current is None else self.stats.labels.get(current, current),
            "grasp_attempt": attempt.get("number", 0),
        }
        super().on_tick(TickInfo(**{**info.__dict__, "blackboard": view}))


PRIVILEGED_NEIGHBOUR_M = 0.15
"""Breyer's baseline is given the boxes of the objects this close to the target's box (gap, m)."""


def privileged_target_boxes(
    trial: SimTrial, *, radius_m: float = PRIVILEGED_NEIGHBOUR_M
) -> dict[str, OrientedBox]:
    """PRIVILEGED INPUT of Breyer's baseline only (hand-annotated in the paper): the referee's true boxes
    of the target and of the objects whose axis-aligned boxes lie within ``radius_m`` of the target's.
    """
    boxes = trial.referee.ground_truth_boxes()
    if trial.scene.target not in boxes:
        return {}
    lo, hi = boxes[trial.scene.target].corners().min(axis=0), boxes[trial.scene.target].corners().max(axis=0)

    def gap_m(box: OrientedBox) -> float:
        c = box.corners()
        return float(np.linalg.norm(np.maximum(0.0, np.maximum(c.min(axis=0) - hi, lo - c.max(axis=0)))))

    return {label: box for label, box in boxes.items() if gap_m(box) <= radius_m}


def privileged_services(trial: SimTrial, tree: LoadedTree) -> dict[str, Any]:
    """Return the referee's ground truth that the tree's leaves are defined with (``Leaf.PRIVILEGED``).

    Only Breyer's baseline declares ``privileged_target_boxes``; for every other tree this is empty and
    the true boxes are never computed.
    """
    declared = set().union(*(getattr(node, "PRIVILEGED", frozenset()) for node in tree.root.iterate()))
    if "privileged_target_boxes" not in declared:
        return {}
    return {"privileged_target_boxes": privileged_target_boxes(trial)}


def rearranged(
    scene: Scene, options: TrialOptions, world_config: SimWorldConfig, *, hidden_target: bool
) -> Scene:
    """The scene re-arranged with ``options.rearrange_seed`` so that its target stays hidden.

    Scenes whose target is chosen after settling (random piles) take the first arrangement; others
    the first that still hides the target from this trial's start view
    (:func:`drivers.pybullet.occluded_check.hidden_rearrangement`), or the scene as written.
    """
    assert options.rearrange_seed is not None
    if hidden_target:
        return rearrange_scene(scene, options.rearrange_seed)
    return hidden_rearrangement(
        scene, options.rearrange_seed, trial_seed=options.seed, world_config=world_config
    )[0]


def camera_config(options: TrialOptions) -> SimCameraConfig:
    """The wrist camera of a trial: VGN's depth noise (``depth_noise``) or the profile's sensor noise.

    Raises:
        UserInputError: an unknown profile, or ``depth_noise`` together with a noisy profile.

    """
    profile = perception_profile(options.perception_profile)
    if profile.sensor_noise and options.depth_noise:
        raise UserInputError(
            f"--depth-noise and --perception-profile {profile.name} both set the depth noise; give one"
        )
    if profile.sensor_noise:
        return SimCameraConfig(depth_noise=True, noise=FEMTO_MEGA_NOISE, edges=FEMTO_MEGA_EDGES)
    return SimCameraConfig(depth_noise=options.depth_noise)


def build_services(trial: SimTrial, options: TrialOptions, camera: Any = None) -> dict[str, Any]:
    """Build the services the leaves receive in ``setup`` (perception, grasp generation and fusion).

    Args:
        trial: the trial.
        options: backends and perception profile.
        camera: the camera whose frames the simulated detector explains (the real-time world's
            streaming camera; the trial's camera when None).

    """
    profile = perception_profile(options.perception_profile)
    perception = apply_profile(options.perception, profile, options.seed)
    source = (camera or trial.world.camera).last_segmentation
    amov3d = build_amov3d(perception, segmentation_source=source)
    generator: GraspGenerator
    if options.grasp_checkpoint:
        from visograsp_bt.grasping.learned_generator import LearnedGraspGenerator

        generator = LearnedGraspGenerator(options.grasp_checkpoint)
    else:
        generator = GeometricGraspGenerator()
    return {
        "amov3d": amov3d,
        "grasp_generator": generator,
        "grasp_buffer": GraspBuffer(generator.num_bins),
        "vlm_blocking": options.perception.vlm != "http",
    }


def trial_clock(trial: SimTrial, options: TrialOptions) -> tuple[Clock, RealtimeSimWorld | None, Any]:
    """Return the run's clock, the real-time world (wall clock only) and the referee for the tick thread.

    On the sim clock the trial's world and referee are used as they are; on the wall clock the world
    steps itself on its thread and the referee is called through the world's lock.
    """
    if options.clock == "sim":
        return SimClock(trial.world.now_s()), None, trial.referee
    wall = WallClock(rate=options.clock_rate)
    realtime = RealtimeSimWorld(trial.world, wall.now_s)
    return wall, realtime, realtime.serialised(trial.referee)


def run_trial(
    scene: Scene,
    options: TrialOptions,
    out_dir: Path | None,
    *,
    hidden_target: bool = False,
    observers: Sequence[Observer] = (),
) -> RunResult:
    """Run one trial and write its files to ``out_dir`` (nothing written when None).

    Args:
        scene: the validated scene.
        options: tree, seed, backends and budgets.
        out_dir: where ``result.json``, ``ticks.jsonl`` and ``run.mcap`` go.
        hidden_target: choose the target after settling (generated random scenes).
        observers: more observers to attach after the trial's own (e.g. a benchmark's timer).

    Returns:
        The run's result (also written as ``out_dir/result.json``).

    Raises:
        UserInputError: a bad tree file, override, scene or model path.

    """
    t0 = time.perf_counter()
    if options.clock not in CLOCKS:
        raise ValueError(f"clock must be one of {CLOCKS}, not {options.clock!r}")
    tree = load_tree(options.tree, overrides=options.overrides, provided_keys=PROVIDED_KEYS)
    world_config = SimWorldConfig(camera=camera_config(options))
    if options.rearrange_seed is not None:
        scene = rearranged(scene, options, world_config, hidden_target=hidden_target)
    trial = SimTrial.create(scene, seed=options.seed, world_config=world_config, hidden_target=hidden_target)
    scene = trial.scene
    clock, realtime, referee = trial_clock(trial, options)
    try:
        world = RefereedWorld(realtime or trial.world, trial.referee)
        supervisor = TrialReferee(world, referee)
        stats = _RunStats()
        attached: list[Observer] = [stats, supervisor]
        if (out_dir is not None and options.record) or options.live is not None:
            attached += trial_recorders(
                realtime or trial.world,  # type: ignore[arg-type]  # the real-time world serialises pybullet
                referee,
                supervisor,
                out_dir if options.record else None,
                thresholds=execution_thresholds(tree.parameters),
                live=options.live,
            )
        if out_dir is not None:
            attached.insert(2, TickLogger(out_dir, tree.name))
        attached += observers
        if options.progress:
            attached.append(_ProgressWithLabels(stats))
        services = build_services(trial, options, camera=realtime.camera if realtime else None)
        privileged = privileged_services(trial, tree)
        driven: World = world  # type: ignore[assignment]
        if options.dry_run:
            driven = DryRunWorld(
                driven, world_config.safety_limits(), lambda line: print(line, file=sys.stderr, flush=True)
            )
        if realtime is not None:
            realtime.start()
        outcome = run_tree(
            tree,
            driven,
            clock=clock,
            stop_when=supervisor.stop_condition,
            observers=attached,
            max_sim_time_s=options.max_sim_time_s,
            initial_blackboard={"target_label": scene.target, "view_center": trial.workspace_center_world},
            services=services,
            privileged_services=privileged,
        )
        abort = referee.abort_reason
        if abort is None and not referee.target_held:
            abort = f"{outcome.reason.value}: {outcome.detail}" if outcome.detail else outcome.reason.value
        result = RunResult.from_outcome(
            outcome,
            scene=scene.name,
            tree=str(options.tree),
            seed=options.seed,
            target=scene.target,
            final_success=bool(referee.target_held),
            grasp_attempts=referee.attempts,
            grasp_successes=referee.successful_grasps,
            aborted=not referee.target_held,
            abort_reason="" if referee.target_held else str(abort),
            events=supervisor.events,
            views=stats.views,
            camera_path_m=float(outcome.blackboard.get("camera_path_m", 0.0)),
            vlm_calls=stats.vlm_calls,
            median_frame_tick_ms=float(np.median(stats.frame_tick_ms)) if stats.frame_tick_ms else 0.0,
            parameters=dict(tree.parameters),
            repeated_failures=repeated_failures(outcome.blackboard.get("failed_grasps") or []),
            realtime={**realtime.stats().to_dict(), "clock_rate": options.clock_rate} if realtime else {},
        )
        result.wall_time_s = time.perf_counter() - t0
        if outcome.reason is EndReason.EXCEPTION:
            result.events.append(
                {"t_s": outcome.sim_time_s, "kind": "exception", "traceback": outcome.traceback}
            )
    finally:
        if realtime is not None:
            realtime.close()
        else:
            trial.world.close()
    if out_dir is not None:
        result.write(out_dir)
    return result
