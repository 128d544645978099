"""``visograsp run --scene SCENE [--tree FILE] [--seed N] [--out DIR] [--set k=v ...] [--live [PORT]]``.

``--clock sim|wall`` picks who moves time (docs/clocks.md); ``--dry-run`` prints the motion commands
instead of sending them; ``--cell FILE --target LABEL`` runs the tree on the robot cell of a cell file
(:mod:`visograsp_bt.executive.cell_run`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path

import yaml

from drivers.robotiq.urcap import UrcapError
from visograsp_bt import REPO_ROOT
from visograsp_bt.cell.schema import load_cell
from visograsp_bt.cli.checks import (
    RUN_FILES,
    check_run_folder,
    make_run_folder,
    positive_seconds_arg,
    seed_arg,
)
from visograsp_bt.cli.generator_arg import add_generator_arguments, grasp_checkpoint_of
from visograsp_bt.cli.interrupt import SignalState, stop_on_signals
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.loader import parse_set_args
from visograsp_bt.executive.observers import TICKS_FILE
from visograsp_bt.executive.recorder import LiveOptions
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.runner import EndReason
from visograsp_bt.executive.sim_trial_run import CLOCKS, DEFAULT_TREE, TrialOptions, run_trial
from visograsp_bt.perception.config import PerceptionConfig
from visograsp_bt.perception.profiles import DEFAULT_PROFILE, PROFILES
from visograsp_bt.scenes.resolve import SCENE_HELP, resolve_scene

LOGS_DIR = REPO_ROOT / "logs"
"""Default parent of run folders."""


def add_trial_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``run`` and ``bench``: backends, noise, budgets."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
        help="override a tree parameter, e.g. q_max=0.6 (repeatable)",
    )
    parser.add_argument(
        "--perception", type=Path, metavar="FILE",
        help="YAML with AMOV3D backends: vlm, detector, segmenter, grounding_dino_dir, sam2_dir, http_vlm",
    )
    add_generator_arguments(parser)
    parser.add_argument("--depth-noise", action="store_true", help="depth-sensor noise (VGN's model)")
    parser.add_argument(
        "--perception-profile", choices=tuple(PROFILES),
        help="ideal (default: noise-free depth, perfect simulated models) or realistic (Femto Mega-class "
        "depth noise, missed small masks, eroded masks, look-alike confusions; docs/scenes.md)",
    )
    parser.add_argument(
        "--max-sim-time", type=positive_seconds_arg, default=TrialOptions.max_sim_time_s,
        help="sim-time budget (s)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``run``."""
    parser = subparsers.add_parser(
        "run", help="run one trial of a tree on a scene in simulation",
        epilog="exit codes: 0 target held, 1 not held, 2 bad input, 130 Ctrl-C, 143 SIGTERM "
        "(after either, the arm is stopped and result.json and run.mcap are written)",
    )
    parser.add_argument("--scene", help=SCENE_HELP)
    parser.add_argument(
        "--cell", type=Path, metavar="FILE", help="run on the robot cell of this cell file (with --target)"
    )
    parser.add_argument("--target", metavar="LABEL", help="with --cell: the object to fetch, e.g. 'red cup'")
    parser.add_argument(
        "--clock", choices=CLOCKS,
        help="sim: physics stepped between ticks (default in simulation); wall: 10 Hz of the wall clock, the "
        "world moving in real time (always on a cell; --max-sim-time is then wall seconds)",
    )
    parser.add_argument(
        "--real-time-factor", type=float, default=1.0, metavar="F",
        help="with --clock wall: run the simulated world and the clock at F times real time, 0 < F <= 1 "
        "(slow motion for a machine that cannot step physics in real time; default 1)",
    )
    parser.add_argument(
        "--dry-run", action="store_true",
        help="read state and print every arm/gripper command instead of sending it (nothing moves)",
    )
    parser.add_argument(
        "--tree", type=Path, default=DEFAULT_TREE, help="tree file (default: trees/viso_grasp.yaml)"
    )
    parser.add_argument("--seed", type=seed_arg, default=0, help="trial seed (>= 0)")
    parser.add_argument("--out", type=Path, help="output folder (default: a new folder under logs/)")
    parser.add_argument("--overwrite", action="store_true", help="replace the finished run in --out")
    parser.add_argument("--no-record", action="store_true", help="skip the MCAP recording")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument(
        "--rearrange", type=seed_arg, metavar="SEED",
        help="re-arrange the scene with this seed first, as bench trials k > 0 are (default: as written)",
    )
    parser.add_argument(
        "--live", nargs="?", const=str(LiveOptions.port), type=live_options, metavar="[HOST:]PORT",
        help=f"serve the recording live to Foxglove (default {LiveOptions.host}:{LiveOptions.port})",
    )
    add_trial_arguments(parser)
    parser.set_defaults(func=run_command)


