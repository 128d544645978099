"""``visograsp bench``: every tree on every scene, several trials each, the paper's Tables I and II.

``visograsp bench [--trees FILE,...] [--suite paper|occluded-dev|occluded-test|random |
--scenes paper|random-pile|random-packed|NAME|GENERATED|PATH,...] [--trials 5] [--seed 0] [--rearrange on|off]
[--workers N] [--address HOST:PORT|auto] [--trial-timeout S] [--out DIR] [--resume DIR]
[--random-count 8] [--record]`` plus the trial options of ``visograsp run`` (``--set``, ``--perception``,
``--perception-profile``, ``--grasp-checkpoint``, ``--depth-noise``, ``--max-sim-time``). ``--resume DIR``
continues a bench with its stored settings; an option given with it must equal the stored one. The
trials run on Ray: a local instance started for the bench, or the cluster at ``--address``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.console import Console

from visograsp_bt import REPO_ROOT
from visograsp_bt.cli.generator_arg import grasp_checkpoint_of
from visograsp_bt.cli.run_cmd import LOGS_DIR, add_trial_arguments, trial_options
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench_folder import BenchSettings, load_settings, tree_digests
from visograsp_bt.executive.bench_report import TABLE_FILE, conditions_line, table_two_markdown, write_report
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.paper_figures import PAPER_METHOD_TREES
from visograsp_bt.executive.sim_trial_run import PROVIDED_KEYS, TrialOptions
from visograsp_bt.scenes.random_scenes import RANDOM_SCENE_KINDS
from visograsp_bt.scenes.resolve import check_scene_name
from visograsp_bt.scenes.schema import bundled_scene_names
from visograsp_bt.scenes.suites import SUITE_NAMES, suite_scenes

if TYPE_CHECKING:
    from visograsp_bt.executive.bench import BenchOutcome

TREES_DIR = REPO_ROOT / "trees"
DEFAULT_TREE_STEMS = ",".join(PAPER_METHOD_TREES.values())
DEFAULT_SCENES = "paper"
DEFAULT_SEED = 0
DEFAULT_RANDOM_COUNT = 8
"""Generated scenes that ``random-pile`` / ``random-packed`` stand for."""
PAPER_SCENES_WORD = "paper"
EXIT_INTERRUPTED = 130

SETTING_ARGS = (
    "trees",
    "scenes",
    "trials",
    "seed",
    "random_count",
    "overrides",
    "perception",
    "grasp_checkpoint",
    "depth_noise",
    "perception_profile",
    "rearrange",
    "suite",
    "max_sim_time",
    "record",
)
"""Options that define the bench: None when not given, so a resume can tell what was asked for."""


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``bench``."""
    parser = subparsers.add_parser(
        "bench", help="the paper's Tables I and II in simulation, for any trees and scenes"
    )
    parser.add_argument(
        "--trees",
        metavar="FILE,...",
        help=f"tree files (default: those of trees/{{{DEFAULT_TREE_STEMS}}}.yaml that exist)",
    )
    parser.add_argument(
        "--scenes",
        metavar="SET,...",
        help="paper (the 8 paper scenes), random-pile, random-packed (--random-count generated "
        "scenes each), a bundled name, random-pile:SEED[:N] / random-packed:SEED[:N], "
        "occluded:KIND:SEED, or a scene file (default: paper)",
    )
    parser.add_argument(
        "--suite",
        choices=SUITE_NAMES,
        help="a named suite instead of --scenes: paper, occluded-dev / occluded-test (every kind, disjoint "
        "seeds: tune on dev, report test), random",
    )
    parser.add_argument(
        "--trials", type=int, help=f"trials per scene and tree (default: {BenchSettings.trials})"
    )
    parser.add_argument(
        "--rearrange",
        choices=("on", "off"),
        help="trial k > 0 re-arranges each scene as a person would (default: on)",
    )
    parser.add_argument(
        "--seed", type=int, help=f"bench seed (default: {DEFAULT_SEED}); trial k uses seed*1000+k"
    )
    parser.add_argument(
        "--random-count",
        type=int,
        help=f"scenes per random set, seeds SEED..SEED+COUNT-1 (default: {DEFAULT_RANDOM_COUNT})",
    )
    parser.add_argument(
        "--workers",
        type=int,
        help="trials at a time: the CPUs of the local Ray instance (default: 1); with --address, "
        "at most this many on the cluster (default: all its CPUs)",
    )
    parser.add_argument(
        "--address",
        metavar="HOST:PORT|auto",
        help="run on the Ray cluster whose head is at HOST:PORT (ray start --head), or auto: the one "
        "ray start left on this machine (default: start a local Ray instance for the bench)",
    )
    parser.add_argument(
        "--trial-timeout",
        type=float,
        metavar="S",
        help="cancel a trial after S seconds of wall time and record it as failed (default: no limit)",
    )
    parser.add_argument("--out", type=Path, help="bench folder (default: logs/bench-<timestamp>)")
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the bench in DIR")
    parser.add_argument("--record", action="store_true", default=None, help="write each trial's run.mcap")
    add_trial_arguments(parser)
    parser.set_defaults(func=bench_command, overrides=None, depth_noise=None, max_sim_time=None)


