"""The bench harness: every (tree, scene, trial) as one Ray task running what ``visograsp run`` runs.

The driver (this process) keeps as many trials running as the Ray instance has slots
(:class:`~visograsp_bt.executive.ray_cluster.RayCluster`), each a task of one CPU in a fresh worker
process (:mod:`visograsp_bt.executive.bench_worker`), and is the only writer of the bench folder: it
writes each finished trial's files and appends its ``trials.jsonl`` line. A trial whose worker process
dies (a crash, a segfault, the node lost, killed for memory) runs once more, then is recorded as failed
with Ray's error; a trial that runs longer than the wall-time limit is cancelled (its process killed)
and recorded as failed. A trial that raises is recorded as a failed, aborted trial with the error
message. Ctrl-C cancels the running trials and leaves a folder that ``--resume`` continues. The folder's
files: :mod:`visograsp_bt.executive.bench_folder`.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import shutil
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import ray
import ray.exceptions

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench_folder import (
    JOB_KEY,
    RUNS_DIR,
    TRIALS_FILE,
    BenchSettings,
    JobKey,
    drop_cut_line,
    prepare_folder,
    read_trials,
    record_session,
    row_key,
    scene_keys,
    tree_names,
    trial_seed,
)
from visograsp_bt.executive.bench_worker import (
    OUT_DIR,
    TrialFunction,
    TrialOutput,
    TrialPayload,
    TrialStart,
    failed_result,
    run_payload,
    scratch_folder,
    trial_task,
    write_files,
)
from visograsp_bt.executive.ray_cluster import RayCluster, check_address, ray_cluster
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.sim_trial_run import TrialOptions
from visograsp_bt.executive.tree_file import parse_tree_file
from visograsp_bt.scenes.resolve import resolve_scene
from visograsp_bt.scenes.schema import Scene

POLL_S = 0.5
"""How often the driver checks time limits and refreshes the progress bar while trials run (s)."""
ATTEMPTS = 2
"""Runs of a trial whose worker process died: the first and one retry."""
CRASHED_DIR = "crashed-attempt-{n}"
"""Subfolder of a trial's folder with the partial files of an attempt whose worker died (this machine)."""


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

    def failed(self, reason: str) -> RunResult:
        """This trial recorded as failed (aborted, ``end_reason`` exception) with ``reason``."""
        return failed_result(self.scene, str(self.options.tree), self.options.seed, reason)


@dataclass(frozen=True)
class BenchOutcome:
    """What one bench session did.

    Attributes:
        total: jobs of the bench.
        finished: jobs with a line in ``trials.jsonl`` (this and earlier sessions).
        ran: trials this session finished.
        interrupted: the session was stopped by Ctrl-C.
        wall_time_s: this session's wall time (s).
        retried: trials run again because their worker process died.
        timed_out: trials cancelled at the wall-time limit.
        ray_start_s: seconds Ray took to start (or to connect).

    """

    total: int
    finished: int
    ran: int
    interrupted: bool
    wall_time_s: float
    retried: int = 0
    timed_out: int = 0
    ray_start_s: float = 0.0


def expand_jobs(settings: BenchSettings, base: TrialOptions, directory: Path) -> list[Job]:
    """Every (tree, scene, trial) of the bench, trees outermost, trials innermost."""
    jobs = []
    for tree_file, tree in zip(settings.trees, tree_names(settings.trees), strict=True):
        for scene_arg, scene in zip(settings.scenes, scene_keys(settings.scenes), strict=True):
            for k in range(settings.trials):
                seed = trial_seed(settings.seed, k)
                rearrange = seed if settings.rearrange and k > 0 else None
                options = dataclasses.replace(base, tree=Path(tree_file), seed=seed, rearrange_seed=rearrange)
                out = directory / RUNS_DIR / tree / scene / f"trial-{k}"
                jobs.append(Job(tree, scene, k, scene_arg, options, out))
    return jobs


