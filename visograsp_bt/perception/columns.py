"""Column-wise reductions of narrow (N, k) arrays such as point clouds.

numpy reduces an (N, 3) array along axis 0 (or tests rows with ``np.all(..., axis=1)``) about ten
times slower than it runs three one-dimensional reductions over the columns (numpy 2.4, N of a few
thousand). The hot paths of AMOV3D (voxel keys, box spans, reach tests) use these helpers instead;
the results are identical.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def column_min(a: NDArray) -> NDArray:
    """Minimum of each column of a non-empty (N, k) array, shape (k,), same dtype."""
    return np.array([a[:, k].min() for k in range(a.shape[1])], dtype=a.dtype)


def column_max(a: NDArray) -> NDArray:
    """Maximum of each column of a non-empty (N, k) array, shape (k,), same dtype."""
    return np.array([a[:, k].max() for k in range(a.shape[1])], dtype=a.dtype)


def rows_within(
    points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """(N,) which rows of ``points`` (N, k) lie in the closed box ``lo <= p <= hi`` (per column)."""
    inside = np.ones(len(points), dtype=bool)
    for k in range(points.shape[1]):
        column = points[:, k]
        inside &= (column >= lo[k]) & (column <= hi[k])
    return inside
