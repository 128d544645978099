"""Random scenes that load: a random-pile / random-packed draw that loses an object is drawn again.

Whether a dropped pile keeps every object on the table is a matter of physics, so each draw is set up
as trial 0 sets it up (:meth:`drivers.pybullet.trial.SimTrial.create`, seed 0) and the next draw
(``attempt`` 1, 2, ...) is taken when an object fell off or the scene did not come to rest. Draw 0 is
the seed's scene of earlier versions, so scenes that loaded before are unchanged.
"""

from __future__ import annotations

import functools

from drivers.pybullet.trial import SimTrial
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.random_scenes import random_scene_from_name
from visograsp_bt.scenes.schema import Scene

MAX_RANDOM_DRAWS = 20
"""Draws tried before giving up with an error."""


def _loads(scene: Scene) -> str:
    """Why the scene does not load and settle; empty when it does."""
    try:
        trial = SimTrial.create(scene, seed=0)
    except UserInputError as exc:
        return str(exc)
    try:
        return "" if trial.settle_report.at_rest else "did not come to rest"
    finally:
        trial.world.close()


@functools.lru_cache(maxsize=64)
def checked_random_scene(name: str) -> Scene:
    """The first draw of the random scene ``name`` that loads and settles.

    Raises:
        UserInputError: a malformed name (see :func:`random_scene_from_name`), or no draw loads.

    """
    reason = ""
    for attempt in range(MAX_RANDOM_DRAWS):
        scene = random_scene_from_name(name, attempt)
        if scene is None:
            raise UserInputError(f"'{name}' is not a random scene name")
        reason = _loads(scene)
        if not reason:
            return scene
    raise UserInputError(f"{name}: none of {MAX_RANDOM_DRAWS} draws loads and settles (last: {reason})")