class TrialInputs:
    """What the driver ships: each scene resolved once, each tree's files read once, at the bench's start."""

    def __init__(self, settings: BenchSettings) -> None:
        self.scenes: dict[str, tuple[Scene, bool] | UserInputError] = {}
        for arg in settings.scenes:
            try:
                self.scenes[arg] = resolve_scene(arg)
            except UserInputError as exc:  # recorded as a failed trial of each job of that scene
                self.scenes[arg] = exc
        self.trees = {tree: tree_sources(Path(tree)) for tree in settings.trees}

    def payload(self, job: Job) -> TrialPayload:
        """The job's payload.

        Raises:
            UserInputError: the job's scene did not resolve.

        """
        scene = self.scenes[job.scene_arg]
        if isinstance(scene, UserInputError):
            raise scene
        return TrialPayload(scene[0], scene[1], job.options, self.trees[str(job.options.tree)])


def tree_sources(tree: Path) -> dict[str, str]:
    """The text of a tree file and of every file it includes, by resolved path (the tree first)."""
    return {str(p): p.read_text(encoding="utf-8") for p in parse_tree_file(tree).sources}


def read_checkpoint(path: str | None) -> bytes | None:
    """The grasp checkpoint's bytes (shipped once to the object store), None without one.

    Raises:
        UserInputError: the file cannot be read.

    """
    if path is None:
        return None
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise UserInputError(f"--grasp-checkpoint {path}: cannot read ({exc.strerror})") from exc


@contextmanager
def ctrl_c_event() -> Iterator[threading.Event]:
    """An event that Ctrl-C (SIGINT) sets, for the ``with`` block (in the main thread; elsewhere never set).

    Ray's driver library takes SIGINT over at the C level when it connects, so a ``KeyboardInterrupt``
    would not reach the bench loop; Python's handler is installed again here, and the loop stops at the
    next check instead of in the middle of writing a line.
    """
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: event.set())
    try:
        yield event
    finally:
        signal.signal(signal.SIGINT, previous)


Reporter = Callable[[Job, dict[str, Any]], None]
"""Called in the driver after each finished trial with its job and its ``trials.jsonl`` line."""


@dataclass
class _Running:
    """A submitted trial: its task, and where and since when it runs (once its start arrived)."""

    job: Job
    attempt: int
    task: Any  # ray.ObjectRefGenerator
    scratch: Path | None
    start: TrialStart | None = None
    started_at: float | None = None


