"""Checks of command-line values that argparse's types do not make: ranges, output paths, run folders.

The ``*_arg`` functions are argparse ``type=`` callables (a bad value exits 2 naming the option);
the path checks raise :class:`~visograsp_bt.errors.UserInputError` naming the option and the path.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable
from pathlib import Path

from visograsp_bt.errors import UserInputError

RESULT_FILE = "result.json"
"""The file that marks a finished run folder."""

RUN_FILES = (RESULT_FILE, "ticks.jsonl", "run.mcap")
"""The files a run writes into its folder (an overwritten run's are removed first)."""


def seed_arg(text: str) -> int:
    """A seed: an integer >= 0 (numpy's generators refuse negative seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_seconds_arg(text: str) -> float:
    """A duration in seconds: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def check_output_file(option: str, path: Path, suffixes: Iterable[str]) -> None:
    """An output file: a known suffix, an existing parent folder, not a folder itself.

    Raises:
        UserInputError: naming ``option`` and ``path``.

    """
    allowed = tuple(suffixes)
    if path.suffix.lower() not in allowed:
        raise UserInputError(
            f"{option} {path}: unknown format '{path.suffix or '(none)'}'; use one of {', '.join(allowed)}"
        )
    if path.is_dir():
        raise UserInputError(f"{option} {path}: is a folder; give a file name")
    parent = path.parent
    if not parent.is_dir():
        what = "is not a folder" if parent.exists() else "does not exist"
        raise UserInputError(f"{option} {path}: the folder {parent} {what}")


def check_run_folder(option: str, path: Path, *, overwrite: bool) -> None:
    """A folder a run may write into: new, empty, or (with ``overwrite``) a finished run's folder.

    Nothing is created here, so that bad input found later leaves nothing behind.

    Raises:
        UserInputError: ``path`` is a file, holds a finished run (without ``overwrite``), or holds other
            files.

    """
    if path.exists() and not path.is_dir():
        raise UserInputError(f"{option} {path}: exists and is not a folder")
    if not path.is_dir() or not any(path.iterdir()):
        return
    if (path / RESULT_FILE).is_file():
        if not overwrite:
            raise UserInputError(
                f"{option} {path}: holds a finished run ({RESULT_FILE}); "
                "pass --overwrite to replace it, or choose another folder"
            )
        return
    raise UserInputError(f"{option} {path}: is not empty and holds no run; choose a new or empty folder")


def make_run_folder(option: str, path: Path) -> bool:
    """Create the run folder (and its parents); True when it did not exist before.

    Raises:
        UserInputError: it cannot be created or written (names the reason).

    """
    existed = path.is_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        if not existed:
            remove_if_empty(path)
        raise UserInputError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from exc
    return not existed


def remove_if_empty(path: Path) -> None:
    """Remove ``path`` when it is an empty folder (after bad input stopped a run before it wrote)."""
    try:
        path.rmdir()
    except OSError:
        pass