def tree_files(text: str) -> tuple[str, ...]:
    """Tree files of a ``--trees`` value (paths, or names of files in ``trees/``), absolute."""
    paths = []
    for item in (t.strip() for t in text.split(",") if t.strip()):
        path = Path(item)
        if not path.is_file():
            path = TREES_DIR / f"{item}.yaml"
        if not path.is_file():
            raise UserInputError(f"--trees: no tree file '{item}' (nor {path})")
        paths.append(str(path.resolve()))
    return tuple(paths)


def default_trees() -> tuple[str, ...]:
    """The shipped trees of the paper's methods (trees/viso_grasp.yaml, no_fusion, init_view, ...)."""
    found = [TREES_DIR / f"{stem}.yaml" for stem in PAPER_METHOD_TREES.values()]
    return tuple(str(p) for p in found if p.is_file())


def expand_scenes(text: str, *, seed: int, random_count: int) -> tuple[str, ...]:
    """Scene arguments of a ``--scenes`` value: set words expanded, files made absolute, each checked.

    Raises:
        UserInputError: an unknown name, a bad scene file or a bad random-scene name.

    """
    if random_count < 1:
        raise UserInputError(f"--random-count must be at least 1, got {random_count}")
    scenes: list[str] = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        if item == PAPER_SCENES_WORD:
            scenes += [n for n in bundled_scene_names() if n.startswith(PAPER_SCENES_WORD + "-")]
        elif item in RANDOM_SCENE_KINDS:
            scenes += [f"{item}:{seed + i}" for i in range(random_count)]
        else:
            check_scene_name(item)
            is_file = item not in bundled_scene_names() and Path(item).is_file()
            scenes.append(str(Path(item).resolve()) if is_file else item)
    return tuple(dict.fromkeys(scenes))


def _given(args: argparse.Namespace) -> dict[str, Any]:
    return {name: getattr(args, name) for name in SETTING_ARGS if getattr(args, name) is not None}


def bench_settings(args: argparse.Namespace, stored: BenchSettings | None) -> BenchSettings:
    """The settings the command line asks for; on a resume, the stored ones with the given options applied."""
    given = _given(args)
    seed = given.get("seed", stored.seed if stored else DEFAULT_SEED)
    fields: dict[str, Any] = {"seed": seed}
    if "trees" in given or stored is None:
        fields["trees"] = tree_files(given["trees"]) if "trees" in given else default_trees()
        if not fields["trees"]:
            raise UserInputError(f"no tree files found in {TREES_DIR}; name them with --trees")
    if "suite" in given:
        if "scenes" in given or "random_count" in given:
            raise UserInputError("--suite names the scenes; give --suite or --scenes/--random-count")
        fields["scenes"], fields["suite"] = suite_scenes(given["suite"]), given["suite"]
    elif "scenes" in given or stored is None:
        count = given.get("random_count", DEFAULT_RANDOM_COUNT)
        fields["scenes"] = expand_scenes(given.get("scenes", DEFAULT_SCENES), seed=seed, random_count=count)
        fields["suite"] = None
    elif "random_count" in given:
        raise UserInputError("--random-count on a resume needs --scenes as well")
    if "rearrange" in given or stored is None:
        fields["rearrange"] = given.get("rearrange", "on") == "on"
    simple = {
        "trials": "trials",
        "grasp_checkpoint": "grasp_checkpoint",
        "depth_noise": "depth_noise",
        "perception_profile": "perception_profile",
        "max_sim_time": "max_sim_time_s",
        "record": "record",
    }
    fields |= {field: given[arg] for arg, field in simple.items() if arg in given}
    if "overrides" in given:
        fields["overrides"] = tuple(given["overrides"])
    if "perception" in given:
        fields["perception"] = str(Path(given["perception"]).resolve())
    settings = BenchSettings(**fields) if stored is None else dataclasses.replace(stored, **fields)
    return dataclasses.replace(settings, tree_sha256=tree_digests(settings.trees))


