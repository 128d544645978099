"""Which new points lie near an object's accumulated points: the near-point test of O' association.

:class:`NearPointIndex` answers "what fraction of these points has an accumulated point within
``radius_m``" exactly, and faster than a KD-tree query of every point:

* a point outside the accumulated points' bounding box grown by ``radius_m`` has no near point;
* a point in a voxel that holds an accumulated point is near, because two points in one voxel are less
  than ``voxel_m * sqrt(3)`` apart (used only when that is below ``radius_m``);
* only the remaining points are queried in the KD-tree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from visograsp_bt.perception.columns import rows_within

KD_LEAF_SIZE = 32
"""Points per KD-tree leaf; with the sliding-midpoint split it builds and queries fastest here."""


class NearPointIndex:
    """KD-tree and occupied voxels of one point set, for :meth:`near_fraction` queries."""

    def __init__(self, points: NDArray[np.float64], *, radius_m: float, voxel_m: float) -> None:
        """Index ``points`` (N, 3) for neighbour tests within ``radius_m``.

        Args:
            points: the accumulated points (world frame, m).
            radius_m: neighbour radius of :meth:`near_fraction` (m).
            voxel_m: voxel edge of the occupancy shortcut (m); the shortcut is off when a voxel diagonal
                is not shorter than ``radius_m``.

        """
        self.radius_m = radius_m
        self.voxel_m = voxel_m
        self.tree = cKDTree(points, leafsize=KD_LEAF_SIZE, balanced_tree=False, compact_nodes=False)
        self._lo = self.tree.mins - radius_m
        self._hi = self.tree.maxes + radius_m
        self._use_voxels = len(points) > 0 and voxel_m > 0.0 and voxel_m * np.sqrt(3.0) < radius_m
        if self._use_voxels:
            self._origin = np.floor(self._lo / voxel_m).astype(np.int64)
            self._dims = np.floor(self._hi / voxel_m).astype(np.int64) - self._origin + 1
            self._occupied = np.sort(self._keys(points))

    def _keys(self, points: NDArray[np.float64]) -> NDArray[np.int64]:
        """Voxel key of points inside the grown bounding box (row-major over the box's voxel grid)."""
        cells = np.floor(points / self.voxel_m).astype(np.int64) - self._origin
        return (cells[:, 0] * self._dims[1] + cells[:, 1]) * self._dims[2] + cells[:, 2]

    def near_fraction(self, new: NDArray[np.float64]) -> float:
        """Fraction of ``new`` points (N, 3) within ``radius_m`` of an indexed point (0 if none or empty)."""
        if len(new) == 0 or self.tree.n == 0:
            return 0.0
        candidates = new[rows_within(new, self._lo, self._hi)]
        n_near = 0
        if self._use_voxels and len(candidates):
            keys = self._keys(candidates)
            slot = np.minimum(np.searchsorted(self._occupied, keys), len(self._occupied) - 1)
            same_voxel = self._occupied[slot] == keys
            n_near = int(np.count_nonzero(same_voxel))
            candidates = candidates[~same_voxel]
        if len(candidates):
            dist, _ = self.tree.query(candidates, k=1, distance_upper_bound=self.radius_m)
            n_near += int(np.count_nonzero(np.isfinite(dist)))
        return n_near / len(new)
