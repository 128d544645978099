"""Named scene suites of ``visograsp bench --suite NAME``.

* ``paper`` — the eight bundled paper scenes (frozen);
* ``occluded-dev`` — ``occluded:KIND:SEED`` for every kind, seeds :data:`DEV_SEEDS` (tune here);
* ``occluded-test`` — the same kinds, seeds :data:`TEST_SEEDS` (report here, never tune): the dev and
  test seed ranges are disjoint (dev below 1000, test from 1000);
* ``random`` — ``random-pile`` and ``random-packed`` scenes with seeds 0-7 (six objects each).
"""

from __future__ import annotations

from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.occluded import OCCLUDED_KINDS, OCCLUDED_PREFIX
from visograsp_bt.scenes.schema import bundled_scene_names

DEV_SEEDS: tuple[int, ...] = tuple(range(0, 5))
"""Seeds per kind of ``occluded-dev`` (the dev range is 0-999)."""

TEST_SEEDS: tuple[int, ...] = tuple(range(1000, 1005))
"""Seeds per kind of ``occluded-test`` (the test range is 1000-1999)."""

RANDOM_SEEDS: tuple[int, ...] = tuple(range(8))
"""Seeds of each random kind in ``random``."""


def _occluded(seeds: tuple[int, ...]) -> tuple[str, ...]:
    return tuple(f"{OCCLUDED_PREFIX}:{kind}:{seed}" for kind in OCCLUDED_KINDS for seed in seeds)


def suite_scenes(name: str) -> tuple[str, ...]:
    """The scene arguments of suite ``name``, in bench order.

    Raises:
        UserInputError: an unknown suite.

    """
    if name == "paper":
        return tuple(n for n in bundled_scene_names() if n.startswith("paper-"))
    if name == "occluded-dev":
        return _occluded(DEV_SEEDS)
    if name == "occluded-test":
        return _occluded(TEST_SEEDS)
    if name == "random":
        return tuple(f"{kind}:{seed}" for kind in ("random-pile", "random-packed") for seed in RANDOM_SEEDS)
    raise UserInputError(f"--suite '{name}': expected one of {', '.join(SUITE_NAMES)}")


SUITE_NAMES: tuple[str, ...] = ("paper", "occluded-dev", "occluded-test", "random")
"""The suites by name."""
