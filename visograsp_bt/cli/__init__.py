"""The ``visograsp`` command line: one sub-command module per concept.

Each module in :data:`COMMAND_MODULES` exposes ``register(subparsers)`` which adds its sub-command(s)
and sets ``func`` on the parser to a callable ``(args) -> int`` (the exit code).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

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
)
"""Sub-command modules, in the order ``visograsp --help`` lists them."""

EXIT_USAGE = 2
"""Exit code for bad input (a malformed file, an unknown name): the error names the problem."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered sub-command."""
    parser = argparse.ArgumentParser(prog="visograsp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``visograsp`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("visograsp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
