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


def xy_overlap(a: OrientedBox, b: OrientedBox) -> bool:
    """Whether the xy footprints (axis-aligned bounds of the corners) of two boxes overlap."""
    ca, cb = a.corners()[:, :2], b.corners()[:, :2]
    return bool(np.all(ca.min(axis=0) <= cb.max(axis=0)) and np.all(cb.min(axis=0) <= ca.max(axis=0)))


def support_height(
    oid: int, boxes: Mapping[int, OrientedBox], labels: Mapping[int, str], params: SupportParams
) -> float | None:
    """Height of the surface object ``oid`` rests on, or None if none lies at or below it."""
    if params.table_z_m is None:
        return None
    box = boxes[oid]
    surfaces = [params.table_z_m]
    for other_id, other in boxes.items():
        if other_id == oid or not xy_overlap(box, other):
            continue
        surfaces.append(other.max_z)
        fits = max(box.extent_m[:2]) <= min(other.extent_m[:2]) - params.container_wall_m
        if is_container_label(labels[other_id]) and fits:
            surfaces.append(other.min_z)
    below = [z for z in surfaces if z <= box.min_z + params.tolerance_m]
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
    for oid, box in boxes.items():
        support = (
            support_height(oid, boxes, labels, params) if abs(box.R_world_box[2, 2]) >= UPRIGHT_COS else None
        )
        gap = box.min_z - support if support is not None else 0.0
        if 0.0 < gap <= params.max_gap_m:
            center = box.center_world - np.array([0.0, 0.0, gap / 2.0])
            extent = box.extent_m + np.array([0.0, 0.0, gap])
            out[oid] = OrientedBox(center, box.R_world_box, extent)
        else:
            out[oid] = box
    return out
