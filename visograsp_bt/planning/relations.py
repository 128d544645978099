"""Rule-based spatial relations between oriented boxes (paper §IV-C, "Rule-Based Spatial Reasoning").

Three relations are computed from the boxes of the object list O':

- **Proximity**: the boxes intersect after isotropic expansion by a margin (exact OBB–OBB
  separating-axis test on the expanded boxes).
- **Below**: ``O_i`` is below ``O_j`` when ``O_j`` starts above ``O_i`` (height gap, see
  :class:`RelationParams`) and their oriented xy footprints (convex polygons) overlap.
- **High / Low**: ``h(O_i, O_j) = max z(O_i) - max z(O_j)``; High if ``h > γ_HL``, Low if ``h < -γ_HL``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import OrientedBox

_AXIS_EPS = 1e-9
"""Cross-product axes shorter than this (parallel box edges) are skipped in the separating-axis test."""

_PAIR_CACHE_SIZE = 1 << 14
"""Box pairs whose Proximity / Below verdicts are remembered (a few KB each)."""
_RELATIONS_CACHE_SIZE = 8
"""Object lists whose whole relations are remembered (the leaves of one tick ask about the same O')."""


@dataclass(frozen=True)
class RelationParams:
    """Thresholds of the spatial relations.

    Attributes:
        proximity_margin_m: isotropic expansion of every box side for Proximity (m). The public code
            defaults to 0; a small positive margin makes objects that touch, or nearly touch, proximal
            despite the few-millimetre noise of PCA boxes.
        below_overlap_tolerance_m: γ_Below (m). The paper writes ``min z(O_j) - max z(O_i) > γ_Below``
            with γ_Below > 0, but an object *resting on* another has a gap of about 0, and PCA boxes of
            noisy, partially seen objects interpenetrate by centimetres, so a positive gap would never
            fire for the case the rule exists for. The public code actually tests
            ``max z(O_i) - min z(O_j) < 0.0491``, i.e. ``gap > -0.0491``. We follow the public code:
            the gap may be negative down to ``-below_overlap_tolerance_m``.
        below_min_footprint_overlap: the footprints must share at least this fraction of the smaller
            footprint's area (0 would accept touching footprints of side-by-side objects).
        high_low_threshold_m: γ_HL (m), public code value 0.05.
    """

    proximity_margin_m: float = 0.02
    below_overlap_tolerance_m: float = 0.049
    below_min_footprint_overlap: float = 0.1
    high_low_threshold_m: float = 0.05


def _box_axes_and_half(box: OrientedBox) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    R = np.asarray(box.R_world_box, dtype=float)
    return R.T, np.asarray(box.extent_m, dtype=float) / 2.0


def boxes_intersect(a: OrientedBox, b: OrientedBox, *, margin_m: float = 0.0) -> bool:
    """Exact intersection test of two oriented boxes, each grown by ``margin_m`` on every side.

    Separating-axis theorem over the 15 candidate axes (3 face normals of each box and the 9 edge
    cross products); touching boxes count as intersecting.

    Args:
        a: first box (world frame).
        b: second box (world frame).
        margin_m: isotropic expansion of every side of both boxes (m).

    Returns:
        True if the expanded boxes intersect.
    """
    axes_a, half_a = _box_axes_and_half(a)
    axes_b, half_b = _box_axes_and_half(b)
    half_a = half_a + margin_m
    half_b = half_b + margin_m
    cross = np.cross(axes_a[:, None, :], axes_b[None, :, :]).reshape(9, 3)
    keep = np.linalg.norm(cross, axis=1) > _AXIS_EPS
    axes = np.vstack([axes_a, axes_b, cross[keep]])
    d = np.asarray(b.center_world, dtype=float) - np.asarray(a.center_world, dtype=float)
    radius_a = np.abs(axes @ axes_a.T) @ half_a
    radius_b = np.abs(axes @ axes_b.T) @ half_b
    return bool(np.all(np.abs(axes @ d) <= radius_a + radius_b))


def _convex_hull_2d(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (N, 2) points."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts, dtype=float)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                )
                <= 0.0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def footprint(box: OrientedBox) -> NDArray[np.float64]:
    """The box's projection onto the world xy plane: a counter-clockwise convex polygon (K, 2)."""
    return _convex_hull_2d(box.corners()[:, :2])


def polygon_area(poly: NDArray[np.float64]) -> float:
    """Area of a simple polygon (K, 2) by the shoelace formula (m^2)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def convex_polygon_intersection(
    subject: NDArray[np.float64], clip: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Intersection of two counter-clockwise convex polygons (Sutherland–Hodgman clipping).

    Args:
        subject: (K, 2) convex polygon, counter-clockwise.
        clip: (L, 2) convex polygon, counter-clockwise.

    Returns:
        The intersection polygon (possibly empty, shape (0, 2)).
    """
    out = [tuple(p) for p in subject]
    n = len(clip)
    for i in range(n):
        if not out:
            break
        a, b = clip[i], clip[(i + 1) % n]
        edge = b - a

        def side(
            p: tuple[float, float], a: NDArray[np.float64] = a, edge: NDArray[np.float64] = edge
        ) -> float:
            return float(edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0]))

        inp, out = out, []
        for j, cur in enumerate(inp):
            prev = inp[j - 1]
            s_cur, s_prev = side(cur), side(prev)
            if s_cur >= 0.0:
                if s_prev < 0.0:
                    out.append(_segment_point(prev, cur, s_prev, s_cur))
                out.append(cur)
            elif s_prev >= 0.0:
                out.append(_segment_point(prev, cur, s_prev, s_cur))
    return np.array(out, dtype=float).reshape(-1, 2)