class _Driver:
    """The driver's loop state: running tasks, the ``trials.jsonl`` file, counts."""

    def __init__(
        self,
        trials_file: IO[str],
        submit: Callable[[Job, str], Any],
        trial_timeout_s: float | None,
        on_trial: Reporter | None,
    ) -> None:
        self.session = uuid.uuid4().hex[:12]
        self.trials_file = trials_file
        self.submit_task = submit
        self.trial_timeout_s = trial_timeout_s
        self.on_trial = on_trial
        self.running: list[_Running] = []
        self.ran = self.retried = self.timed_out = 0

    def submit(self, job: Job, attempt: int) -> None:
        """Start ``job`` (its folder emptied on the first attempt); a scene that did not resolve fails it."""
        if attempt == 1:
            shutil.rmtree(job.out_dir, ignore_errors=True)
        scratch_name = f"visograsp-trial-{self.session}-{job.tree}-{job.scene}-{job.trial}-{attempt}"
        try:
            task = self.submit_task(job, scratch_name)
        except UserInputError as exc:
            self.finish(_Running(job, attempt, None, None), job.failed(f"error: UserInputError: {exc}"))
            return
        self.running.append(_Running(job, attempt, task, scratch_folder(scratch_name)))

    def wait(self) -> None:
        """Handle what arrived within :data:`POLL_S`, then cancel the trials past the time limit."""
        if self.running:
            ready, _ = ray.wait([r.task for r in self.running], num_returns=1, timeout=POLL_S)
            ready_ids = {id(task) for task in ready}
            for run in [r for r in self.running if id(r.task) in ready_ids]:
                self.handle(run)
        else:
            time.sleep(POLL_S)
        if self.trial_timeout_s is not None:
            now = time.perf_counter()
            for run in [r for r in self.running if r.started_at is not None]:
                assert run.started_at is not None
                if now - run.started_at > self.trial_timeout_s:
                    self.cancel(run)
                    self.timed_out += 1
                    reason = (
                        f"timeout: the trial ran longer than --trial-timeout {self.trial_timeout_s:g} s "
                        "(wall time) and was cancelled"
                    )
                    self.finish(run, run.job.failed(reason))

    def handle(self, run: _Running) -> None:
        """The next item of a ready task: its start, its output, or its error."""
        try:
            item = ray.get(next(run.task))
        except StopIteration:
            item = None
        except ray.exceptions.RayTaskError as exc:  # the task raised (run_payload itself never does)
            self.running.remove(run)
            self.finish(run, run.job.failed(f"error: {exc}"))
            return
        except ray.exceptions.RayError as exc:  # the worker process died, or its node
            self.running.remove(run)
            self.salvage(run, run.job.out_dir / CRASHED_DIR.format(n=run.attempt))
            if run.attempt < ATTEMPTS:
                self.retried += 1
                self.submit(run.job, run.attempt + 1)
            else:
                died = f"{type(exc).__name__}: {exc}"
                reason = f"error: the worker process died in each of {ATTEMPTS} attempts: {died}"
                self.finish(run, run.job.failed(reason))
            return
        if isinstance(item, TrialStart):
            run.start, run.started_at, run.scratch = item, time.perf_counter(), Path(item.scratch)
            return
        self.running.remove(run)
        if isinstance(item, TrialOutput):
            write_files(run.job.out_dir, item.files)
            self.record(run, item.result)
        else:
            self.finish(run, run.job.failed("error: the trial task ended without a result"))

    def cancel(self, run: _Running) -> None:
        """Kill the trial's worker process (Ray's force cancel) and forget the task."""
        ray.cancel(run.task, force=True)
        self.running.remove(run)

    def cancel_all(self) -> None:
        """Cancel every running trial (Ctrl-C); they run again on a resume, so their partial files go."""
        for run in list(self.running):
            self.cancel(run)
            if run.scratch is not None:
                shutil.rmtree(run.scratch, ignore_errors=True)

    def salvage(self, run: _Running, folder: Path) -> None:
        """Move a killed attempt's partial files from its scratch folder into ``folder``.

        Only where the driver sees that folder: a worker on this machine (or on a shared file system).
        """
        if run.scratch is None:
            return
        if (run.scratch / OUT_DIR).is_dir():
            shutil.copytree(run.scratch / OUT_DIR, folder, dirs_exist_ok=True)
        shutil.rmtree(run.scratch, ignore_errors=True)

    def finish(self, run: _Running, result: RunResult) -> None:
        """Record a trial the driver failed (partial files kept beside its ``result.json``, see salvage)."""
        self.salvage(run, run.job.out_dir)
        result.write(run.job.out_dir)
        self.record(run, result.to_dict())

    def record(self, run: _Running, result: dict[str, Any]) -> None:
        """Append the trial's ``trials.jsonl`` line (flushed) and report it."""
        job, attempt, start = run.job, run.attempt, run.start
        where = f"{start.host}:{start.pid}" if start is not None else ""
        job_info = {
            "tree": job.tree,
            "scene": job.scene,
            "trial": job.trial,
            "attempts": attempt,
            "worker": where,
        }
        row = {**result, JOB_KEY: job_info}
        self.trials_file.write(json.dumps(row, default=str) + "\n")
        self.trials_file.flush()
        self.ran += 1
        if self.on_trial is not None:
            self.on_trial(job, row)