def live_options(text: str) -> LiveOptions:
    """``PORT`` or ``HOST:PORT`` of ``--live``."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected PORT or HOST:PORT, got '{text}'") from None
    if not 0 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"port {number} outside 0..65535")
    return LiveOptions(host=host or LiveOptions.host, port=number)


def perception_config(path: Path | None) -> PerceptionConfig:
    """The AMOV3D backends from a YAML file, or the simulated defaults."""
    if path is None:
        return PerceptionConfig()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise UserInputError(f"{path}: cannot read perception config: {exc}") from exc
    if not isinstance(data, dict):
        raise UserInputError(f"{path}: perception config must be a mapping of keys to values")
    return PerceptionConfig.from_dict(data, where=str(path))


def trial_options(
    args: argparse.Namespace, *, tree: Path, seed: int, progress: bool, record: bool
) -> TrialOptions:
    """TrialOptions from the shared command-line arguments."""
    return TrialOptions(
        tree=tree,
        seed=seed,
        overrides=parse_set_args(args.overrides),
        perception=perception_config(args.perception),
        grasp_checkpoint=grasp_checkpoint_of(args),
        depth_noise=args.depth_noise,
        perception_profile=args.perception_profile or DEFAULT_PROFILE,
        rearrange_seed=getattr(args, "rearrange", None),
        max_sim_time_s=args.max_sim_time,
        progress=progress,
        record=record,
        live=getattr(args, "live", None),
    )


def real_time_factor(args: argparse.Namespace) -> float:
    """Check ``--real-time-factor``: in (0, 1], and only with ``--clock wall`` in simulation."""
    rate = float(args.real_time_factor)
    if not 0.0 < rate <= 1.0:  # also refuses nan
        raise UserInputError(f"--real-time-factor {args.real_time_factor}: must lie in (0, 1]")
    if rate != 1.0 and (args.clock != "wall" or args.cell is not None):
        raise UserInputError("--real-time-factor applies to --clock wall in simulation only")
    return rate


def check_sources(args: argparse.Namespace) -> None:
    """Exactly one of ``--scene`` and ``--cell``; ``--target`` with a cell only; a cell's clock is wall."""
    if (args.scene is None) == (args.cell is None):
        raise UserInputError("run needs either --scene SCENE (simulation) or --cell FILE (robot)")
    if args.cell is None and args.target is not None:
        raise UserInputError("--target applies to --cell only: a scene names its own target")
    if args.cell is not None and not args.target:
        raise UserInputError(f"--cell {args.cell}: name the object to fetch with --target LABEL")
    if args.cell is not None and args.clock == "sim":
        raise UserInputError("--clock sim applies to simulation only: a robot runs on the wall clock")


