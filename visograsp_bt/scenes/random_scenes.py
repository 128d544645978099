"""Seeded random scenes in the two clutter types of VGN (Breyer et al.): *pile* and *packed*.

* Pile: objects in random orientations are dropped from stacked heights into a temporary box
  (``Scene.drop_box_m``) that is removed once they have settled, leaving a pile.
* Packed: objects stand upright next to each other with small gaps.

The generators are pure Python/numpy and return a :class:`~visograsp_bt.scenes.schema.Scene` whose
``target`` is a placeholder (the first object): the real target, the object least visible from the
initial view, needs rendering and is chosen on the simulator side
(:func:`drivers.pybullet.scene_builder.choose_hidden_target`, ``SimTrial.create(..., hidden_target=True)``).
Every object fits an 85 mm parallel gripper (one extent at most 80 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.schema import ObjectSpec, Scene, Shape


@dataclass(frozen=True)
class Prototype:
    """A kind of household object with ranges of its extents (m).

    Attributes:
        noun: what a person calls it ("cup").
        shape: the scene shape.
        size_min: smallest extents (x, y, z).
        size_max: largest extents (x, y, z).
        round_xy: x and y extents are equal (cups, cans, balls).

    """

    noun: str
    shape: Shape
    size_min: tuple[float, float, float]
    size_max: tuple[float, float, float]
    round_xy: bool = False


PROTOTYPES: tuple[Prototype, ...] = (
    Prototype("cup", "cup", (0.065, 0.065, 0.08), (0.08, 0.08, 0.11), round_xy=True),
    Prototype("bowl", "bowl", (0.11, 0.11, 0.045), (0.15, 0.15, 0.065), round_xy=True),
    Prototype("box", "box", (0.04, 0.06, 0.04), (0.07, 0.15, 0.14)),
    Prototype("can", "cylinder", (0.05, 0.05, 0.08), (0.075, 0.075, 0.14), round_xy=True),
    Prototype("ball", "sphere", (0.05, 0.05, 0.05), (0.075, 0.075, 0.075), round_xy=True),
    Prototype("fruit", "ellipsoid", (0.05, 0.05, 0.06), (0.07, 0.07, 0.10)),
)
"""What random scenes are made of."""

PACKED_SHAPES: frozenset[str] = frozenset({"cup", "bowl", "box", "cylinder"})
"""Shapes that can stand upright in a packed scene."""

COLOR_WORDS: dict[str, str] = {
    "red": "red",
    "blue": "royalblue",
    "green": "seagreen",
    "yellow": "gold",
    "orange": "darkorange",
    "purple": "purple",
    "white": "white",
    "pink": "hotpink",
    "brown": "sienna",
    "gray": "gray",
}
"""Colour word in the label -> CSS colour of the body."""


@dataclass(frozen=True)
class RandomSceneSettings:
    """Layout parameters of random scenes.

    Attributes:
        pile_radius_m: objects of a pile drop from within this radius of the origin (m).
        pile_box_m: side of the temporary box the pile settles in (m), see ``Scene.drop_box_m``.
        pile_drop_gap_m: vertical gap between stacked drop positions (m).
        pile_first_height_m: lowest drop height above the table of the first object's bottom (m).
        packed_region_m: packed objects stay inside a square of this side around the origin (m).
        packed_gap_m: gap between neighbouring packed footprints (m).
        packed_tries: placement attempts per packed object before the region counts as full.
        density_kg_m3: density for the objects' masses (m^3 of their bounding box, times a fill factor).

    """

    pile_radius_m: float = 0.06
    pile_box_m: float = 0.22
    pile_drop_gap_m: float = 0.01
    pile_first_height_m: float = 0.01
    packed_region_m: float = 0.35
    packed_gap_m: float = 0.004
    packed_tries: int = 200
    density_kg_m3: float = 300.0


def _sample_object(
    rng: np.random.Generator, prototypes: list[Prototype], used: set[str]
) -> tuple[Prototype, str, str, list[float]]:
    proto = prototypes[int(rng.integers(len(prototypes)))]
    words = [w for w in COLOR_WORDS if f"{w} {proto.noun}" not in used]
    word = words[int(rng.integers(len(words)))]
    size = rng.uniform(proto.size_min, proto.size_max)
    if proto.round_xy:
        size[1] = size[0]
        if proto.shape == "sphere":
            size[2] = size[0]
    return proto, f"{word} {proto.noun}", COLOR_WORDS[word], [round(float(s), 4) for s in size]


def _mass(size: list[float], settings: RandomSceneSettings) -> float:
    return round(float(settings.density_kg_m3 * np.prod(size) * 0.5), 4)


def random_pile_scene(seed: int, n_objects: int = 6, *, settings: RandomSceneSettings | None = None) -> Scene:
    """Objects in random orientations, stacked above a small region, to be dropped into a pile.

    Args:
        seed: random seed (the same seed gives the same scene).
        n_objects: number of objects.
        settings: layout parameters.

    Returns:
        The scene (target: a placeholder, see the module docstring).

    """
    settings = settings or RandomSceneSettings()
    rng = np.random.default_rng(seed)
    used: set[str] = set()
    objects = []
    bottom = settings.pile_first_height_m
    for _ in range(n_objects):
        proto, label, color, size = _sample_object(rng, list(PROTOTYPES), used)
        used.add(label)
        radius = 0.5 * float(np.linalg.norm(size))  # bounding sphere: any orientation fits the drop slot
        r, phi = settings.pile_radius_m * np.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * np.pi)
        position = [
            round(float(r * np.cos(phi)), 4),
            round(float(r * np.sin(phi)), 4),
            round(bottom + radius, 4),
        ]
        rpy = [round(float(a), 1) for a in rng.uniform(-180.0, 180.0, size=3)]
        objects.append(
            ObjectSpec(
                label=label,
                shape=proto.shape,
                size=size,
                color=color,
                position=position,
                rpy_deg=rpy,
                mass=_mass(size, settings),
            )
        )
        bottom += 2.0 * radius + settings.pile_drop_gap_m
    return Scene(
        name=f"random-pile-{seed}-{n_objects}",
        description=f"Random pile of {n_objects} objects (seed {seed}), dropped VGN-style",
        target=objects[0].label,
        objects=objects,
        drop_box_m=settings.pile_box_m,
    )


def random_packed_scene(
    seed: int, n_objects: int = 6, *, settings: RandomSceneSettings | None = None
) -> Scene:
    """Upright objects packed next to each other around the origin.

    Each new object touches (up to ``packed_gap_m``) a random object already placed, in a random
    direction, without overlapping any footprint circle; fewer objects are placed when the region fills up.

    Args:
        seed: random seed.
        n_objects: number of objects wanted.
        settings: layout parameters.

    Returns:
        The scene (target: a placeholder, see the module docstring).

    """
    settings = settings or RandomSceneSettings()
    rng = np.random.default_rng(seed)
    prototypes = [p for p in PROTOTYPES if p.shape in PACKED_SHAPES]
    used: set[str] = set()
    objects: list[ObjectSpec] = []
    centres: list[tuple[np.ndarray, float]] = []
    half_region = settings.packed_region_m / 2.0
    for _ in range(n_objects):
        proto, label, color, size = _sample_object(rng, prototypes, used)
        radius = 0.5 * (size[0] if proto.round_xy else float(np.hypot(size[0], size[1])))
        for _ in range(settings.packed_tries):
            if not centres:
                xy = np.zeros(2)
            else:
                anchor, r_anchor = centres[int(rng.integers(len(centres)))]
                phi = rng.uniform(0.0, 2.0 * np.pi)
                xy = anchor + (r_anchor + radius + settings.packed_gap_m) * np.array(
                    [np.cos(phi), np.sin(phi)]
                )
            inside = np.all(np.abs(xy) + radius <= half_region)
            free = all(
                np.linalg.norm(xy - c) >= r + radius + settings.packed_gap_m - 1e-9 for c, r in centres
            )
            if inside and free:
                break
        else:
            continue
        used.add(label)
        centres.append((xy, radius))
        yaw = round(float(rng.uniform(-180.0, 180.0)), 1)
        position = [round(float(xy[0]), 4), round(float(xy[1]), 4), round(size[2] / 2.0 + 0.001, 4)]
        objects.append(
            ObjectSpec(
                label=label,
                shape=proto.shape,
                size=size,
                color=color,
                position=position,
                rpy_deg=[0.0, 0.0, yaw],
                mass=_mass(size, settings),
            )
        )
    return Scene(
        name=f"random-packed-{seed}-{n_objects}",
        description=f"Random packed scene of {len(objects)} upright objects (seed {seed})",
        target=objects[0].label,
        objects=objects,
    )


RANDOM_SCENE_KINDS = {"random-pile": random_pile_scene, "random-packed": random_packed_scene}
"""Name prefix -> generator, for scene names such as ``random-pile:3`` or ``random-packed:7:8``."""

DEFAULT_RANDOM_OBJECTS = 6
"""Objects in a random scene named without a count."""


def random_scene_from_name(name: str) -> Scene | None:
    """The random scene a name ``random-pile:SEED[:N]`` or ``random-packed:SEED[:N]`` asks for.

    Returns:
        The generated scene, or None when ``name`` is no random-scene name.

    Raises:
        UserInputError: the prefix matches but the seed or count is not a non-negative integer.

    """
    kind, _, rest = name.partition(":")
    if kind not in RANDOM_SCENE_KINDS or not rest:
        return None
    parts = rest.split(":")
    if len(parts) > 2 or not all(p.isdigit() for p in parts) or (len(parts) == 2 and int(parts[1]) < 1):
        raise UserInputError(
            f"random scene '{name}': expected {kind}:SEED or {kind}:SEED:N_OBJECTS (integers, N >= 1)"
        )
    n = int(parts[1]) if len(parts) == 2 else DEFAULT_RANDOM_OBJECTS
    return RANDOM_SCENE_KINDS[kind](int(parts[0]), n)