def base_options(settings: BenchSettings) -> TrialOptions:
    """The trial options every job shares (tree and seed are set per job); trees are checked here."""
    args = argparse.Namespace(
        overrides=list(settings.overrides),
        perception=Path(settings.perception) if settings.perception else None,
        grasp_checkpoint=settings.grasp_checkpoint,
        depth_noise=settings.depth_noise,
        perception_profile=settings.perception_profile,
        max_sim_time=settings.max_sim_time_s,
    )
    options = trial_options(
        args, tree=Path(settings.trees[0]), seed=0, progress=False, record=settings.record
    )
    for tree in settings.trees:
        load_tree(Path(tree), overrides=options.overrides, provided_keys=PROVIDED_KEYS)
    return options


def _run_on_ray(
    args: argparse.Namespace,
    directory: Path,
    settings: BenchSettings,
    options: TrialOptions,
    console: Console,
) -> BenchOutcome:
    """Run the bench on Ray with a progress bar (Ray is imported only when a bench runs: 0.6 s)."""
    from visograsp_bt.executive.bench import run_bench
    from visograsp_bt.executive.bench_progress import BenchProgress

    timeout = args.trial_timeout
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise UserInputError(f"--trial-timeout must be a positive number of seconds, got {timeout}")
    where = "starting a local Ray instance" if args.address is None else f"joining Ray at {args.address}"
    console.print(f"bench: {where}")
    view = BenchProgress(console)
    with view.progress:
        return run_bench(
            directory,
            settings,
            options,
            workers=args.workers,
            address=args.address,
            resume=args.resume is not None,
            trial_timeout_s=timeout,
            on_start=view.start,
            on_trial=view.trial,
            on_poll=view.poll,
        )


def bench_command(args: argparse.Namespace) -> int:
    """Run or resume the bench, write the report, print Table II; 130 when interrupted, 2 on bad input."""
    console = Console(stderr=True)
    try:
        args.grasp_checkpoint = grasp_checkpoint_of(args)
        if args.resume is not None:
            if args.out is not None and args.out.resolve() != args.resume.resolve():
                raise UserInputError("--out and --resume name different folders; give only --resume DIR")
            directory = args.resume
            settings = bench_settings(args, load_settings(directory))
        else:
            settings = bench_settings(args, None)
            directory = args.out or LOGS_DIR / f"bench-{time.strftime('%Y%m%d-%H%M%S')}"
        options = base_options(settings)
        outcome = _run_on_ray(args, directory, settings, options, console)
        tables = write_report(directory)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    print(table_two_markdown(tables))
    console.print(conditions_line(tables.settings))
    console.print(
        f"bench folder: {directory} ({TABLE_FILE}, summary.png, trials.jsonl); "
        f"{outcome.finished}/{outcome.total} trials, this session {outcome.wall_time_s:.0f} s"
        + (f" (plus {outcome.ray_start_s:.1f} s to start or join Ray)" if outcome.ray_start_s else "")
    )
    if outcome.retried or outcome.timed_out:
        console.print(
            f"{outcome.retried} trial(s) run again after their worker died, "
            f"{outcome.timed_out} cancelled at --trial-timeout"
        )
    if outcome.interrupted:
        console.print(f"interrupted: continue with  visograsp bench --resume {directory}")
        return EXIT_INTERRUPTED
    return 0
