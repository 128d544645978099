"""Seeded random scenes in the two clutter types of VGN (Breyer et al.): *pile* and *packed*.

* Pile: objects in random orientations are dropped from stacked heights into a temporary box
  (``Scene.drop_box_m``) that is removed once they have settled, leaving a pile.
* Packed: objects stand upright next to each other with small gaps.

The generators are pure Python/numpy and return a :class:`~visograsp_bt.scenes.schema.Scene` whose
``target`` is a placeholder (the first object): the real target, the object least visible from the
initial view, needs rendering and is chosen on the simulator side
(:func:`drivers.pybullet.scene_builder.choose_hidden_target`, ``SimTrial.create(..., hidden_target=True)``).
Every object fits an 85 mm parallel gripper (one extent at most 80 mm). Both generators take up to
:data:`MAX_RANDOM_OBJECTS` objects; larger piles drop from several columns into a larger box, and the
packed region grows with the count, so every count up to the limit loads and settles.
"""

from __future__ import annotations

from collections.abc import Callable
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
        pile_radius_m: objects of a pile drop from within this radius of a column's centre (m).
        pile_box_m: side of the temporary box the pile settles in (m), see ``Scene.drop_box_m``; at least
            ``pile_column_pitch_m`` times the columns per side.
        pile_drop_gap_m: vertical gap between stacked drop positions (m).
        pile_first_height_m: lowest drop height above the table of the first object's bottom (m).
        pile_single_column_objects: piles of up to this many objects drop from one column (as before
            larger piles were possible, so their scenes are unchanged).
        pile_column_objects: objects per drop column of a larger pile, which drops from a grid of columns.
        pile_column_pitch_m: distance between neighbouring drop columns (m).
        packed_region_m: packed objects stay inside a square of this side around the origin (m), or of
            ``packed_pitch_m`` times the square root of the count when that is larger.
        packed_pitch_m: region side per square root of the object count (m).
        packed_gap_m: gap between neighbouring packed footprints (m).
        packed_tries: placement attempts per packed object before the region counts as full.
        density_kg_m3: density for the objects' masses (m^3 of their bounding box, times a fill factor).

    """

    pile_radius_m: float = 0.06
    pile_box_m: float = 0.22
    pile_drop_gap_m: float = 0.01
    pile_first_height_m: float = 0.01
    pile_single_column_objects: int = 6
    pile_column_objects: int = 4
    pile_column_pitch_m: float = 0.12
    packed_region_m: float = 0.35
    packed_pitch_m: float = 0.12
    packed_gap_m: float = 0.004
    packed_tries: int = 200
    density_kg_m3: float = 300.0


MAX_RANDOM_OBJECTS = 40
"""The most objects a random scene may have (the table holds no more as a pile or packed)."""


def _check_count(kind: str, n_objects: int) -> None:
    if not 1 <= n_objects <= MAX_RANDOM_OBJECTS:
        raise UserInputError(
            f"{kind}: {n_objects} objects asked for; a random scene holds 1 to {MAX_RANDOM_OBJECTS}"
        )


def _sample_object(
    rng: np.random.Generator, prototypes: list[Prototype], used: set[str]
) -> tuple[Prototype, str, str, list[float]]:
    """A prototype whose noun still has a free colour word, its label, colour and extents."""
    free = [p for p in prototypes if any(f"{w} {p.noun}" not in used for w in COLOR_WORDS)]
    proto = free[int(rng.integers(len(free)))]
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


def _rng(seed: int, attempt: int) -> np.random.Generator:
    """Draw 0 from the seed alone (the scenes of earlier benches), later draws from (seed, attempt)."""
    return np.random.default_rng(seed if attempt == 0 else [seed, attempt])


def random_pile_scene(
    seed: int, n_objects: int = 6, *, settings: RandomSceneSettings | None = None, attempt: int = 0
) -> Scene:
    """Objects in random orientations, stacked above a small region, to be dropped into a pile.

    Args:
        seed: random seed (the same seed gives the same scene).
        n_objects: number of objects.
        settings: layout parameters.
        attempt: the draw for this seed (a pile that loses an object over the table's edge is drawn
            again, see :func:`drivers.pybullet.random_check.checked_random_scene`).

    Returns:
        The scene (target: a placeholder, see the module docstring).

    """
    _check_count("random-pile", n_objects)
    settings = settings or RandomSceneSettings()
    rng = _rng(seed, attempt)
    used: set[str] = set()
    objects = []
    n_columns = (
        1
        if n_objects <= settings.pile_single_column_objects
        else -(-n_objects // settings.pile_column_objects)
    )
    per_side = int(np.ceil(np.sqrt(n_columns)))
    pitch = settings.pile_column_pitch_m
    grid = [
        ((i % per_side - (per_side - 1) / 2.0) * pitch, (i // per_side - (per_side - 1) / 2.0) * pitch)
        for i in range(n_columns)
    ]
    bottoms = [settings.pile_first_height_m] * n_columns
    spheres: list[tuple[float, float, float, float]] = []  # x, y, z, radius of every drop position
    for index in range(n_objects):
        proto, label, color, size = _sample_object(rng, list(PROTOTYPES), used)
        used.add(label)
        radius = 0.5 * float(np.linalg.norm(size))  # bounding sphere: any orientation fits the drop slot
        r, phi = settings.pile_radius_m * np.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * np.pi)
        column = index % n_columns
        x, y = grid[column][0] + r * np.cos(phi), grid[column][1] + r * np.sin(phi)
        z = bottoms[column] + radius
        for sx, sy, sz, sr in spheres:  # clear of the spheres of neighbouring columns, too
            reach = sr + radius + settings.pile_drop_gap_m
            horizontal = float(np.hypot(x - sx, y - sy))
            if horizontal < reach:
                z = max(z, sz + float(np.sqrt(reach**2 - horizontal**2)))
        spheres.append((float(x), float(y), z, radius))
        bottoms[column] = z + radius + settings.pile_drop_gap_m
        position = [round(float(x), 4), round(float(y), 4), round(z, 4)]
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
    return Scene(
        name=f"random-pile-{seed}-{n_objects}",
        description=f"Random pile of {n_objects} objects (seed {seed}), dropped VGN-style",
        target=objects[0].label,
        objects=objects,
        drop_box_m=max(settings.pile_box_m, per_side * pitch),
    )


def random_packed_scene(
    seed: int, n_objects: int = 6, *, settings: RandomSceneSettings | None = None, attempt: int = 0
) -> Scene:
    """Upright objects packed next to each other around the origin.

    Each new object touches (up to ``packed_gap_m``) a random object already placed, in a random
    direction, without overlapping any footprint circle; fewer objects are placed when the region fills up.

    Args:
        seed: random seed.
        n_objects: number of objects wanted.
        settings: layout parameters.
        attempt: the draw for this seed (see :func:`random_pile_scene`).

    Returns:
        The scene (target: a placeholder, see the module docstring).

    """
    _check_count("random-packed", n_objects)
    settings = settings or RandomSceneSettings()
    rng = _rng(seed, attempt)
    prototypes = [p for p in PROTOTYPES if p.shape in PACKED_SHAPES]
    used: set[str] = set()
    objects: list[ObjectSpec] = []
    centres: list[tuple[np.ndarray, float]] = []
    half_region = max(settings.packed_region_m, settings.packed_pitch_m * np.sqrt(n_objects)) / 2.0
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


RandomGenerator = Callable[..., Scene]
RANDOM_SCENE_KINDS: dict[str, RandomGenerator] = {
    "random-pile": random_pile_scene,
    "random-packed": random_packed_scene,
}
"""Name prefix -> generator, for scene names such as ``random-pile:3`` or ``random-packed:7:8``."""

DEFAULT_RANDOM_OBJECTS = 6
"""Objects in a random scene named without a count."""


def parse_random_name(name: str) -> tuple[str, int, int] | None:
    """(kind, seed, count) of ``random-pile:SEED[:N]`` or ``random-packed:SEED[:N]``; None for other names.

    Raises:
        UserInputError: the prefix matches but the seed or count is not an integer, or N is out of range.

    """
    kind, _, rest = name.partition(":")
    if kind not in RANDOM_SCENE_KINDS or not rest:
        return None
    parts = rest.split(":")
    if len(parts) > 2 or not all(p.isdigit() for p in parts) or (len(parts) == 2 and int(parts[1]) < 1):
        raise UserInputError(
            f"random scene '{name}': expected {kind}:SEED or {kind}:SEED:N_OBJECTS "
            f"(integers, 1 <= N <= {MAX_RANDOM_OBJECTS})"
        )
    n = int(parts[1]) if len(parts) == 2 else DEFAULT_RANDOM_OBJECTS
    _check_count(name, n)
    return kind, int(parts[0]), n


def random_scene_from_name(name: str, attempt: int = 0) -> Scene | None:
    """Draw ``attempt`` of the scene a name ``random-pile:SEED[:N]`` / ``random-packed:SEED[:N]`` asks for.

    Returns:
        The generated scene, or None when ``name`` is no random-scene name.

    Raises:
        UserInputError: see :func:`parse_random_name`.

    """
    parsed = parse_random_name(name)
    if parsed is None:
        return None
    kind, seed, n = parsed
    return RANDOM_SCENE_KINDS[kind](seed, n, attempt=attempt)
