"""What one bench trial does on a Ray worker: rebuild its inputs, run the trial, send its files back.

A worker needs only the package installed: the driver ships the scene (parsed), the tree file and
every file it includes (their text), the perception settings (parsed) and the grasp checkpoint (its
bytes). The worker writes the tree files under a scratch folder (the driver's absolute paths mirrored
below it, so relative includes resolve), runs :func:`~visograsp_bt.executive.sim_trial_run.run_trial`
there with its stdout and stderr in ``worker.log``, and returns the result and every file of the trial
folder; the driver writes them into the bench folder. Each trial runs in a fresh worker process (the
task's ``max_calls=1``): one PyBullet client (DIRECT) per process, an empty py_trees blackboard.

The task is a generator: it first yields a :class:`TrialStart` (the driver's per-trial wall-time limit
counts from it, not from the submission), then the :class:`TrialOutput`.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from visograsp_bt.executive.bench_folder import WORKER_LOG
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.runner import EndReason
from visograsp_bt.executive.sim_trial_run import TrialOptions
from visograsp_bt.scenes.schema import Scene

TREE_DIR = "tree"
CHECKPOINT_FILE = "grasp_checkpoint.pt"
OUT_DIR = "out"


@dataclass(frozen=True)
class TrialPayload:
    """Everything a worker needs for one trial, by value.

    Attributes:
        scene: the scene (bench name) as the driver resolved it.
        hidden_target: choose the target after settling (generated scenes).
        options: the trial options; ``tree`` and ``grasp_checkpoint`` are the driver's paths.
        tree_sources: resolved path on the driver -> text, the tree file first, then its includes.

    """

    scene: Scene
    hidden_target: bool
    options: TrialOptions
    tree_sources: dict[str, str]


@dataclass(frozen=True)
class TrialStart:
    """The first thing a trial task yields: where it runs.

    Attributes:
        host: host name of the node.
        pid: the worker process.
        scratch: the trial's scratch folder on that node (partial files of a killed trial stay there).

    """

    host: str
    pid: int
    scratch: str


@dataclass(frozen=True)
class TrialOutput:
    """A finished trial: its ``result.json`` as a dict and its files (name in the trial folder -> bytes)."""

    result: dict[str, Any]
    files: dict[str, bytes]


TrialFunction = Callable[[TrialPayload, Path, bytes | None], RunResult]
"""Runs one trial into a folder: :func:`run_payload` (tests pass others, e.g. one that crashes)."""


def failed_result(scene: str, tree: str, seed: int, reason: str, detail: str = "") -> RunResult:
    """The record of a trial that did not produce a result: aborted, with the error message."""
    events = [{"t_s": 0.0, "kind": "exception", "traceback": detail}] if detail else []
    return RunResult(
        scene=scene,
        tree=tree,
        seed=seed,
        target="",
        aborted=True,
        abort_reason=reason,
        events=events,
        end_reason=EndReason.EXCEPTION.value,
    )


def materialise(payload: TrialPayload, scratch: Path, checkpoint: bytes | None) -> TrialOptions:
    """Write the shipped tree files (and checkpoint) under ``scratch``; the options that point at them."""
    root = scratch / TREE_DIR
    for source, text in payload.tree_sources.items():
        path = root / Path(source).relative_to(Path(source).anchor)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    main = next(iter(payload.tree_sources))
    fields: dict[str, Any] = {"tree": root / Path(main).relative_to(Path(main).anchor)}
    if checkpoint is not None:
        (scratch / CHECKPOINT_FILE).write_bytes(checkpoint)
        fields["grasp_checkpoint"] = str(scratch / CHECKPOINT_FILE)
    return dataclasses.replace(payload.options, **fields)


def run_payload(payload: TrialPayload, scratch: Path, checkpoint: bytes | None) -> RunResult:
    """Run the trial into ``scratch/out``; an exception becomes a failed trial (never raised)."""
    from visograsp_bt.executive.sim_trial_run import run_trial  # imported here: its output goes to worker.log

    t0 = time.perf_counter()
    out = scratch / OUT_DIR
    tree = str(payload.options.tree)
    try:
        options = materialise(payload, scratch, checkpoint)
        result = run_trial(payload.scene, options, out, hidden_target=payload.hidden_target)
    except Exception as exc:  # noqa: BLE001 - any failure of one trial is recorded, never ends the bench
        result = failed_result(
            payload.scene.name,
            tree,
            payload.options.seed,
            f"error: {type(exc).__name__}: {exc}",
            traceback.format_exc(),
        )
        result.wall_time_s = time.perf_counter() - t0
    result.tree = tree  # the driver's tree file, not the scratch copy
    result.write(out)
    return result


def read_files(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder``, by its path relative to it (POSIX separators)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def write_files(folder: Path, files: dict[str, bytes]) -> None:
    """Write what :func:`read_files` returned into ``folder``."""
    for name, data in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


@contextmanager
def output_to(log_path: Path) -> Iterator[None]:
    """Point this process's stdout and stderr (the file descriptors, so C libraries too) at ``log_path``."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    with open(log_path, "w", encoding="utf-8") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            ctypes.CDLL(None).fflush(None)  # C stdio buffers (pybullet's printf) into the log, not after it
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def scratch_folder(name: str) -> Path:
    """The scratch folder ``name`` in this machine's temporary folder."""
    return Path(tempfile.gettempdir()) / name


def trial_task(
    trial_function: TrialFunction, payload: TrialPayload, checkpoint: bytes | None, scratch_name: str
) -> Iterator[TrialStart | TrialOutput]:
    """The Ray task of one trial (a generator: :class:`TrialStart`, then :class:`TrialOutput`).

    ``scratch_name`` is unique to the bench session and attempt, so that the driver finds the folder of
    a worker that died on its machine even before its start arrived. Ctrl-C is ignored here: the
    driver cancels its trials.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    scratch = scratch_folder(scratch_name)
    scratch.mkdir(mode=0o700)
    yield TrialStart(os.uname().nodename, os.getpid(), str(scratch))
    try:
        with output_to(scratch / OUT_DIR / WORKER_LOG):
            result = trial_function(payload, scratch, checkpoint)
        output = TrialOutput(result.to_dict(), read_files(scratch / OUT_DIR))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)  # before the output goes: the driver may look for it
    yield output
