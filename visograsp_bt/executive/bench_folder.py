"""A bench folder's format: the settings, ``bench.json``, ``trials.jsonl`` and the names in it.

A bench folder ``DIR`` holds:

* ``bench.json`` — ``{"settings": ..., "sessions": [...]}``: the settings (:class:`BenchSettings`) and
  one entry per session (``started``, ``wall_time_s``, ``trials_run``, ``workers`` (trials at a time),
  ``interrupted``, ``trial_timeout_s``, ``retried``, ``timed_out``, ``engine``, ``ray_address``,
  ``ray_local``, ``ray_start_s``, ``cluster_cpus``). A resume must use the same settings.
* ``trials.jsonl`` — one finished trial per line: its ``result.json``
  (:class:`~visograsp_bt.executive.result.RunResult`) plus ``"job": {"tree", "scene", "trial",
  "attempts", "worker"}`` (``worker``: ``host:pid`` of the process that ran it). Only the bench's driver
  process writes it, one flushed line per trial.
* ``runs/<tree>/<scene>/trial-<k>/`` — each trial's ``result.json``, ``ticks.jsonl``, ``worker.log``
  (the trial's stdout and stderr) and, with ``record``, ``run.mcap``, sent back by the worker; of a
  trial cancelled at the time limit, or of an attempt whose worker died (``crashed-attempt-<n>/``), the
  partial files when the worker ran on the driver's machine.
* ``ray.log`` — what Ray logged and printed during the sessions (start-up, notices of dead workers).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.sim_trial_run import TrialOptions
from visograsp_bt.executive.tree_file import parse_tree_file
from visograsp_bt.scenes.occluded import OCCLUDED_PREFIX
from visograsp_bt.scenes.random_scenes import RANDOM_SCENE_KINDS
from visograsp_bt.scenes.schema import bundled_scene_names

BENCH_FILE = "bench.json"
TRIALS_FILE = "trials.jsonl"
RUNS_DIR = "runs"
WORKER_LOG = "worker.log"
JOB_KEY = "job"
"""Key of the job identity (tree, scene, trial) in a ``trials.jsonl`` line."""

SEED_STRIDE = 1000
"""Trial seed = bench seed * SEED_STRIDE + trial index (so at most SEED_STRIDE trials per scene)."""

JobKey = tuple[str, str, int]
"""(tree, scene, trial) — a job's identity in a bench folder."""


