"""Overlap measures between boxes (oriented 3D, and 2D image boxes): for merging and for scoring.

The 3D IoU is computed by deterministic sampling: a regular grid of cell centres fills each box, and the
fraction of one box's cells that falls inside the other estimates the intersection volume. Both
directions are averaged, which makes the measure symmetric. With the default 16^3 grid the error is
below about 0.01 IoU for boxes of comparable size (tested against analytic axis-aligned overlaps).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import OrientedBox

IOU_GRID_CELLS = 16
"""Grid cells per box axis for the sampled intersection volume (16^3 = 4096 samples per box)."""


def vector_norm(v: NDArray[np.float64]) -> float:
    """Euclidean norm of a 1-D vector: ``np.linalg.norm``'s value without its per-call overhead."""
    return math.sqrt(float(v.dot(v)))


@cache
def _unit_grid(cells: int) -> NDArray[np.float64]:
    """Cell centres of the ``cells``^3 grid over the unit cube centred at 0, shape (cells^3, 3), read-only."""
    ticks = (np.arange(cells) + 0.5) / cells - 0.5
    gx, gy, gz = np.meshgrid(ticks, ticks, ticks, indexing="ij")
    grid = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    grid.flags.writeable = False
    return grid


def box_grid_points(box: OrientedBox, cells: int = IOU_GRID_CELLS) -> NDArray[np.float64]:
    """Centres of a regular ``cells``^3 grid filling ``box`` (world frame), shape (cells^3, 3)."""
    return box.center_world + (_unit_grid(cells) * box.extent_m) @ box.R_world_box.T


def _fraction_inside(box: OrientedBox, points: NDArray[np.float64]) -> float:
    """Fraction of ``points`` (N >= 1, world frame) inside ``box`` (as :meth:`OrientedBox.contains`)."""
    local = np.abs((points - box.center_world) @ box.R_world_box)
    half = box.extent_m / 2.0
    inside = (local[:, 0] <= half[0]) & (local[:, 1] <= half[1]) & (local[:, 2] <= half[2])
    return np.count_nonzero(inside) / len(points)


def separated(a: OrientedBox, b: OrientedBox) -> bool:
    """Whether a plane separates the two boxes (separating-axis test over the 15 candidate axes).

    Separated boxes share no grid cell centre (those lie strictly inside their box), so their sampled
    intersection is 0; :func:`intersection_volume_m3` skips the sampling for them.
    """
    Ra, Rb = a.R_world_box, b.R_world_box
    u, v = Ra.T[:, None, :], Rb.T[None, :, :]
    # The 9 edge cross products, written out: np.cross's values (same products and differences) without
    # its per-call overhead, which dominated this test.
    crosses = np.stack(
        [
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ],
        axis=-1,
    ).reshape(9, 3)
    axes = np.vstack([Ra.T, Rb.T, crosses])
    reach_a = np.abs(axes @ Ra) @ (0.5 * a.extent_m)
    reach_b = np.abs(axes @ Rb) @ (0.5 * b.extent_m)
    gap = np.abs(axes @ (b.center_world - a.center_world))
    return bool(np.any(gap > reach_a + reach_b))


def intersection_volume_m3(
    a: OrientedBox, b: OrientedBox, cells: int = IOU_GRID_CELLS, *, grids: BoxGrids | None = None
) -> float:
    """Estimated volume of ``a ∩ b`` (m^3): the mean of the two one-sided grid estimates.

    ``grids`` reuses the grid points of boxes compared many times (same values).
    """
    if vector_norm(a.center_world - b.center_world) > 0.5 * (
        vector_norm(a.extent_m) + vector_norm(b.extent_m)
    ) or separated(a, b):
        return 0.0
    grids = grids or BoxGrids(cells)
    in_b = _fraction_inside(b, grids.of(a)) * a.volume_m3
    in_a = _fraction_inside(a, grids.of(b)) * b.volume_m3
    return 0.5 * (in_a + in_b)


class BoxGrids:
    """The :func:`box_grid_points` of boxes that are compared many times (one O' update), each computed once.

    Boxes are told apart by identity; the cache keeps a reference to each, so an id is not reused while
    the cache lives. Create one per batch of comparisons.
    """

    def __init__(self, cells: int = IOU_GRID_CELLS) -> None:
        self.cells = cells
        self._grids: dict[int, tuple[OrientedBox, NDArray[np.float64]]] = {}

    def of(self, box: OrientedBox) -> NDArray[np.float64]:
        """The box's grid points (computed on first use)."""
        hit = self._grids.get(id(box))
        if hit is None:
            hit = self._grids[id(box)] = (box, box_grid_points(box, self.cells))
        return hit[1]


def box_iou(a: OrientedBox, b: OrientedBox, cells: int = IOU_GRID_CELLS) -> float:
    """3D intersection over union of two oriented boxes in [0, 1]."""
    inter = intersection_volume_m3(a, b, cells)
    union = a.volume_m3 + b.volume_m3 - inter
    return float(inter / union) if union > 0.0 else 0.0


def overlap_of_smaller(
    a: OrientedBox, b: OrientedBox, cells: int = IOU_GRID_CELLS, *, grids: BoxGrids | None = None
) -> float:
    """Intersection volume divided by the smaller box's volume, in [0, 1] (1 when one box holds the other)."""
    smaller = min(a.volume_m3, b.volume_m3)
    inter = intersection_volume_m3(a, b, cells, grids=grids) if smaller > 0.0 else 0.0
    return float(min(1.0, inter / smaller)) if smaller > 0.0 else 0.0


def box_iou_2d(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """IoU of two image boxes ``(x0, y0, x1, y1)`` in pixels."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
