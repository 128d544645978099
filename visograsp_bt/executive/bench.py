"""The bench harness: every (tree, scene, trial) as one ``visograsp run`` trial, in parallel processes.

Every trial runs in a fresh process (``spawn``): pybullet clients and the py_trees blackboard are per
process, a crash (even a segfault) fails that trial only, and Ctrl-C terminates the running trials and
leaves a folder that ``--resume`` continues. A trial that raises is recorded as a failed, aborted trial
with the error message. The folder's files: :mod:`visograsp_bt.executive.bench_folder`.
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench_folder import (
    JOB_KEY,
    RUNS_DIR,
    TRIALS_FILE,
    WORKER_LOG,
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
from visograsp_bt.executive.bench_worker import job_process_main
from visograsp_bt.executive.result import RESULT_FILE, RunResult
from visograsp_bt.executive.runner import EndReason
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.resolve import resolve_scene

POLL_S = 1.0
"""How often the parent refreshes the progress bar while trials run (s)."""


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
        end_reason=EndReason.EXCEPTION.value,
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
    drop_cut_line(directory)
    done = {row_key(row) for row in read_trials(directory)}
    pending = [job for job in jobs if job.key not in done]
    if on_start is not None:
        on_start(len(jobs), len(jobs) - len(pending))
    started_at, t0 = time.strftime("%Y-%m-%dT%H:%M:%S%z"), time.perf_counter()
    context = multiprocessing.get_context("spawn")  # a fresh interpreter per trial
    running: dict[int, tuple[Job, multiprocessing.process.BaseProcess]] = {}
    ran, interrupted = 0, False
    with open(directory / TRIALS_FILE, "a", encoding="utf-8") as trials_file:
        try:
            while pending or running:
                while pending and len(running) < workers:
                    job = pending.pop(0)
                    shutil.rmtree(job.out_dir, ignore_errors=True)
                    child = context.Process(
                        target=job_process_main,
                        args=(str(job.out_dir / WORKER_LOG), pickle.dumps(job)),
                        name=f"bench-{job.tree}-{job.scene}-{job.trial}",
                    )
                    child.start()
                    running[child.sentinel] = (job, child)
                for sentinel in multiprocessing.connection.wait(list(running), timeout=POLL_S):
                    job, process = running.pop(cast(int, sentinel))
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
    record_session(
        directory,
        {
            "started": started_at,
            "wall_time_s": wall,
            "trials_run": ran,
            "workers": workers,
            "interrupted": interrupted,
        },
    )
    return BenchOutcome(len(jobs), len(done) + ran, ran, interrupted, wall)


def _collect(job: Job, exitcode: int | None) -> dict[str, Any]:
    """The ``trials.jsonl`` line of a finished trial process (a failed trial when it left no result)."""
    path = job.out_dir / RESULT_FILE
    try:
        result = RunResult.read(path)
    except UserInputError as exc:
        result = failed_result(
            job, f"error: trial process exited with code {exitcode} without a result ({exc})"
        )
        result.write(job.out_dir)
    return {**result.to_dict(), JOB_KEY: {"tree": job.tree, "scene": job.scene, "trial": job.trial}}
