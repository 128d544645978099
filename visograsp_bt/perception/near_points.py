"""Which new points lie near an object's accumulated points: the near-point test of O' association.

:class:`NearPointIndex` answers "what fraction of these points has an accumulated point within
``radius_m``" exactly, and faster than a KD-tree query of every point:

* a point outside the accumulated points' bounding box grown by ``radius_m`` has no near point;
* a point in a voxel that holds an accumulated point is near, because two points in one voxel are less
  than ``voxel_m * sqrt(3)`` apart; so is a point whose voxel shares a face with an occupied voxel
  (less than ``voxel_m * sqrt(6)`` apart). Each shortcut is used only when its bound is below
  ``radius_m``;
* only the remaining points are queried in a KD-tree of the accumulated points (built on first need).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from visograsp_bt.perception.columns import column_max, column_min, rows_within

KD_LEAF_SIZE = 32
"""Points per KD-tree leaf; with the sliding-midpoint split it builds and queries fastest here."""

SAME_VOXEL_SPAN = np.sqrt(3.0)
"""Largest distance between two points of one voxel, in voxel edges."""

FACE_NEIGHBOUR_SPAN = np.sqrt(6.0)
"""Largest distance between two points of face-adjacent voxels, in voxel edges."""


class NearPointIndex:
    """Occupied voxels and (lazily) a KD-tree of one point set, for :meth:`near_fraction` queries."""

    def __init__(self, points: NDArray[np.float64], *, radius_m: float, voxel_m: float) -> None:
        """Index ``points`` (N, 3) for neighbour tests within ``radius_m``.

        Args:
            points: the accumulated points (world frame, m).
            radius_m: neighbour radius of :meth:`near_fraction` (m).
            voxel_m: voxel edge of the occupancy shortcuts (m); they are off where the voxel bounds are
                not shorter than ``radius_m``.

        """
        self.radius_m = radius_m
        self.voxel_m = voxel_m
        self._points = points
        self._tree: cKDTree | None = None
        self._use_voxels = len(points) > 0 and voxel_m > 0.0 and voxel_m * SAME_VOXEL_SPAN < radius_m
        self._use_faces = self._use_voxels and voxel_m * FACE_NEIGHBOUR_SPAN < radius_m
        if len(points) == 0:
            return
        self._lo = column_min(points) - radius_m
        self._hi = column_max(points) + radius_m
        if self._use_voxels:
            self._origin = np.floor(self._lo / voxel_m).astype(np.int64)
            self._dims = np.floor(self._hi / voxel_m).astype(np.int64) - self._origin + 1
            self._strides = np.array([self._dims[1] * self._dims[2], self._dims[2], 1], dtype=np.int64)
            self._occupied = np.sort(self._cells(points) @ self._strides)

    def _cells(self, points: NDArray[np.float64]) -> NDArray[np.int64]:
        """(N, 3) voxel indices of points inside the grown bounding box, from its lower corner."""
        return np.floor(points / self.voxel_m).astype(np.int64) - self._origin

    def _is_occupied(self, keys: NDArray[np.int64]) -> NDArray[np.bool_]:
        slot = np.minimum(np.searchsorted(self._occupied, keys), len(self._occupied) - 1)
        return self._occupied[slot] == keys

    def _voxel_near(self, candidates: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Candidates surely near by the voxel shortcuts (same voxel or, if enabled, a face neighbour)."""
        cells = self._cells(candidates)
        keys = cells @ self._strides
        near = self._is_occupied(keys)
        if self._use_faces:
            for axis in range(3):
                for step in (-1, 1):
                    inside = ~near & (cells[:, axis] + step >= 0) & (cells[:, axis] + step < self._dims[axis])
                    near[inside] = self._is_occupied(keys[inside] + step * self._strides[axis])
        return near

    def near_fraction(self, new: NDArray[np.float64]) -> float:
        """Fraction of ``new`` points (N, 3) within ``radius_m`` of an indexed point (0 if none or empty)."""
        if len(new) == 0 or len(self._points) == 0:
            return 0.0
        candidates = new[rows_within(new, self._lo, self._hi)]
        n_near = 0
        if self._use_voxels and len(candidates):
            sure = self._voxel_near(candidates)
            n_near = int(np.count_nonzero(sure))
            candidates = candidates[~sure]
        if len(candidates):
            if self._tree is None:
                self._tree = cKDTree(
                    self._points, leafsize=KD_LEAF_SIZE, balanced_tree=False, compact_nodes=False
                )
            dist, _ = self._tree.query(candidates, k=1, distance_upper_bound=self.radius_m)
            n_near += int(np.count_nonzero(np.isfinite(dist)))
        return n_near / len(new)
