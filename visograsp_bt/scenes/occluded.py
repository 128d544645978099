"""Candidate hidden-target scenes (``occluded:KIND:SEED``), drawn by construction; pure numpy.

The kinds follow the paper's problem statement (pile and packed clutter; coverage and blocking) and
its eight scenes. The initial view looks from the robot's side (world -x) at 45 deg, so "in front of"
means at smaller x:

* ``behind``  — the target stands behind a High object (a tall box, or a tall can for narrow targets);
* ``under``   — covered: an upside-down cup over a small target, or a flat box lying on a flat target
  and overhanging it towards the camera;
* ``inside``  — in an open bowl, with a flat box resting across the rim;
* ``packed``  — in a ring of 3-6 taller neighbours, the first one in front;
* ``stacked`` — at the bottom of a stack (flat boxes, or upside-down cups as in paper scene 6), behind
  a High object (a stack's bottom is in plain sight from 45 deg otherwise);
* ``mixed``   — a covering core (under, inside or stacked) inside the surroundings of behind or packed.

Distractors fill the scene to 4-12 objects, one of them a look-alike of the target (same noun, other
colour). Feasible for a Robotiq 2F-85 by construction: the target and every object that covers or
blocks it have a horizontal extent of at most :attr:`OccludedSettings.graspable_m`, and every gap that
fingers must enter (beside the target, between it and its neighbours) is at least
:attr:`OccludedSettings.finger_clearance_m` (finger 12 mm plus margin). Objects start 1 mm apart
(:attr:`OccludedSettings.spawn_gap_m`), never overlapping.

A draw is only a candidate: whether it settles, keeps its arrangement and hides the target from the
start view is measured by rendering on the simulator side
(:func:`drivers.pybullet.occluded_check.generate_occluded_scene`), which re-draws with the next
``attempt`` until a draw passes. The scene file holds nothing beyond an ordinary scene file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.random_scenes import COLOR_WORDS
from visograsp_bt.scenes.schema import ObjectSpec, Scene, Shape

OCCLUDED_KINDS: tuple[str, ...] = ("behind", "under", "inside", "packed", "stacked", "mixed")
"""The kinds of ``occluded:KIND:SEED``."""

OCCLUDED_PREFIX = "occluded"


@dataclass(frozen=True)
class OccludedSettings:
    """Layout limits of generated hidden-target scenes (m unless said).

    Attributes:
        min_objects: fewest objects in a scene.
        max_objects: most objects in a scene.
        graspable_m: largest horizontal extent across which the target and every object that must be
            removed can be grasped (2F-85 stroke 85 mm, minus a margin).
        finger_clearance_m: smallest gap where fingers must go (finger thickness 12 mm plus margin).
        max_gap_m: largest gap between the target's group and its blocker or ring neighbours.
        spawn_gap_m: air gap between objects that rest on each other or on the table at spawn.
        distractor_region_m: distractors stand within a square of this side around the group.
        place_tries: placement attempts per distractor.
        density_kg_m3: density of solid objects (mass from the bounding box and a fill factor).

    """

    min_objects: int = 4
    max_objects: int = 12
    graspable_m: float = 0.08
    finger_clearance_m: float = 0.025
    max_gap_m: float = 0.035
    spawn_gap_m: float = 0.001
    distractor_region_m: float = 0.36
    place_tries: int = 200
    density_kg_m3: float = 350.0


CONTAINER_WALL_M = 0.004
CONTAINER_BASE_M = 0.006
BOWL_BASE_RATIO = 0.55
INSIDE_CLEARANCE_M = 0.02
"""Room beside a target inside a bowl, at its equator, for a finger (12 mm) plus margin (m)."""
"""Wall and base thickness and the flare of the simulated cups and bowls
(:class:`drivers.pybullet.objects.ShapeSettings` defaults), for the fit of what goes inside."""


@dataclass
class _Group:
    """Objects placed so far (the target's group first), in the scene's frame before the final shift."""

    objects: list[ObjectSpec] = field(default_factory=list)
    circles: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, radius on the table
    radius: float = 0.0  # footprint radius of the target's group around the origin
    height: float = 0.0  # top of the target's group
    target_top: float = 0.0


class _Namer:
    """Unique "colour noun" labels, with CSS colours from :data:`COLOR_WORDS`."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.used: set[str] = set()

    def name(self, noun: str, *, avoid_word: str | None = None) -> tuple[str, str]:
        words = [w for w in COLOR_WORDS if f"{w} {noun}" not in self.used and w != avoid_word]
        word = words[int(self.rng.integers(len(words)))]
        self.used.add(f"{word} {noun}")
        return f"{word} {noun}", COLOR_WORDS[word]


def _r(value: float) -> float:
    return round(float(value), 4)


def _mass(shape: Shape, size: tuple[float, float, float], settings: OccludedSettings) -> float | None:
    if shape in ("cup", "bowl"):
        return None  # the simulator's wall-area default
    fill = {"box": 1.0, "cylinder": np.pi / 4.0, "sphere": np.pi / 6.0, "ellipsoid": np.pi / 6.0}[shape]
    return _r(max(0.01, settings.density_kg_m3 * fill * float(np.prod(size))))


def _spec(
    label_color: tuple[str, str],
    shape: Shape,
    size: tuple[float, float, float],
    xyz: tuple[float, float, float],
    settings: OccludedSettings,
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> ObjectSpec:
    return ObjectSpec(
        label=label_color[0],
        shape=shape,
        size=[_r(s) for s in size],
        color=label_color[1],
        position=[_r(c) for c in xyz],
        rpy_deg=[round(float(a), 1) for a in rpy],
        mass=_mass(shape, size, settings),
    )


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


# ---- small solids that can be targets -----------------------------------------------------------

_SolidMaker = Callable[[np.random.Generator, float], tuple[str, Shape, tuple[float, float, float]]]


def _small_solid(rng: np.random.Generator, max_width: float) -> tuple[str, Shape, tuple[float, float, float]]:
    """(noun, shape, size) of a small solid at most ``max_width`` wide (and at most as tall)."""
    kind = int(rng.integers(3))
    if kind == 0:
        d = _u(rng, 0.035, max(0.036, min(0.055, max_width)))
        return "ball", "sphere", (d, d, d)
    if kind == 1:
        s = _u(rng, 0.03, max(0.031, min(0.045, max_width)))
        return "block", "box", (s, s, _u(rng, 0.03, s))
    d = _u(rng, 0.04, max(0.041, min(0.055, max_width)))
    return "fruit", "ellipsoid", (d, d * _u(rng, 0.85, 1.0), _u(rng, 0.8 * d, d))


def _standing_target(rng: np.random.Generator) -> tuple[str, Shape, tuple[float, float, float]]:
    """(noun, shape, size) of an ordinary target standing on the table (graspable, 4-9 cm tall)."""
    kind = int(rng.integers(5))
    if kind == 0:
        d = _u(rng, 0.065, 0.078)
        return "cup", "cup", (d, d, _u(rng, 0.07, 0.09))
    if kind == 1:
        d = _u(rng, 0.05, 0.07)
        return "can", "cylinder", (d, d, _u(rng, 0.06, 0.09))
    if kind == 2:
        d = _u(rng, 0.05, 0.072)
        return "ball", "sphere", (d, d, d)
    if kind == 3:
        d = _u(rng, 0.05, 0.07)
        return "fruit", "ellipsoid", (d, d * _u(rng, 0.85, 1.0), _u(rng, 0.06, 0.085))
    return "box", "box", (_u(rng, 0.04, 0.07), _u(rng, 0.05, 0.09), _u(rng, 0.04, 0.08))


# ---- cores: the target and what covers it, centred on the origin ---------------------------------


def _core_single(rng: np.random.Generator, namer: _Namer, s: OccludedSettings) -> tuple[_Group, str]:
    noun, shape, size = _standing_target(rng)
    target = namer.name(noun)
    g = _Group()
    g.objects.append(_spec(target, shape, size, (0.0, 0.0, size[2] / 2 + s.spawn_gap_m), s))
    g.radius = 0.5 * (size[0] if shape != "box" else float(np.hypot(size[0], size[1])))
    g.height = g.target_top = size[2] + s.spawn_gap_m
    return g, "stands"


def _core_under(rng: np.random.Generator, namer: _Namer, s: OccludedSettings) -> tuple[_Group, str]:
    g = _Group()
    if rng.uniform() < 0.6:  # an upside-down cup over a small solid
        d, h = _u(rng, 0.07, s.graspable_m), _u(rng, 0.08, 0.1)
        inner = d - 2 * CONTAINER_WALL_M
        noun, shape, size = _small_solid(rng, inner - 2 * 0.006)
        target = namer.name(noun)
        g.objects.append(_spec(target, shape, size, (0.0, 0.0, size[2] / 2 + s.spawn_gap_m), s))
        cup = namer.name("cup")
        g.objects.append(
            _spec(cup, "cup", (d, d, h), (0.0, 0.0, h / 2 + s.spawn_gap_m), s, (180.0, 0.0, 0.0))
        )
        g.radius, g.height, g.target_top = d / 2, h + s.spawn_gap_m, size[2]
        return g, "under an upside-down cup"
    # a flat box on a flat target, overhanging it towards the camera (and away) by more than its height
    tx, ty, tz = _u(rng, 0.04, 0.05), _u(rng, 0.05, 0.065), _u(rng, 0.025, 0.035)
    target = namer.name("box")
    g.objects.append(_spec(target, "box", (tx, ty, tz), (0.0, 0.0, tz / 2 + s.spawn_gap_m), s))
    lx, ly, lz = (
        tx + 2 * _u(rng, tz + 0.005, tz + 0.015),
        _u(rng, max(ty + 0.006, 0.06), 0.075),
        _u(rng, 0.015, 0.025),
    )
    lid = namer.name("sponge")
    z = tz + 2 * s.spawn_gap_m + lz / 2
    g.objects.append(_spec(lid, "box", (lx, ly, lz), (0.0, 0.0, z), s))
    g.radius, g.height, g.target_top = float(np.hypot(lx, ly)) / 2, z + lz / 2, tz
    return g, "under a flat box"


def _core_inside(rng: np.random.Generator, namer: _Namer, s: OccludedSettings) -> tuple[_Group, str]:
    d, h = _u(rng, 0.14, 0.16), _u(rng, 0.062, 0.075)
    rim = d / 2 - CONTAINER_WALL_M / 2
    base = BOWL_BASE_RATIO * rim
    for _ in range(20):  # a solid low enough to be inside, with finger room beside it at its equator
        noun, shape, size = _small_solid(rng, 0.06)
        z_eq = CONTAINER_BASE_M + size[2] / 2
        wall = base + (rim - base) * z_eq / h - CONTAINER_WALL_M / 2
        if size[2] + CONTAINER_BASE_M + 0.005 <= h and wall - size[0] / 2 >= INSIDE_CLEARANCE_M:
            break
    else:  # the smallest block always fits
        noun, shape, size = "block", "box", (0.03, 0.03, 0.03)
    target = namer.name(noun)
    g = _Group()
    g.objects.append(
        _spec(target, shape, size, (0.0, 0.0, CONTAINER_BASE_M + 2 * s.spawn_gap_m + size[2] / 2), s)
    )
    bowl = namer.name("bowl")
    g.objects.append(_spec(bowl, "bowl", (d, d, h), (0.0, 0.0, h / 2 + s.spawn_gap_m), s))
    # the flat box lies along the view (x), so it covers the target from every 45 deg line of sight
    lx, ly, lz = d + _u(rng, 0.03, 0.05), _u(rng, max(0.06, size[1] + 0.015), 0.075), _u(rng, 0.015, 0.025)
    lid = namer.name("box")
    z = h + 2 * s.spawn_gap_m + lz / 2
    g.objects.append(_spec(lid, "box", (lx, ly, lz), (0.0, 0.0, z), s))
    g.radius = max(d / 2, float(np.hypot(lx, ly)) / 2)
    g.height, g.target_top = z + lz / 2, CONTAINER_BASE_M + size[2]
    return g, "in a bowl under a flat box"


def _core_stacked(rng: np.random.Generator, namer: _Namer, s: OccludedSettings) -> tuple[_Group, str]:
    g = _Group()
    gap = s.spawn_gap_m
    if rng.uniform() < 0.5:  # flat boxes on a box
        sx, sy, sz = _u(rng, 0.05, 0.075), _u(rng, 0.06, 0.09), _u(rng, 0.04, 0.06)
        target = namer.name("box")
        g.objects.append(_spec(target, "box", (sx, sy, sz), (0.0, 0.0, sz / 2 + gap), s))
        top, g.target_top = sz + gap, sz + gap
        for _ in range(int(rng.integers(1, 3))):
            bx, by, bz = _u(rng, 0.045, sx), _u(rng, 0.05, sy + 0.01), _u(rng, 0.03, 0.05)
            z = top + gap + bz / 2
            yaw = _u(rng, -10.0, 10.0)
            g.objects.append(_spec(namer.name("box"), "box", (bx, by, bz), (0.0, 0.0, z), s, (0.0, 0.0, yaw)))
            top = z + bz / 2
        g.radius, g.height = float(np.hypot(sx, sy)) / 2 + 0.005, top
        return g, "at the bottom of a stack of boxes"
    d, h = _u(rng, 0.065, 0.078), _u(rng, 0.08, 0.095)  # upside-down cups, one on another (paper scene 6)
    target = namer.name("cup")
    g.objects.append(_spec(target, "cup", (d, d, h), (0.0, 0.0, h / 2 + gap), s, (180.0, 0.0, 0.0)))
    top = h + gap
    for _ in range(int(rng.integers(1, 3))):
        z = top + gap + h / 2
        g.objects.append(_spec(namer.name("cup"), "cup", (d, d, h), (0.0, 0.0, z), s, (180.0, 0.0, 0.0)))
        top = z + h / 2
    g.radius, g.height, g.target_top = d / 2, top, h + gap
    return g, "at the bottom of a stack of cups"


# ---- surroundings ---------------------------------------------------------------------------------


def _tall_object(
    rng: np.random.Generator, namer: _Namer, s: OccludedSettings, height: float, *, min_width: float
) -> tuple[tuple[str, str], Shape, tuple[float, float, float]]:
    """A High object: a tall box (at least ``min_width`` wide along y) or, when that is narrow, a tall can."""
    if min_width <= 0.06 and rng.uniform() < 0.3:
        d = _u(rng, max(min_width, 0.055), 0.075)
        return namer.name("can"), "cylinder", (d, d, height)
    width = _u(rng, max(min_width, 0.08), max(min_width, 0.08) + 0.06)
    return namer.name("box"), "box", (_u(rng, 0.05, 0.07), width, height)


def _surround_behind(rng: np.random.Generator, namer: _Namer, g: _Group, s: OccludedSettings) -> None:
    height = float(np.clip(g.target_top + _u(rng, 0.08, 0.13), 0.12, 0.22))
    label, shape, size = _tall_object(rng, namer, s, height, min_width=2 * g.radius + 0.03)
    yaw = _u(rng, -8.0, 8.0) if shape == "box" else 0.0
    c, sn = abs(np.cos(np.radians(yaw))), abs(np.sin(np.radians(yaw)))
    half_x = 0.5 * (size[0] * c + size[1] * sn) if shape == "box" else size[0] / 2
    x = -(g.radius + _u(rng, s.finger_clearance_m, s.max_gap_m) + half_x)
    y = _u(rng, -0.01, 0.01)
    g.objects.append(_spec(label, shape, size, (x, y, height / 2 + s.spawn_gap_m), s, (0.0, 0.0, yaw)))
    g.circles.append((x, y, 0.5 * float(np.hypot(size[0], size[1])) if shape == "box" else size[0] / 2))


def _surround_packed(rng: np.random.Generator, namer: _Namer, g: _Group, s: OccludedSettings) -> None:
    k = int(rng.integers(4, 7))
    start = 180.0 + _u(rng, -15.0, 15.0)
    for i in range(k):
        angle = np.radians(start + 360.0 * i / k + _u(rng, -10.0, 10.0))
        extra = _u(rng, 0.08, 0.13) if i == 0 else _u(rng, 0.04, 0.1)
        height = float(np.clip(g.target_top + extra, 0.1, 0.22))
        shape: Shape
        if rng.uniform() < 0.5:
            d = _u(rng, 0.055, 0.075)
            label, shape, size, r = namer.name("can"), "cylinder", (d, d, height), d / 2
        else:
            size = (_u(rng, 0.05, 0.07), _u(rng, 0.06, 0.1), height)
            label, shape, r = namer.name("box"), "box", 0.5 * float(np.hypot(size[0], size[1]))
        dist = g.radius + _u(rng, s.finger_clearance_m, s.max_gap_m) + r
        x, y = float(dist * np.cos(angle)), float(dist * np.sin(angle))
        if any(np.hypot(x - cx, y - cy) < r + cr + s.finger_clearance_m for cx, cy, cr in g.circles):
            namer.used.discard(label[0])
            continue
        yaw = float(np.degrees(angle)) if shape == "box" else 0.0  # the narrow side faces the target
        g.objects.append(_spec(label, shape, size, (x, y, height / 2 + s.spawn_gap_m), s, (0.0, 0.0, yaw)))
        g.circles.append((x, y, r))


# ---- distractors ----------------------------------------------------------------------------------


def _distractor(
    rng: np.random.Generator, noun: str | None
) -> tuple[str, Shape, tuple[float, float, float], float]:
    """(noun, shape, size, footprint radius) of an ordinary object standing upright."""
    nouns = ["cup", "bowl", "box", "can", "ball", "fruit"]
    if noun == "block":  # a look-alike of a small block
        side = _u(rng, 0.03, 0.045)
        return noun, "box", (side, side, _u(rng, 0.03, side)), side / np.sqrt(2.0)
    noun = noun if noun in nouns else nouns[int(rng.integers(len(nouns)))]
    if noun == "cup":
        d = _u(rng, 0.065, 0.08)
        return noun, "cup", (d, d, _u(rng, 0.08, 0.11)), d / 2
    if noun == "bowl":
        d = _u(rng, 0.11, 0.15)
        return noun, "bowl", (d, d, _u(rng, 0.045, 0.065)), d / 2
    if noun == "box":
        size = (_u(rng, 0.04, 0.07), _u(rng, 0.06, 0.15), _u(rng, 0.04, 0.14))
        return noun, "box", size, 0.5 * float(np.hypot(size[0], size[1]))
    if noun == "can":
        d = _u(rng, 0.05, 0.075)
        return noun, "cylinder", (d, d, _u(rng, 0.08, 0.14)), d / 2
    if noun == "ball":
        d = _u(rng, 0.05, 0.075)
        return noun, "sphere", (d, d, d), d / 2
    d = _u(rng, 0.05, 0.07)
    return "fruit", "ellipsoid", (d, d * _u(rng, 0.85, 1.0), _u(rng, 0.06, 0.1)), d / 2


def _free_spot(
    rng: np.random.Generator, g: _Group, s: OccludedSettings, r: float
) -> tuple[float, float] | None:
    """A random spot for a footprint of radius ``r``, ``finger_clearance_m`` from everything placed."""
    half = s.distractor_region_m / 2
    for _ in range(s.place_tries):
        x, y = _u(rng, -half + r, half - r), _u(rng, -half + r, half - r)
        if all(np.hypot(x - cx, y - cy) >= r + cr + s.finger_clearance_m for cx, cy, cr in g.circles):
            return x, y
    return None


def _add_distractors(
    rng: np.random.Generator, namer: _Namer, g: _Group, s: OccludedSettings, count: int, lookalike: str
) -> None:
    """Up to ``count`` upright distractors, the first a look-alike of the target (same noun)."""
    placed, need_lookalike = 0, True
    for _ in range(4 * count):
        if placed == count:
            break
        noun, shape, size, r = _distractor(rng, lookalike if need_lookalike else None)
        spot = _free_spot(rng, g, s, r)
        if spot is None:
            continue
        label = namer.name(noun)
        yaw = _u(rng, -180.0, 180.0)
        xyz = (spot[0], spot[1], size[2] / 2 + s.spawn_gap_m)
        g.objects.append(_spec(label, shape, size, xyz, s, (0.0, 0.0, yaw)))
        g.circles.append((spot[0], spot[1], r))
        placed, need_lookalike = placed + 1, False


def layout_problem(scene: Scene, settings: OccludedSettings | None = None) -> str:
    """Why a candidate breaks the generator's rules (object count, a look-alike); empty when it does not."""
    s = settings or OccludedSettings()
    if not s.min_objects <= len(scene.objects) <= s.max_objects:
        return f"{len(scene.objects)} objects (not {s.min_objects}-{s.max_objects})"
    noun = scene.target.rsplit(" ", 1)[-1]
    if not any(o.label != scene.target and o.label.rsplit(" ", 1)[-1] == noun for o in scene.objects):
        return "no look-alike of the target"
    return ""


_CORES = {"single": _core_single, "under": _core_under, "inside": _core_inside, "stacked": _core_stacked}
_SURROUNDS = {"behind": _surround_behind, "packed": _surround_packed}
_KIND_PARTS: dict[str, tuple[str, str | None]] = {
    "behind": ("single", "behind"),
    "under": ("under", None),
    "inside": ("inside", None),
    "packed": ("single", "packed"),
    "stacked": ("stacked", "behind"),
}
_MIXED_CORES = ("under", "inside", "stacked")


def draw_occluded_scene(
    kind: str, seed: int, attempt: int = 0, *, settings: OccludedSettings | None = None
) -> Scene:
    """One candidate scene of ``kind`` (deterministic in ``kind``, ``seed`` and ``attempt``).

    Raises:
        UserInputError: an unknown kind or a negative seed.

    """
    if kind not in OCCLUDED_KINDS:
        raise UserInputError(f"occluded scene kind '{kind}': expected one of {', '.join(OCCLUDED_KINDS)}")
    if seed < 0 or attempt < 0:
        raise UserInputError(f"occluded scene: seed {seed} and attempt {attempt} must be >= 0")
    s = settings or OccludedSettings()
    rng = np.random.default_rng([OCCLUDED_KINDS.index(kind), seed, attempt])
    namer = _Namer(rng)
    if kind == "mixed":
        core = _MIXED_CORES[int(rng.integers(len(_MIXED_CORES)))]
        surround: str | None = ("behind", "packed")[int(rng.integers(2))]
    else:
        core, surround = _KIND_PARTS[kind]
    g, _ = _CORES[core](rng, namer, s)
    g.circles.append((0.0, 0.0, g.radius))
    if surround is not None:
        _SURROUNDS[surround](rng, namer, g, s)
    target = g.objects[0]
    total = int(rng.integers(max(s.min_objects, len(g.objects) + 1), s.max_objects + 1))
    _add_distractors(rng, namer, g, s, total - len(g.objects), target.label.split(" ", 1)[1])
    dx, dy = _u(rng, -0.03, 0.03), _u(rng, -0.03, 0.03)
    objects = [
        o.model_copy(update={"position": [_r(o.position[0] + dx), _r(o.position[1] + dy), o.position[2]]})
        for o in g.objects
    ]
    return Scene(
        name=f"{OCCLUDED_PREFIX}-{kind}-{seed}",
        description=f"Generated hidden-target scene, kind '{kind}', seed {seed}",
        target=target.label,
        objects=objects,
    )


def parse_occluded_name(name: str) -> tuple[str, int] | None:
    """(kind, seed) of a name ``occluded:KIND:SEED``; None when ``name`` is no such name.

    Raises:
        UserInputError: the prefix matches but the kind or the seed is bad.

    """
    prefix, _, rest = name.partition(":")
    if prefix != OCCLUDED_PREFIX or not rest:
        return None
    kind, _, seed = rest.partition(":")
    if kind not in OCCLUDED_KINDS or not seed.isdigit():
        raise UserInputError(
            f"occluded scene '{name}': expected occluded:KIND:SEED with KIND one of "
            f"{', '.join(OCCLUDED_KINDS)} and SEED a non-negative integer"
        )
    return kind, int(seed)
