"""Support completion: extend upright boxes down to the surface an object rests on (a gravity prior).

The lower part of an object is often hidden (the bottom of a sphere, the base behind a neighbour), so
a box fitted to the visible points floats. Each upright box is extended down to its support when the
gap is at most ``max_gap_m``. Candidate surfaces: the table top ``table_z_m``, the top of another box
whose xy footprint overlaps it, and the floor (min z) of a container whose opening the object fits
through (largest footprint side <= the container's smaller side - ``container_wall_m``). The highest
candidate at or below the object's lowest point (plus ``tolerance_m``) wins. Tilted (PCA) boxes are
left as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from visograsp_bt.core.types import OrientedBox
from visograsp_bt.perception.labels import is_container_label

UPRIGHT_COS = 0.999
"""A box whose third axis has at least this cosine with world z is upright."""


@dataclass(frozen=True)
class SupportParams:
    """Support completion settings.

    Attributes:
        table_z_m: height of the table top in the world frame (m); None disables completion.
        max_gap_m: largest gap between an object's lowest point and its support that is filled (m).
        tolerance_m: a surface up to this much above the lowest point still supports it (m).
        container_wall_m: an object fits into a container if it is this much narrower than its opening (m).

    """

    table_z_m: float | None = 0.0
    max_gap_m: float = 0.15
    tolerance_m: float = 0.01
    container_wall_m: float = 0.01


@dataclass(frozen=True)
class _Bounds:
    """Axis-aligned bounds of a box's corners: xy footprint and z range (world frame, m)."""

    lo_xy: np.ndarray
    hi_xy: np.ndarray
    min_z: float
    max_z: float

    @staticmethod
    def of(box: OrientedBox) -> _Bounds:
        """Bounds of the box's 8 corners."""
        corners = box.corners()
        return _Bounds(
            corners[:, :2].min(axis=0),
            corners[:, :2].max(axis=0),
            float(corners[:, 2].min()),
            float(corners[:, 2].max()),
        )

    def overlaps_xy(self, other: _Bounds) -> bool:
        """Whether the two xy footprints overlap (touching counts)."""
        return bool(np.all(self.lo_xy <= other.hi_xy) and np.all(other.lo_xy <= self.hi_xy))


def support_height(
    oid: int, boxes: Mapping[int, OrientedBox], labels: Mapping[int, str], params: SupportParams
) -> float | None:
    """Height of the surface object ``oid`` rests on, or None if none lies at or below it."""
    return _support_height(oid, boxes, {i: _Bounds.of(b) for i, b in boxes.items()}, labels, params)


def _support_height(
    oid: int,
    boxes: Mapping[int, OrientedBox],
    bounds: Mapping[int, _Bounds],
    labels: Mapping[int, str],
    params: SupportParams,
) -> float | None:
    """:func:`support_height` with the corner bounds of every box computed once."""
    if params.table_z_m is None:
        return None
    box, own = boxes[oid], bounds[oid]
    surfaces = [params.table_z_m]
    for other_id, other in boxes.items():
        if other_id == oid or not own.overlaps_xy(bounds[other_id]):
            continue
        surfaces.append(bounds[other_id].max_z)
        fits = max(box.extent_m[:2]) <= min(other.extent_m[:2]) - params.container_wall_m
        if is_container_label(labels[other_id]) and fits:
            surfaces.append(bounds[other_id].min_z)
    below = [z for z in surfaces if z <= own.min_z + params.tolerance_m]
    return max(below) if below else None


def complete_to_support(
    boxes: Mapping[int, OrientedBox], labels: Mapping[int, str], params: SupportParams
) -> dict[int, OrientedBox]:
    """Every box, upright ones extended down to their support (see module docstring).

    Args:
        boxes: object id -> box fitted to the object's points (world frame).
        labels: object id -> label (to recognise containers).
        params: settings.

    Returns:
        Object id -> completed box (the input box where nothing applies).

    """
    out = {}
    bounds = {oid: _Bounds.of(box) for oid, box in boxes.items()}
    for oid, box in boxes.items():
        upright = abs(box.R_world_box[2, 2]) >= UPRIGHT_COS
        support = _support_height(oid, boxes, bounds, labels, params) if upright else None
        gap = bounds[oid].min_z - support if support is not None else 0.0
        if 0.0 < gap <= params.max_gap_m:
            center = box.center_world - np.array([0.0, 0.0, gap / 2.0])
            extent = box.extent_m + np.array([0.0, 0.0, gap])
            out[oid] = OrientedBox(center, box.R_world_box, extent)
        else:
            out[oid] = box
    return out
