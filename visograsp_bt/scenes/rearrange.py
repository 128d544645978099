"""Re-arranging a scene between trials, as the paper's experimenter did: seeded, pure numpy.

The paper re-arranges the clutter by hand before every trial. :func:`rearrange_scene` does what a
person would: it turns the whole clutter about its centre by a small yaw and shifts it (a rigid
motion, so every relation holds: what hid the target still hides it, up to the view), then nudges
each *support group* a little on its own. A support group is an object standing on the table with
everything resting on it or inside it (a stack, a lid, a ball in a bowl), found from the file poses:
an object whose bottom is above the table and whose footprint overlaps a lower object's rests on it.
A group moves as one body, so stacks and containers stay intact; its nudge is scaled down so that no
two groups come closer than :attr:`RearrangeSettings.keep_gap_m` (or than they were, if closer).

A scene with a drop box (a random pile) is instead turned by a seeded multiple of 90 deg about the
box centre (the box is square, so every drop position stays inside it) and piles up anew.
The bundled scene files are never changed: the re-arranged scene exists only in the trial.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from visograsp_bt.scenes.schema import TABLE_SIZE_M, ObjectSpec, Scene


@dataclass(frozen=True)
class RearrangeSettings:
    """How far a re-arrangement moves things.

    Attributes:
        yaw_deg: the clutter turns by up to this about its centre (uniform, +-; deg).
        shift_m: the clutter shifts by up to this along x and along y (uniform, +-; m).
        jitter_m: each support group moves by up to this on its own (m).
        jitter_deg: each support group turns by up to this about its own centre (deg).
        keep_gap_m: nudges never bring two groups closer than this, or than they were (m).
        support_height_m: an object whose bottom is this far above the table rests on something (m).
        table_margin_m: every footprint stays this far inside the table's edge (m); the shift is halved
            until it does.

    """

    yaw_deg: float = 20.0
    shift_m: float = 0.03
    jitter_m: float = 0.01
    jitter_deg: float = 10.0
    keep_gap_m: float = 0.02
    support_height_m: float = 0.004
    table_margin_m: float = 0.03


def _corners_world(obj: ObjectSpec) -> NDArray[np.float64]:
    half = np.asarray(obj.size, dtype=float) / 2.0
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    R = Rotation.from_euler("xyz", obj.rpy_deg, degrees=True).as_matrix()
    return (signs * half) @ R.T + np.asarray(obj.position, dtype=float)


def _footprint(obj: ObjectSpec) -> NDArray[np.float64]:
    """The convex polygon (counter-clockwise xy vertices) of the object's bounding box seen from above."""
    xy = _corners_world(obj)[:, :2]
    return xy[ConvexHull(xy).vertices]


def _separated(p: NDArray[np.float64], q: NDArray[np.float64]) -> bool:
    """Whether two convex polygons have a separating axis (SAT over both polygons' edge normals)."""
    for poly in (p, q):
        edges = np.roll(poly, -1, axis=0) - poly
        for n in np.column_stack([-edges[:, 1], edges[:, 0]]):
            a, b = p @ n, q @ n
            if a.max() < b.min() or b.max() < a.min():
                return True
    return False