@dataclass(frozen=True)
class BenchSettings:
    """What a bench runs; a resume must match these exactly.

    Attributes:
        trees: tree files (absolute paths); a tree is named by its file stem.
        scenes: scene arguments: bundled names, ``random-pile:SEED[:N]`` names, scene files (absolute).
        trials: trials per (tree, scene).
        seed: bench seed; trial k of every scene and tree runs with seed ``seed * SEED_STRIDE + k``.
        overrides: ``--set NAME=VALUE`` tree parameter overrides.
        perception: AMOV3D backends file (absolute path), None for the simulated defaults.
        grasp_checkpoint: learned grasp generator checkpoint, None for the geometric generator.
        depth_noise: simulated depth-sensor noise on.
        perception_profile: ``ideal`` or ``realistic`` (:mod:`visograsp_bt.perception.profiles`).
        rearrange: trial k > 0 re-arranges each scene with the trial's seed (off in folders from before).
        suite: the named suite the scenes came from (``--suite``), None for a list of scenes.
        max_sim_time_s: sim-time budget per trial (s).
        record: write each trial's ``run.mcap``.
        tree_sha256: SHA-256 of each expanded tree (:func:`tree_digests`: the file and those it includes),
            so that a resume notices an edited tree; empty when not computed.

    """

    trees: tuple[str, ...]
    scenes: tuple[str, ...]
    trials: int = 5
    seed: int = 0
    overrides: tuple[str, ...] = ()
    perception: str | None = None
    grasp_checkpoint: str | None = None
    depth_noise: bool = False
    perception_profile: str = "ideal"
    rearrange: bool = False
    suite: str | None = None
    max_sim_time_s: float = TrialOptions.max_sim_time_s
    record: bool = False
    tree_sha256: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.trees or not self.scenes:
            raise UserInputError("bench: at least one tree and one scene are needed")
        if not 1 <= self.trials <= SEED_STRIDE:
            raise UserInputError(f"bench: --trials must be between 1 and {SEED_STRIDE}, got {self.trials}")
        named = ((tree_names(self.trees), "tree file stem"), (scene_keys(self.scenes), "scene name"))
        for names, what in named:
            duplicates = sorted({n for n in names if names.count(n) > 1})
            if duplicates:
                raise UserInputError(f"bench: two entries share the {what} {', '.join(duplicates)}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (lists for tuples)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str) -> BenchSettings:
        """Settings read back from ``bench.json``.

        Raises:
            UserInputError: unknown or missing keys.

        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise UserInputError(f"{where}: unknown setting(s) {unknown}")
        try:
            values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
            return cls(**values)
        except TypeError as exc:
            raise UserInputError(f"{where}: bad settings ({exc})") from exc

    def differences(self, other: BenchSettings) -> list[str]:
        """``name: mine != other's`` for every setting that differs (edited trees by file name)."""
        diffs = [
            f"{f.name}: {getattr(self, f.name)!r} != {getattr(other, f.name)!r}"
            for f in dataclasses.fields(self)
            if f.name != "tree_sha256" and getattr(self, f.name) != getattr(other, f.name)
        ]
        if self.trees == other.trees and self.tree_sha256 != other.tree_sha256:
            changed = [
                t for t, a, b in zip(self.trees, self.tree_sha256, other.tree_sha256, strict=False) if a != b
            ]
            diffs.append(
                f"tree file(s) edited since the bench started: {', '.join(changed) or 'digests differ'}"
            )
        return diffs


def tree_digests(trees: Sequence[str]) -> tuple[str, ...]:
    """SHA-256 (hex) of each tree as parsed, with its included files expanded (and their line numbers).

    Raises:
        TreeFileError: a tree file that does not parse.

    """
    return tuple(hashlib.sha256(repr(parse_tree_file(tree)).encode()).hexdigest() for tree in trees)


def tree_names(trees: Sequence[str]) -> list[str]:
    """Tree names (file stems) in order."""
    return [Path(t).stem for t in trees]


def scene_key(scene_arg: str) -> str:
    """A scene's name in a bench (folder name and table row).

    Bundled names stay as they are, ``random-pile:3`` becomes ``random-pile-3`` (``occluded:behind:3``
    ``occluded-behind-3``), a file its stem.
    """
    kind = scene_arg.partition(":")[0]
    if kind in RANDOM_SCENE_KINDS or kind == OCCLUDED_PREFIX:
        return scene_arg.replace(":", "-")
    return scene_arg if scene_arg in bundled_scene_names() else Path(scene_arg).stem


def scene_keys(scene_args: Sequence[str]) -> list[str]:
    """:func:`scene_key` of each scene argument."""
    return [scene_key(s) for s in scene_args]


def trial_seed(seed: int, trial: int) -> int:
    """The seed of trial ``trial`` of a bench with seed ``seed`` (the same for every tree and scene)."""
    return seed * SEED_STRIDE + trial


def read_trials(directory: Path) -> list[dict[str, Any]]:
    """The lines of ``DIR/trials.jsonl`` (none when it does not exist).

    A last line cut short (the bench was killed while writing it) is ignored; its trial runs again.

    Raises:
        UserInputError: a malformed line other than the last.

    """
    path = directory / TRIALS_FILE
    if not path.is_file():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    rows = []
    for number, line in enumerate(lines, start=1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines):
                break
            raise UserInputError(f"{path}:{number}: not valid JSON ({exc.msg})") from exc
        if not isinstance(row, dict) or not isinstance(row.get(JOB_KEY), dict):
            raise UserInputError(f"{path}:{number}: a trial line needs a '{JOB_KEY}' object")
        rows.append(row)
    return rows


def drop_cut_line(directory: Path) -> None:
    """Remove a last line of ``DIR/trials.jsonl`` cut short (no newline), so appending stays line-aligned."""
    path = directory / TRIALS_FILE
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def row_key(row: dict[str, Any]) -> JobKey:
    """(tree, scene, trial) of a ``trials.jsonl`` line."""
    job = row[JOB_KEY]
    return (str(job["tree"]), str(job["scene"]), int(job["trial"]))


def prepare_folder(directory: Path, settings: BenchSettings, *, resume: bool) -> None:
    """Create the bench folder and its ``bench.json``, or check a resumed one's settings.

    Raises:
        UserInputError: a new bench in a folder that already holds one, a resume of a folder without
            ``bench.json``, or a resume whose settings differ from the stored ones.

    """
    path = directory / BENCH_FILE
    if not resume:
        if path.exists():
            raise UserInputError(f"{directory}: already holds a bench; continue it with --resume {directory}")
        directory.mkdir(parents=True, exist_ok=True)
        write_bench_file(path, {"settings": settings.to_dict(), "sessions": []})
        return
    stored = load_settings(directory)
    diffs = stored.differences(settings)
    if diffs:
        raise UserInputError(
            f"{path}: cannot resume with different settings (stored != requested): " + "; ".join(diffs)
        )


def load_bench_file(directory: Path) -> dict[str, Any]:
    """``DIR/bench.json`` as a dict.

    Raises:
        UserInputError: missing or unreadable.

    """
    path = directory / BENCH_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserInputError(f"{path}: cannot read ({exc.strerror}); is {directory} a bench folder?") from exc
    except json.JSONDecodeError as exc:
        raise UserInputError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("settings"), dict):
        raise UserInputError(f"{path}: needs a 'settings' object")
    return data


def load_settings(directory: Path) -> BenchSettings:
    """The settings stored in ``DIR/bench.json``."""
    return BenchSettings.from_dict(load_bench_file(directory)["settings"], where=str(directory / BENCH_FILE))


def write_bench_file(path: Path, data: dict[str, Any]) -> None:
    """Write ``bench.json`` atomically (a temporary file renamed over it)."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)


def record_session(directory: Path, session: dict[str, Any]) -> None:
    """Append one session's entry to ``DIR/bench.json``."""
    data = load_bench_file(directory)
    data.setdefault("sessions", []).append(session)
    write_bench_file(directory / BENCH_FILE, data)


def total_wall_time_s(directory: Path) -> float:
    """Wall time of all sessions of the bench in ``directory`` (s)."""
    return float(sum(s.get("wall_time_s", 0.0) for s in load_bench_file(directory).get("sessions", [])))
