"""The bench harness: every (tree, scene, trial) as one ``visograsp run`` trial, in parallel processes.

A bench folder ``DIR`` holds:

* ``bench.json`` — the settings (:class:`BenchSettings`) and one entry per session (start, wall time,
  trials run, interrupted or not). A resume must use the same settings.
* ``trials.jsonl`` — one finished trial per line: its ``result.json`` plus ``"job": {"tree", "scene",
  "trial"}``. Only the parent process writes it, one flushed line per trial.
* ``runs/<tree>/<scene>/trial-<k>/`` — each trial's ``result.json``, ``ticks.jsonl``, ``worker.log``
  (the trial process's stdout and stderr) and, with ``record``, ``run.mcap``.

Every trial runs in a fresh process (``spawn``): pybullet clients and the py_trees blackboard are per
process, a crash (even a segfault) fails that trial only, and Ctrl-C terminates the running trials and
leaves a folder that ``--resume`` continues. A trial that raises is recorded as a failed, aborted trial
with the error message.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import multiprocessing.connection
import pickle
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench_worker import job_process_main
from visograsp_bt.executive.result import RESULT_FILE, RunResult
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.random_scenes import RANDOM_SCENE_KINDS
from visograsp_bt.scenes.resolve import resolve_scene
from visograsp_bt.scenes.schema import bundled_scene_names

BENCH_FILE = "bench.json"
TRIALS_FILE = "trials.jsonl"
RUNS_DIR = "runs"
WORKER_LOG = "worker.log"
JOB_KEY = "job"
"""Key of the job identity (tree, scene, trial) in a ``trials.jsonl`` line."""

SEED_STRIDE = 1000
"""Trial seed = bench seed * SEED_STRIDE + trial index (so at most SEED_STRIDE trials per scene)."""

POLL_S = 1.0
"""How often the parent refreshes the progress bar while trials run (s)."""

SPAWN = "spawn"
"""Process start method: a fresh interpreter per trial."""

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
        max_sim_time_s: sim-time budget per trial (s).
        record: write each trial's ``run.mcap``.
    """

    trees: tuple[str, ...]
    scenes: tuple[str, ...]
    trials: int = 5
    seed: int = 0
    overrides: tuple[str, ...] = ()
    perception: str | None = None
    grasp_checkpoint: str | None = None
    depth_noise: bool = False
    max_sim_time_s: float = TrialOptions.max_sim_time_s
    record: bool = False

    def __post_init__(self) -> None:
        if not self.trees or not self.scenes:
            raise UserInputError("bench: at least one tree and one scene are needed")
        if not 1 <= self.trials <= SEED_STRIDE:
            raise UserInputError(f"bench: --trials must be between 1 and {SEED_STRIDE}, got {self.trials}")
        for names, what in ((tree_names(self.trees), "tree file stem"), (scene_keys(self.scenes), "scene name")):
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
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
        except TypeError as exc:
            raise UserInputError(f"{where}: bad settings ({exc})") from exc

    def differences(self, other: BenchSettings) -> list[str]:
        """``name: mine != other's`` for every setting that differs."""
        return [
            f"{f.name}: {getattr(self, f.name)!r} != {getattr(other, f.name)!r}"
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(other, f.name)
        ]


@dataclass(frozen=True)
class Job:
    """One trial of a bench.

    Attributes:
        tree: the tree's name (file stem).
        scene: the scene's name in the bench (see :func:`scene_key`).
        trial: trial index (0-based).
        scene_arg: what :func:`resolve_scene` receives.
        options: the trial's options (tree file and seed set).
        out_dir: the trial's folder.
    """

    tree: str
    scene: str
    trial: int
    scene_arg: str
    options: TrialOptions
    out_dir: Path

    @property
    def key(self) -> JobKey:
        """(tree, scene, trial)."""
        return (self.tree, self.scene, self.trial)


@dataclass(frozen=True)
class BenchOutcome:
    """What one bench session did.

    Attributes:
        total: jobs of the bench.
        finished: jobs with a line in ``trials.jsonl`` (this and earlier sessions).
        ran: trials this session finished.
        interrupted: the session was stopped by Ctrl-C.
        wall_time_s: this session's wall time (s).
    """

    total: int
    finished: int
    ran: int
    interrupted: bool
    wall_time_s: float


def tree_names(trees: Sequence[str]) -> list[str]:
    """Tree names (file stems) in order."""
    return [Path(t).stem for t in trees]


def scene_key(scene_arg: str) -> str:
    """A scene's name in a bench (folder name and table row).

    Bundled names stay as they are, ``random-pile:3`` becomes ``random-pile-3``, a file its stem.
    """
    kind = scene_arg.partition(":")[0]
    if kind in RANDOM_SCENE_KINDS:
        return scene_arg.replace(":", "-")
    return scene_arg if scene_arg in bundled_scene_names() else Path(scene_arg).stem


def scene_keys(scene_args: Sequence[str]) -> list[str]:
    """:func:`scene_key` of each scene argument."""
    return [scene_key(s) for s in scene_args]


def trial_seed(seed: int, trial: int) -> int:
    """The seed of trial ``trial`` of a bench with seed ``seed`` (the same for every tree and scene)."""
    return seed * SEED_STRIDE + trial


def expand_jobs(settings: BenchSettings, base: TrialOptions, directory: Path) -> list[Job]:
    """Every (tree, scene, trial) of the bench, trees outermost, trials innermost."""
    jobs = []
    for tree_file, tree in zip(settings.trees, tree_names(settings.trees), strict=True):
        for scene_arg, scene in zip(settings.scenes, scene_keys(settings.scenes), strict=True):
            for k in range(settings.trials):
                options = dataclasses.replace(base, tree=Path(tree_file), seed=trial_seed(settings.seed, k))
                out = directory / RUNS_DIR / tree / scene / f"trial-{k}"
                jobs.append(Job(tree, scene, k, scene_arg, options, out))
    return jobs