def _segment_point(
    p: tuple[float, float], q: tuple[float, float], s_p: float, s_q: float
) -> tuple[float, float]:
    t = s_p / (s_p - s_q)
    return (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))


def footprint_overlap_fraction(a: OrientedBox, b: OrientedBox) -> float:
    """Area of the footprints' intersection divided by the smaller footprint's area (0..1)."""
    fa, fb = footprint(a), footprint(b)
    smaller = min(polygon_area(fa), polygon_area(fb))
    if smaller <= 0.0:
        return 0.0
    return polygon_area(convex_polygon_intersection(fa, fb)) / smaller


def is_proximal(a: OrientedBox, b: OrientedBox, *, params: RelationParams = RelationParams()) -> bool:
    """Proximity: the boxes intersect after isotropic expansion by ``params.proximity_margin_m``."""
    return boxes_intersect(a, b, margin_m=params.proximity_margin_m)


def is_below(lower: OrientedBox, upper: OrientedBox, *, params: RelationParams = RelationParams()) -> bool:
    """Below: ``lower`` lies under ``upper`` (``upper`` rests on or hovers over ``lower``).

    ``min z(upper) - max z(lower) > -γ_Below`` (see :class:`RelationParams` for the sign), ``upper``
    starts above the middle of ``lower`` (so two side-by-side objects on the table, whose bottoms are
    level, are never Below each other however short they are), and the oriented xy footprints overlap
    by at least ``params.below_min_footprint_overlap`` of the smaller one.
    """
    gap_m = upper.min_z - lower.max_z
    if gap_m <= -params.below_overlap_tolerance_m:
        return False
    if upper.min_z <= 0.5 * (lower.min_z + lower.max_z):
        return False
    return footprint_overlap_fraction(lower, upper) >= params.below_min_footprint_overlap


def height_difference_m(a: OrientedBox, b: OrientedBox) -> float:
    """``h(O_a, O_b) = max z(O_a) - max z(O_b)`` (m)."""
    return a.max_z - b.max_z


@dataclass(frozen=True)
class SpatialRelations:
    """All pairwise relations of a set of boxes, indexed like the input.

    Attributes:
        ids: object ids, in the order of the matrices' rows and columns.
        proximity: (N, N) symmetric; ``proximity[i, j]`` if boxes i and j are proximal (diagonal False).
        below: (N, N); ``below[i, j]`` if object i is Below object j.
        height_diff_m: (N, N); ``h(O_i, O_j)``.
        high_low_threshold_m: γ_HL the High/Low predicates use.
    """

    ids: tuple[int, ...]
    proximity: NDArray[np.bool_]
    below: NDArray[np.bool_]
    height_diff_m: NDArray[np.float64]
    high_low_threshold_m: float

    def index(self, object_id: int) -> int:
        """Row of ``object_id`` in the matrices."""
        return self.ids.index(object_id)

    @property
    def high(self) -> NDArray[np.bool_]:
        """(N, N); ``high[i, j]`` if object i is High relative to object j."""
        return self.height_diff_m > self.high_low_threshold_m

    @property
    def low(self) -> NDArray[np.bool_]:
        """(N, N); ``low[i, j]`` if object i is Low relative to object j."""
        return self.height_diff_m < -self.high_low_threshold_m

    def objects_above(self, object_id: int) -> tuple[int, ...]:
        """Ids of the objects that ``object_id`` is Below."""
        i = self.index(object_id)
        return tuple(self.ids[j] for j in np.flatnonzero(self.below[i]))

    def high_relative_to(self, object_id: int) -> tuple[int, ...]:
        """Ids of the objects that are High relative to ``object_id``."""
        j = self.index(object_id)
        return tuple(self.ids[i] for i in np.flatnonzero(self.high[:, j]))

    def proximal_to(self, object_id: int) -> tuple[int, ...]:
        """Ids of the objects in Proximity to ``object_id``."""
        i = self.index(object_id)
        return tuple(self.ids[j] for j in np.flatnonzero(self.proximity[i]))


