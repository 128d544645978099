"""Resolve a SCENE argument: a bundled name, a scene file, or a generated random scene."""

from __future__ import annotations

from visograsp_bt.scenes.random_scenes import random_scene_from_name
from visograsp_bt.scenes.schema import Scene, load_scene


def resolve_scene(name: str) -> tuple[Scene, bool]:
    """The scene a SCENE argument names, and whether its target must be chosen after settling.

    Args:
        name: ``paper-1-red-cup``, a path to a scene file, or ``random-pile:SEED[:N]`` /
            ``random-packed:SEED[:N]`` (their target: the object least visible from the initial view).

    Raises:
        UserInputError: an unknown name, a bad file, or a malformed random-scene name.
    """
    generated = random_scene_from_name(name)
    if generated is not None:
        return generated, True
    return load_scene(name), False