def run_bench(
    directory: Path,
    settings: BenchSettings,
    base: TrialOptions,
    *,
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    trial_timeout_s: float | None = None,
    on_start: Callable[[int, list[dict[str, Any]]], None] | None = None,
    on_trial: Reporter | None = None,
    on_poll: Callable[[], None] | None = None,
    trial_function: TrialFunction = run_payload,
) -> BenchOutcome:
    """Run (or continue) a bench in ``directory`` on Ray.

    Args:
        directory: the bench folder.
        settings: what to run.
        base: trial options shared by every job (tree and seed are set per job).
        workers: CPUs of the local Ray instance (default 1); with ``address``, trials at a time (default:
            the cluster's CPUs). See :func:`~visograsp_bt.executive.ray_cluster.ray_cluster`.
        address: a Ray cluster (``HOST:PORT`` or ``auto``); None starts a local instance for the bench.
        resume: continue the bench in ``directory``: skip the trials already in ``trials.jsonl``.
        trial_timeout_s: wall-time limit of one trial from its start on the worker (s); None: no limit.
        on_start: called with the number of jobs and the lines already in ``trials.jsonl``.
        on_trial: called after each finished trial.
        on_poll: called about every :data:`POLL_S` while trials run (progress refresh).
        trial_function: what a worker runs for a trial (:func:`~bench_worker.run_payload`).

    Returns:
        What this session did; Ctrl-C ends the session early with ``interrupted`` set.

    Raises:
        UserInputError: see :func:`prepare_folder`, :func:`read_trials` and :func:`ray_cluster`, an
            unreadable grasp checkpoint, a time limit that is not positive.

    """
    if trial_timeout_s is not None and not trial_timeout_s > 0:
        raise UserInputError(
            f"bench: --trial-timeout must be a positive number of seconds, got {trial_timeout_s}"
        )
    if workers is not None and workers < 1:
        raise UserInputError(f"bench: --workers must be at least 1, got {workers}")
    if address is not None:
        check_address(address)  # before the folder is made
    checkpoint = read_checkpoint(base.grasp_checkpoint)
    prepare_folder(directory, settings, resume=resume)
    jobs = expand_jobs(settings, base, directory)
    drop_cut_line(directory)
    rows = read_trials(directory)
    done = {row_key(row) for row in rows}
    pending = collections.deque(job for job in jobs if job.key not in done)
    inputs = TrialInputs(settings)
    with ray_cluster(directory, workers=workers, address=address) as cluster:
        return _run_jobs(
            directory,
            cluster,
            jobs,
            rows,
            pending,
            inputs,
            checkpoint,
            trial_timeout_s,
            on_start,
            on_trial,
            on_poll,
            trial_function,
        )


def _run_jobs(
    directory: Path,
    cluster: RayCluster,
    jobs: list[Job],
    rows: list[dict[str, Any]],
    pending: collections.deque[Job],
    inputs: TrialInputs,
    checkpoint: bytes | None,
    trial_timeout_s: float | None,
    on_start: Callable[[int, list[dict[str, Any]]], None] | None,
    on_trial: Reporter | None,
    on_poll: Callable[[], None] | None,
    trial_function: TrialFunction,
) -> BenchOutcome:
    """The driver loop of :func:`run_bench` on a started Ray instance."""
    remote = ray.remote(num_cpus=1, max_retries=0, max_calls=1, num_returns="streaming")(trial_task)
    checkpoint_ref: Any = ray.put(checkpoint) if checkpoint is not None else None  # fetched once per node

    def submit(job: Job, scratch_name: str) -> Any:
        return remote.remote(trial_function, inputs.payload(job), checkpoint_ref, scratch_name)

    if on_start is not None:
        on_start(len(jobs), rows)
    started_at, t0 = time.strftime("%Y-%m-%dT%H:%M:%S%z"), time.perf_counter()
    slots = cluster.slots()
    interrupted = False
    with open(directory / TRIALS_FILE, "a", encoding="utf-8") as trials_file, ctrl_c_event() as ctrl_c:
        driver = _Driver(trials_file, submit, trial_timeout_s, on_trial)
        try:
            while (pending or driver.running) and not ctrl_c.is_set():
                slots = cluster.slots()
                while pending and len(driver.running) < slots:
                    driver.submit(pending.popleft(), 1)
                driver.wait()
                if on_poll is not None:
                    on_poll()
        except KeyboardInterrupt:
            ctrl_c.set()
        if ctrl_c.is_set():
            interrupted = True
            driver.cancel_all()
    wall = time.perf_counter() - t0
    record_session(
        directory,
        {
            "started": started_at,
            "wall_time_s": wall,
            "trials_run": driver.ran,
            "workers": slots,
            "interrupted": interrupted,
            "trial_timeout_s": trial_timeout_s,
            "retried": driver.retried,
            "timed_out": driver.timed_out,
            **cluster.describe(),
        },
    )
    return BenchOutcome(
        len(jobs),
        len(rows) + driver.ran,
        driver.ran,
        interrupted,
        wall,
        driver.retried,
        driver.timed_out,
        cluster.start_s,
    )