def _box_key(box: OrientedBox) -> bytes:
    """The box's exact content (centre, rotation, extent as float64 bytes): equal keys, equal boxes."""
    return np.concatenate(
        [
            np.asarray(box.center_world, dtype=float).ravel(),
            np.asarray(box.R_world_box, dtype=float).ravel(),
            np.asarray(box.extent_m, dtype=float).ravel(),
        ]
    ).tobytes()


def _box_of_key(key: bytes) -> OrientedBox:
    v = np.frombuffer(key, dtype=np.float64)
    return OrientedBox(v[0:3].copy(), v[3:12].reshape(3, 3).copy(), v[12:15].copy())


@lru_cache(maxsize=_PAIR_CACHE_SIZE)
def _z_range(key: bytes) -> tuple[float, float]:
    """(min z, max z) of the box with content ``key``."""
    z = _box_of_key(key).corners()[:, 2]
    return float(z.min()), float(z.max())


@lru_cache(maxsize=_PAIR_CACHE_SIZE)
def _proximal(key_a: bytes, key_b: bytes, params: RelationParams) -> bool:
    """:func:`is_proximal` of the boxes with contents ``key_a``, ``key_b``."""
    return is_proximal(_box_of_key(key_a), _box_of_key(key_b), params=params)


@lru_cache(maxsize=_PAIR_CACHE_SIZE)
def _below(key_lower: bytes, key_upper: bytes, params: RelationParams) -> bool:
    """:func:`is_below` of the boxes with contents ``key_lower``, ``key_upper``."""
    return is_below(_box_of_key(key_lower), _box_of_key(key_upper), params=params)


def compute_relations(
    ids: Sequence[int], boxes: Sequence[OrientedBox], *, params: RelationParams = RelationParams()
) -> SpatialRelations:
    """Pairwise Proximity, Below and height differences of ``boxes``.

    Heights are broadcast over all pairs at once; Proximity runs the separating-axis test once per
    unordered pair and Below only for pairs that pass its cheap height test. Every verdict is a pure
    function of the two boxes' exact contents, so it is remembered per pair of contents (and the whole
    result per object list): the leaves of one tick, and the next O' update where most boxes did not
    move, reuse them. The matrices are read-only because they may be shared.

    Args:
        ids: object id of each box (unique).
        boxes: the oriented boxes, world frame.
        params: relation thresholds.

    Returns:
        The relation matrices.
    """
    return _relations_of(tuple(int(i) for i in ids), tuple(_box_key(b) for b in boxes), params)


@lru_cache(maxsize=_RELATIONS_CACHE_SIZE)
def _relations_of(ids: tuple[int, ...], keys: tuple[bytes, ...], params: RelationParams) -> SpatialRelations:
    n = len(keys)
    z = np.array([_z_range(k) for k in keys], dtype=float).reshape(n, 2)
    bottom, top = z[:, 0], z[:, 1]
    proximity = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            proximity[i, j] = proximity[j, i] = _proximal(keys[i], keys[j], params)
    gap = bottom[None, :] - top[:, None]
    candidates = (gap > -params.below_overlap_tolerance_m) & ~np.eye(n, dtype=bool)
    below = np.zeros((n, n), dtype=bool)
    for i, j in zip(*np.nonzero(candidates), strict=True):
        below[i, j] = _below(keys[i], keys[j], params)
    height_diff_m = top[:, None] - top[None, :]
    for matrix in (proximity, below, height_diff_m):
        matrix.flags.writeable = False
    return SpatialRelations(
        ids=ids,
        proximity=proximity,
        below=below,
        height_diff_m=height_diff_m,
        high_low_threshold_m=params.high_low_threshold_m,
    )