def _point_segment(points: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return float(np.min(np.linalg.norm(points - (a + t[:, None] * ab), axis=1)))


def polygon_distance(p: NDArray[np.float64], q: NDArray[np.float64]) -> float:
    """Distance between two convex polygons (0 when they overlap)."""
    if not _separated(p, q):
        return 0.0
    best = np.inf
    for src, dst in ((p, q), (q, p)):
        for i in range(len(dst)):
            best = min(best, _point_segment(src, dst[i], dst[(i + 1) % len(dst)]))
    return float(best)


def support_groups(scene: Scene, settings: RearrangeSettings | None = None) -> list[list[int]]:
    """Object indices grouped by support (see the module docstring), each group sorted, in file order."""
    s = settings or RearrangeSettings()
    bottoms = [float(_corners_world(o)[:, 2].min()) for o in scene.objects]
    prints = [_footprint(o) for o in scene.objects]
    parent = list(range(len(scene.objects)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, bottom in enumerate(bottoms):
        if bottom <= s.support_height_m:
            continue
        for j in range(len(scene.objects)):
            if j != i and bottoms[j] < bottom and not _separated(prints[i], prints[j]):
                parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(scene.objects)):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values())


def _turned(
    obj: ObjectSpec, yaw_rad: float, centre: NDArray[np.float64], shift: NDArray[np.float64]
) -> ObjectSpec:
    """The object turned by ``yaw_rad`` about the vertical through ``centre``, then shifted by ``shift``."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    Rz = np.array([[c, -s], [s, c]])
    xy = Rz @ (np.asarray(obj.position[:2]) - centre) + centre + shift
    R = Rotation.from_euler("z", yaw_rad) * Rotation.from_euler("xyz", obj.rpy_deg, degrees=True)
    rpy = R.as_euler("xyz", degrees=True)
    return obj.model_copy(
        update={
            "position": [round(float(xy[0]), 4), round(float(xy[1]), 4), obj.position[2]],
            "rpy_deg": [round(float(a), 2) for a in rpy],
        }
    )


def _on_table(objects: list[ObjectSpec], margin: float) -> bool:
    half = np.array(TABLE_SIZE_M) / 2.0 - margin
    return all(np.all(np.abs(_footprint(o)) <= half) for o in objects)


def rearrange_scene(
    scene: Scene, seed: int, settings: RearrangeSettings | None = None, *, attempt: int = 0
) -> Scene:
    """The scene re-arranged for one trial (deterministic in ``seed`` and ``attempt``; module docstring).

    ``attempt`` > 0 gives other arrangements for the same seed (the experimenter tries again when an
    arrangement exposes the target, :func:`drivers.pybullet.occluded_check.hidden_rearrangement`).
    """
    s = settings or RearrangeSettings()
    rng = np.random.default_rng([seed, 14] if attempt == 0 else [seed, 14, attempt])
    if scene.drop_box_m is not None:
        quarter = float(np.pi / 2.0 * int(rng.integers(1, 4)))
        objects = [_turned(o, quarter, np.zeros(2), np.zeros(2)) for o in scene.objects]
        return scene.model_copy(update={"objects": objects})
    centre = np.mean([o.position[:2] for o in scene.objects], axis=0)
    yaw = float(np.radians(rng.uniform(-s.yaw_deg, s.yaw_deg)))
    shift = rng.uniform(-s.shift_m, s.shift_m, size=2)
    objects = list(scene.objects)
    for _ in range(4):
        moved = [_turned(o, yaw, centre, shift) for o in objects]
        if _on_table(moved, s.table_margin_m):
            break
        shift = shift / 2.0
    else:
        moved = [_turned(o, yaw, centre, np.zeros(2)) for o in objects]
    groups = support_groups(scene, s)
    prints = [[_footprint(moved[i]) for i in g] for g in groups]
    nudged = list(moved)
    for gi, group in enumerate(groups):
        t = rng.uniform(-1.0, 1.0, size=2)
        t = s.jitter_m * rng.uniform() * t / max(float(np.linalg.norm(t)), 1e-12)
        phi = float(np.radians(rng.uniform(-s.jitter_deg, s.jitter_deg)))
        gap = min(
            (
                polygon_distance(p, q)
                for hj, other in enumerate(prints)
                if hj != gi
                for p in prints[gi]
                for q in other
            ),
            default=np.inf,
        )
        slack = max(0.0, (min(gap, 1.0) - s.keep_gap_m) / 2.0)
        base = np.asarray(moved[group[0]].position[:2])
        reach = max(float(np.max(np.linalg.norm(p - base, axis=1))) for p in prints[gi])
        travel = float(np.linalg.norm(t)) + abs(phi) * reach
        scale = min(1.0, slack / travel) if travel > 0 else 0.0
        for i in group:
            nudged[i] = _turned(moved[i], phi * scale, base, t * scale)
    if not _on_table(nudged, s.table_margin_m):
        nudged = moved
    return scene.model_copy(update={"objects": nudged})