def failed_result(job: Job, reason: str, detail: str = "") -> RunResult:
    """The record of a trial that did not produce a result: aborted, with the error message."""
    events = [{"t_s": 0.0, "kind": "exception", "traceback": detail}] if detail else []
    return RunResult(
        scene=job.scene,
        tree=str(job.options.tree),
        seed=job.options.seed,
        target="",
        aborted=True,
        abort_reason=reason,
        events=events,
        end_reason="exception",
    )


def run_job(job: Job) -> RunResult:
    """Run one trial in this process and write its ``result.json``; an exception becomes a failed trial."""
    try:
        scene, hidden = resolve_scene(job.scene_arg)
        return run_trial(scene, job.options, job.out_dir, hidden_target=hidden)
    except Exception as exc:  # noqa: BLE001 - any failure of one trial is recorded, never ends the bench
        result = failed_result(job, f"error: {type(exc).__name__}: {exc}", traceback.format_exc())
        result.write(job.out_dir)
        return result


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
        _write_bench_file(path, {"settings": settings.to_dict(), "sessions": []})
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


def _write_bench_file(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)


def _record_session(directory: Path, session: dict[str, Any]) -> None:
    data = load_bench_file(directory)
    data.setdefault("sessions", []).append(session)
    _write_bench_file(directory / BENCH_FILE, data)


Reporter = Callable[[Job, dict[str, Any]], None]
"""Called in the parent after each finished trial with its job and its ``trials.jsonl`` line."""


def run_bench(
    directory: Path,
    settings: BenchSettings,
    base: TrialOptions,
    *,
    workers: int = 1,
    resume: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_trial: Reporter | None = None,
    on_poll: Callable[[], None] | None = None,
) -> BenchOutcome:
    """Run (or continue) a bench in ``directory``.

    Args:
        directory: the bench folder.
        settings: what to run.
        base: trial options shared by every job (tree and seed are set per job).
        workers: trial processes at a time.
        resume: continue the bench in ``directory``: skip the trials already in ``trials.jsonl``.
        on_start: called with (total jobs, already finished) before the first trial starts.
        on_trial: called after each finished trial.
        on_poll: called about every :data:`POLL_S` while trials run (progress refresh).

    Returns:
        What this session did; Ctrl-C ends the session early with ``interrupted`` set.

    Raises:
        UserInputError: see :func:`prepare_folder` and :func:`read_trials`.
    """
    if workers < 1:
        raise UserInputError(f"bench: --workers must be at least 1, got {workers}")
    prepare_folder(directory, settings, resume=resume)
    jobs = expand_jobs(settings, base, directory)
    done = {row_key(row) for row in read_trials(directory)}
    pending = [job for job in jobs if job.key not in done]
    if on_start is not None:
        on_start(len(jobs), len(jobs) - len(pending))
    started_at, t0 = time.strftime("%Y-%m-%dT%H:%M:%S%z"), time.perf_counter()
    context = multiprocessing.get_context(SPAWN)
    running: dict[int, tuple[Job, multiprocessing.process.BaseProcess]] = {}
    ran, interrupted = 0, False
    with open(directory / TRIALS_FILE, "a", encoding="utf-8") as trials_file:
        try:
            while pending or running:
                while pending and len(running) < workers:
                    job = pending.pop(0)
                    shutil.rmtree(job.out_dir, ignore_errors=True)
                    process = context.Process(
                        target=job_process_main,
                        args=(str(job.out_dir / WORKER_LOG), pickle.dumps(job)),
                        name=f"bench-{job.tree}-{job.scene}-{job.trial}",
                    )
                    process.start()
                    running[process.sentinel] = (job, process)
                for sentinel in multiprocessing.connection.wait(list(running), timeout=POLL_S):
                    job, process = running.pop(sentinel)  # type: ignore[call-overload]
                    process.join()
                    row = _collect(job, process.exitcode)
                    trials_file.write(json.dumps(row, default=str) + "\n")
                    trials_file.flush()
                    ran += 1
                    if on_trial is not None:
                        on_trial(job, row)
                if on_poll is not None:
                    on_poll()
        except KeyboardInterrupt:
            interrupted = True
            for _, process in running.values():
                process.terminate()
            for _, process in running.values():
                process.join()
    wall = time.perf_counter() - t0
    _record_session(
        directory,
        {"started": started_at, "wall_time_s": wall, "trials_run": ran, "workers": workers, "interrupted": interrupted},
    )
    return BenchOutcome(len(jobs), len(done) + ran, ran, interrupted, wall)


def _collect(job: Job, exitcode: int | None) -> dict[str, Any]:
    """The ``trials.jsonl`` line of a finished trial process (a failed trial when it left no result)."""
    path = job.out_dir / RESULT_FILE
    try:
        result = RunResult.read(path)
    except UserInputError as exc:
        result = failed_result(job, f"error: trial process exited with code {exitcode} without a result ({exc})")
        result.write(job.out_dir)
    return {**result.to_dict(), JOB_KEY: {"tree": job.tree, "scene": job.scene, "trial": job.trial}}


def total_wall_time_s(directory: Path) -> float:
    """Wall time of all sessions of the bench in ``directory`` (s)."""
    return float(sum(s.get("wall_time_s", 0.0) for s in load_bench_file(directory).get("sessions", [])))
