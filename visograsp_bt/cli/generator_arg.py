"""``--generator geometric|learned`` and ``--grasp-checkpoint`` of ``run``, ``bench`` and ``grasps eval``."""

from __future__ import annotations

import argparse

from visograsp_bt.errors import UserInputError

GENERATORS = ("geometric", "learned")


def add_generator_arguments(parser: argparse.ArgumentParser, *, checkpoint: bool = True) -> None:
    """Add ``--generator`` (and ``--grasp-checkpoint`` unless the parser has it already)."""
    parser.add_argument(
        "--generator",
        choices=GENERATORS,
        default=None,
        help="grasp generator: geometric (default) or learned (the shipped models/vmf_contact.pt "
        "unless --grasp-checkpoint names another)",
    )
    if checkpoint:
        parser.add_argument(
            "--grasp-checkpoint", metavar="PATH", help="learned grasp generator checkpoint (local file)"
        )


def grasp_checkpoint_of(args: argparse.Namespace) -> str | None:
    """The checkpoint the options ask for (None: the geometric generator), checked by loading it.

    ``--grasp-checkpoint`` alone implies ``--generator learned``.

    Raises:
        UserInputError: ``--generator geometric`` with a checkpoint, or a checkpoint that is missing or
            not a VMFContactNet checkpoint of this version.

    """
    generator = getattr(args, "generator", None)
    path = getattr(args, "grasp_checkpoint", None)
    if generator == "geometric" and path:
        raise UserInputError("--grasp-checkpoint needs --generator learned (or no --generator)")
    if generator == "learned" and not path:
        from visograsp_bt.grasping.learned_generator import DEFAULT_CHECKPOINT

        path = str(DEFAULT_CHECKPOINT)
    if path:
        from visograsp_bt.grasping.learned_generator import load_checkpoint

        load_checkpoint(path)
    return path
