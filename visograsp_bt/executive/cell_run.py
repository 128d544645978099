"""One run of a tree on the robot cell of a cell file: what ``visograsp run --cell FILE`` executes.

Connects the cell (:class:`drivers.cell_world.CellWorld`: the UR arm behind the safety layer, the
2F-85, the wrist camera), moves the arm to the cell's start-view joints (checked by the safety layer;
logged, not sent, in a dry run), then ticks the tree at 10 Hz of the wall clock with the tick log and
the MCAP recording, as a simulated run does. Before every tick the safety layer polls every device, so
a fault stops the arm first (and keeps ur-rtde's watchdog fed). The views aim at the cell's
``workspace.center_m``. There is no referee on the robot: ``result.json`` reports what the tree
believes (``target_held`` on the blackboard, the attempts it counted).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drivers.protocols import MotionError, World
from visograsp_bt.cell.schema import LoadedCell
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.clock import WallClock
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.observers import Observer, TickLogger
from visograsp_bt.executive.progress import ProgressPrinter
from visograsp_bt.executive.recorder import McapRecorder
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.run_keys import PROVIDED_KEYS
from visograsp_bt.executive.runner import EndReason, run_tree
from visograsp_bt.executive.sim_trial_run import TrialOptions
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.grasping.generator import GraspGenerator
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.perception.config import build_amov3d

START_VIEW_TIMEOUT_S = 60.0
"""The move to the start view must end within this time (s)."""

POLL_PERIOD_S = 0.1
"""Polling period of the move to the start view (s): the tree's tick."""


@dataclass(frozen=True)
class CellRunOptions:
    """Everything a cell run needs besides the cell.

    Attributes:
        target: the label of the object to fetch (the prompt).
        trial: tree, overrides, perception backends, grasp checkpoint, budget (``max_sim_time_s``:
            wall seconds here), progress and recording.
        dry_run: log every arm and gripper command instead of sending it.
    """

    target: str
    trial: TrialOptions
    dry_run: bool = False


def move_to_start_view(world: Any, q_start: np.ndarray, clock: WallClock) -> None:
    """Move to the start-view joints and poll until there (the tree's first view).

    Raises:
        RuntimeError: the move was refused, failed, or did not end within :data:`START_VIEW_TIMEOUT_S`.
    """
    state = world.arm.move_to_joints(q_start)
    deadline_s = clock.now_s() + START_VIEW_TIMEOUT_S
    while state.error is MotionError.NONE and state.active and clock.now_s() < deadline_s:
        clock.sleep_until(clock.now_s() + POLL_PERIOD_S)
        world.safety.poll()
        state = world.arm.motion_state()
    if state.error is not MotionError.NONE or not state.reached:
        world.arm.stop()
        why = state.message or state.error.name
        raise RuntimeError(f"the move to the start view did not end there: {why}")


def run_on_cell(
    loaded: LoadedCell, options: CellRunOptions, out_dir: Path | None, connect: Callable[..., Any]
) -> RunResult:
    """Run the tree on the cell and write ``result.json``, ``ticks.jsonl`` and ``run.mcap`` to ``out_dir``.

    Args:
        loaded: the validated cell file.
        options: target, tree, backends, budget.
        out_dir: the run folder (nothing written when None).
        connect: ``CellWorld.connect`` (tests bind it to fakes of the vendor libraries).

    Returns:
        The result; ``grasp_successes`` stays 0 (without a referee only the final hold is known).

    Raises:
        UserInputError: a bad tree file or perception backends a robot cannot use (simulated ones).
    """
    t0 = time.perf_counter()
    trial = options.trial
    tree = load_tree(trial.tree, overrides=trial.overrides, provided_keys=PROVIDED_KEYS)
    amov3d = build_amov3d(trial.perception, segmentation_source=None)  # simulated backends are refused
    generator: GraspGenerator
    if trial.grasp_checkpoint:
        from visograsp_bt.grasping.learned_generator import LearnedGraspGenerator

        generator = LearnedGraspGenerator(trial.grasp_checkpoint)
    else:
        generator = GeometricGraspGenerator()
    if any(getattr(node, "PRIVILEGED", ()) for node in tree.root.iterate()):
        raise UserInputError(f"{trial.tree}: the tree needs simulation ground truth, which a robot lacks")
    cell = loaded.cell
    world = connect(loaded, dry_run=options.dry_run)
    try:
        clock = WallClock()
        move_to_start_view(world, np.radians(np.asarray(cell.joints.start_view_deg, dtype=float)), clock)
        observers: list[Observer] = []
        if out_dir is not None:
            observers.append(TickLogger(out_dir, tree.name))
            if trial.record:
                observers.append(McapRecorder(out_dir))
        if trial.progress:
            observers.append(ProgressPrinter(keys=("current_target_id", "grasp_attempt")))
        robot: World = world
        outcome = run_tree(
            tree,
            robot,
            clock=clock,
            observers=observers,
            max_sim_time_s=trial.max_sim_time_s,
            initial_blackboard={
                "target_label": options.target,
                "view_center": np.asarray(cell.workspace.center_m, dtype=float),
            },
            services={
                "amov3d": amov3d,
                "grasp_generator": generator,
                "grasp_buffer": GraspBuffer(generator.num_bins),
                "vlm_blocking": False,
            },
            before_tick=world.safety.poll,
        )
    finally:
        world.close()
    board = outcome.blackboard
    held = bool(board.get("target_held", False))
    attempt = board.get("grasp_attempt") or {}
    reason = f"{outcome.reason.value}: {outcome.detail}" if outcome.detail else outcome.reason.value
    result = RunResult.from_outcome(
        outcome,
        scene=f"cell:{cell.name}",
        tree=str(trial.tree),
        seed=trial.seed,
        target=options.target,
        final_success=held,
        grasp_attempts=int(attempt.get("number", 0)),
        aborted=not held,
        abort_reason="" if held else reason,
        camera_path_m=float(board.get("camera_path_m", 0.0)),
        parameters=dict(tree.parameters),
    )
    result.wall_time_s = time.perf_counter() - t0
    if outcome.reason is EndReason.EXCEPTION:
        result.events.append({"t_s": outcome.sim_time_s, "kind": "exception", "traceback": outcome.traceback})
    if out_dir is not None:
        result.write(out_dir)
    return result