def summary(result: RunResult) -> dict[str, object]:
    """Return the JSON line ``run`` prints (the wall clock adds overruns and real-time figures)."""
    keys = ("scene", "target", "final_success", "grasp_attempts", "grasp_successes", "abort_reason",
            "sim_time_s", "wall_time_s", "median_tick_ms", "median_frame_tick_ms", "clock")
    line: dict[str, object] = {k: getattr(result, k) for k in keys}
    if result.clock == "wall":
        line["tick_overruns"] = result.tick_overruns
        if result.realtime:
            line["realtime"] = result.realtime
    return line


def default_run_folder(args: argparse.Namespace, name: str) -> Path:
    """Return ``logs/<time>-<scene or cell>-<tree>[-s<seed>]``."""
    seed = "" if args.cell is not None else f"-s{args.seed}"
    return LOGS_DIR / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}-{args.tree.stem}{seed}"


def run_on_cell_command(args: argparse.Namespace, options: TrialOptions, out: Path) -> RunResult:
    """Connect the cell of ``--cell`` and run the tree on it (``visograsp run --cell FILE --target L``)."""
    from drivers.cell_world import CellWorld
    from visograsp_bt.executive.cell_run import CellRunOptions, run_on_cell

    loaded = load_cell(args.cell)
    cell_options = CellRunOptions(target=args.target, trial=options, dry_run=args.dry_run)
    return run_on_cell(loaded, cell_options, out, connect=CellWorld.connect)


def _has_ticks(out: Path) -> bool:
    ticks = out / TICKS_FILE
    return ticks.is_file() and ticks.stat().st_size > 0


def run_command(args: argparse.Namespace) -> int:
    """Run the trial; exit 0 when the target was held, 1 when not, 2 on bad input, 130/143 when interrupted.

    Bad input found once the run folder exists (the tree, the perception backends) removes the folder
    again when this command created it. SIGTERM is handled like Ctrl-C (see
    :mod:`visograsp_bt.cli.interrupt`): the arm is stopped and ``result.json``, ``ticks.jsonl`` and
    ``run.mcap`` are written and closed.
    """
    with stop_on_signals() as stop:
        return _run(args, stop)


def _run(args: argparse.Namespace, stop: SignalState) -> int:
    created = False
    out: Path | None = None  # a signal can come before the run folder is chosen
    try:
        check_sources(args)
        if args.out is not None:
            check_run_folder("--out", args.out, overwrite=args.overwrite)
        options = trial_options(
            args, tree=args.tree, seed=args.seed, progress=not args.quiet, record=not args.no_record
        )
        options = dataclasses.replace(
            options, clock=args.clock or "sim", dry_run=args.dry_run, clock_rate=real_time_factor(args)
        )
        scene = None if args.cell is not None else resolve_scene(args.scene)
        out = args.out or default_run_folder(args, scene[0].name if scene else f"cell-{args.cell.stem}")
        created = make_run_folder("--out", out)
        for name in RUN_FILES:  # a replaced run's files must not survive next to the new ones
            (out / name).unlink(missing_ok=True)
        if scene is None:
            result = run_on_cell_command(args, options, out)
        else:
            result = run_trial(scene[0], options, out, hidden_target=scene[1])
    except (RuntimeError, OSError, UrcapError) as exc:  # a device that does not answer (the cell only)
        if args.cell is None:
            raise
        print(f"visograsp: the cell did not connect or start: {exc}", file=sys.stderr)
        return 1
    except UserInputError as exc:
        if created and out is not None:
            shutil.rmtree(out, ignore_errors=True)
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if created and out is not None and not _has_ticks(out):  # no tick ran: nothing to keep
            shutil.rmtree(out, ignore_errors=True)
        print(f"visograsp: {stop.name} before the run started; nothing ran", file=sys.stderr)
        return stop.exit_code
    print(json.dumps(summary(result), default=str))
    print(f"run folder: {out}", file=sys.stderr)
    if result.end_reason == EndReason.INTERRUPTED.value:
        print(f"visograsp: stopped by {stop.name}; the arm was stopped and the logs closed", file=sys.stderr)
        return stop.exit_code
    return 0 if result.final_success else 1
