"""The ``visograsp`` command line: one sub-command module per concept.

Each module in :data:`COMMAND_MODULES` exposes ``register(subparsers)`` which adds its sub-command(s)
and sets ``func`` on the parser to a callable ``(args) -> int`` (the exit code).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

COMMAND_MODULES: tuple[str, ...] = (
    "visograsp_bt.cli.scenes_cmd",
    "visograsp_bt.cli.tree_cmd",
    "visograsp_bt.cli.logs_cmd",
    "visograsp_bt.cli.vlm_cmd",
    "visograsp_bt.cli.field_cmd",
    "visograsp_bt.cli.grasps_cmd",
    "visograsp_bt.cli.perceive_cmd",
    "visograsp_bt.cli.run_cmd",
    "visograsp_bt.cli.bench_cmd",
    "visograsp_bt.cli.robot_cmd",
    "visograsp_bt.cli.gripper_cmd",
    "visograsp_bt.cli.calibrate_cmd",
)
"""Sub-command modules, in the order ``visograsp --help`` lists them."""

COMMAND_ALIASES: dict[str, str] = {
    "scene": "visograsp_bt.cli.scenes_cmd",
    "vlm-check": "visograsp_bt.cli.vlm_cmd",
}
"""Sub-commands whose module is not ``visograsp_bt.cli.<command>_cmd``."""


def command_module(command: str) -> str | None:
    """The module that registers ``command`` (None when unknown): a command imports only its own module,
    so ``tree show`` loads no simulator. A test checks this against what the modules register.
    """
    module = COMMAND_ALIASES.get(command, f"visograsp_bt.cli.{command.replace('-', '_')}_cmd")
    return module if module in COMMAND_MODULES else None


EXIT_USAGE = 2
"""Exit code for bad input (a malformed file, an unknown name): the error names the problem."""

EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT); ``visograsp run`` exits 143 (128 + SIGTERM) after SIGTERM."""

EXIT_BROKEN_PIPE = 141
"""Exit code when the reader of stdout went away (128 + SIGPIPE), e.g. ``visograsp ... | head``."""


def build_parser(modules: Sequence[str] = COMMAND_MODULES) -> argparse.ArgumentParser:
    """The top-level parser with the sub-commands of ``modules`` (all by default)."""
    parser = argparse.ArgumentParser(prog="visograsp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


@contextmanager
def _ctrl_c_noted() -> Iterator[list[int]]:
    """While the sub-commands are imported (seconds: torch, open3d, pybullet), note a Ctrl-C instead of
    raising it mid-import; ``main`` reports it once the imports are done. A noted press cannot be lost
    to code that catches exceptions around an import, and it is seen also when the process started with
    SIGINT ignored (a background job of a non-interactive shell, where Python installs no
    KeyboardInterrupt handler). In fresh-clone CI runs started that way a Ctrl-C 1 s after start was
    lost and the run went on (exit 0); which of the two it was is not known. Main thread only.
    """
    noted: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield noted
        return
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: noted.append(signum))
    try:
        yield noted
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``visograsp`` console script."""
    try:  # Ctrl-C while the sub-commands are imported gives a message too
        argv = list(sys.argv[1:] if argv is None else argv)
        module = command_module(argv[0]) if argv else None
        with _ctrl_c_noted() as pressed:
            parser = build_parser((module,) if module is not None else COMMAND_MODULES)
        if pressed:
            raise KeyboardInterrupt
        args = parser.parse_args(argv)
        return int(args.func(args))
    except KeyboardInterrupt:
        print("visograsp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader closed the pipe: nothing more can be printed. Point stdout at /dev/null so the
        # interpreter's final flush does not raise again, and exit as a SIGPIPE'd program would.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
