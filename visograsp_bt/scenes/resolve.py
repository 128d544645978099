"""Resolve a SCENE argument: a bundled name, a scene file, or a generated scene.

The one resolver behind every command that takes a scene (``run``, ``bench``, ``scene show``,
``perceive``, ``field``): ``paper-1-red-cup``, a path, ``random-pile:SEED[:N]`` /
``random-packed:SEED[:N]``, or ``occluded:KIND:SEED``.
"""

from __future__ import annotations

from visograsp_bt.scenes.occluded import parse_occluded_name
from visograsp_bt.scenes.random_scenes import parse_random_name
from visograsp_bt.scenes.schema import Scene, load_scene

SCENE_HELP = (
    "bundled name, scene file, random-pile:SEED[:N] / random-packed:SEED[:N], or occluded:KIND:SEED "
    "(KIND: behind, under, inside, packed, stacked, mixed)"
)
"""Help text of SCENE arguments."""


def check_scene_name(name: str) -> None:
    """Check a SCENE argument without generating anything (cheap; for option parsing).

    Raises:
        UserInputError: what :func:`resolve_scene` would raise for a bad name or file, except that an
            ``occluded:`` scene is not generated (a well-formed name passes).

    """
    if parse_occluded_name(name) is None and parse_random_name(name) is None:
        load_scene(name)


def resolve_scene(name: str) -> tuple[Scene, bool]:
    """The scene a SCENE argument names, and whether its target must be chosen after settling.

    Args:
        name: ``paper-1-red-cup``, a path to a scene file, ``random-pile:SEED[:N]`` /
            ``random-packed:SEED[:N]`` (their target: the object least visible from the initial view; a
            draw that loses an object off the table is drawn again),
            or ``occluded:KIND:SEED`` (generated and checked in simulation, a few seconds; its target
            is part of the construction).

    Raises:
        UserInputError: an unknown name, a bad file, or a malformed generated-scene name.

    """
    occluded = parse_occluded_name(name)
    if occluded is not None:
        from drivers.pybullet.occluded_check import occluded_scene  # simulation, only when asked for

        return occluded_scene(*occluded), False
    if parse_random_name(name) is not None:
        from drivers.pybullet.random_check import checked_random_scene  # simulation, only when asked for

        return checked_random_scene(name), True
    return load_scene(name), False
