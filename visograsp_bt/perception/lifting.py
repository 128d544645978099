"""Lift 2D instance masks to 3D world points and fit oriented boxes (paper §IV-B1, Eq. 2).

Pipeline per mask: erode the mask (mask edges mix object and background depth); optionally drop
"veil" pixels (flying pixels at depth discontinuities, :func:`veil_pixels`, in the spirit of PCL's
shadow-point filter); drop depth outliers along the viewing ray with a robust z-score on the depth
(median / MAD); back-project with :func:`visograsp_bt.core.types.backproject_pixels` (Eq. 2);
voxel-downsample; keep the largest 3D connected components. Then fit a box.

Two box fits are offered (``LiftingParams.box_fit``):

* ``"pca"`` – the paper's oriented box: principal axes of the 3D points.
* ``"upright"`` – gravity-aligned: tabletop objects rest upright, so the box axes are world z plus the
  minimum-area rectangle of the points' xy footprint (rotating calipers over the convex hull); z spans
  the points' min/max. Partial views of a box (an L-shaped footprint) still give the right yaw, which
  3D PCA does not. This is the default because it scored the higher IoU against the referee's boxes
  (``visograsp perceive``, figures in docs/amov3d.md).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, OrientedBox, backproject_pixels
from visograsp_bt.perception.columns import column_max, column_min, rows_within

BoxFit = Literal["pca", "upright"]

INVALID_DEPTH_AS_M = 1e3
"""Invalid depth is treated as this far away by the veil filter (m)."""

MAD_TO_SIGMA = 1.4826
"""Scale from the median absolute deviation to the standard deviation of a normal distribution."""

WINDOW_MARGIN_PX = 2
"""Margin of the image window that :func:`lift_mask` works on, around the mask's bounding box (px)."""

HULL_INSIDE_MARGIN_M = 1e-9
"""A footprint point must lie this far inside the octagon of extreme points to skip the hull (m)."""

MAX_GRID_CELLS = 2_000_000
"""Largest dense occupancy grid (cells) that :func:`euclidean_clusters` labels; beyond it, pair tests only."""

GRID_CELL_SHRINK = 1e-9
"""Relative shrink of the clustering grid cell, so rounding never puts surely linked points too far apart."""


@dataclass(frozen=True)
class LiftingParams:
    """Tuning of mask lifting and box fitting.

    Attributes:
        erode_px: mask erosion before lifting (px); 1 removes the mixed-depth edge ring.
        min_mask_px_for_erosion: masks smaller than this are not eroded (erosion would empty them).
        veil_jump_m: flying-pixel threshold of :func:`veil_pixels` (m); 0 = off (default). About 0.01
            helps against flying pixels of real sensors (perceive with edge artefacts: mean IoU +0.02 to
            +0.05) but also erases the 1-2 px slivers through which a heavily occluded object shows
            (paper-2's jello box, 8 views: centre error 0.05 cm -> 2.4 cm), so it is off by default.
        depth_z_max: points whose depth deviates from the mask's median depth by more than this many
            robust standard deviations (MAD) are dropped (flying pixels behind/before the object).
        depth_min_sigma_m: floor of that robust standard deviation (m), so flat faces keep their points.
        voxel_size_m: voxel edge of the downsampled object cloud (m).
        cluster_radius_m: neighbour radius of the 3D connectivity check (m); 0 disables it.
        min_cluster_fraction: clusters smaller than this fraction of the largest are dropped.
        min_points: fewer points than this (after filtering) and the object is skipped.
        min_extent_m: box sides are at least this long (m), so a single visible face has a volume.
        extent_percentile: the box spans the points from this percentile to 100 minus it along each axis
            (0 = min/max); a small trim ignores the noise tails of depth images.
        box_fit: "upright" (gravity-aligned, default) or "pca" (full 3D PCA).

    """

    erode_px: int = 1
    min_mask_px_for_erosion: int = 60
    veil_jump_m: float = 0.0
    depth_z_max: float = 3.5
    depth_min_sigma_m: float = 0.01
    voxel_size_m: float = 0.003
    cluster_radius_m: float = 0.012
    min_cluster_fraction: float = 0.2
    min_points: int = 15
    min_extent_m: float = 0.005
    extent_percentile: float = 0.0
    box_fit: BoxFit = "upright"


def erode_mask(mask: NDArray[np.bool_], *, params: LiftingParams) -> NDArray[np.bool_]:
    """Erode ``mask`` by ``params.erode_px`` unless that would make it too small to lift."""
    if params.erode_px <= 0 or int(mask.sum()) < params.min_mask_px_for_erosion:
        return mask
    eroded = ndimage.binary_erosion(mask, iterations=params.erode_px)
    return eroded if int(eroded.sum()) >= params.min_points else mask


def depth_inliers(depth_m: NDArray[np.float64], *, params: LiftingParams) -> NDArray[np.bool_]:
    """Robust depth filter along the ray: |d - median| <= z_max * max(MAD sigma, floor)."""
    if depth_m.size == 0:
        return np.zeros(0, dtype=bool)
    med = float(np.median(depth_m))
    sigma = max(MAD_TO_SIGMA * float(np.median(np.abs(depth_m - med))), params.depth_min_sigma_m)
    return np.abs(depth_m - med) <= params.depth_z_max * sigma


def voxel_keys(points: NDArray[np.float64], cell_m: float) -> NDArray[np.int64]:
    """(N,) integer key of each point's grid cell; keys sort like the (x, y, z) cell indices (lexicographic).

    The cell indices are shifted to start at 0 and packed into one integer (row-major over the occupied
    bounding grid), so sorting or hashing works on one int64 instead of rows of three.
    """
    cells = np.floor(points / cell_m).astype(np.int64)
    cells -= column_min(cells)
    span = column_max(cells) + 1
    return (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]


def voxel_downsample(points: NDArray[np.float64], voxel_size_m: float) -> NDArray[np.float64]:
    """One point per occupied voxel: the centroid of the points inside it (order: by voxel key)."""
    if len(points) == 0 or voxel_size_m <= 0.0:
        return points
    keys = voxel_keys(points, voxel_size_m)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    first = np.empty(len(keys), dtype=bool)
    first[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=first[1:])
    voxel_of_sorted = np.cumsum(first) - 1
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = voxel_of_sorted
    counts = np.bincount(voxel_of_sorted)
    sums = np.column_stack(
        [np.bincount(inverse, weights=points[:, k], minlength=len(counts)) for k in range(3)]
    )
    return sums / counts[:, None]


def _grid_components(points: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
    """A partition of the points finer than (or equal to) the components of the radius graph.

    Points are binned into cubic cells of edge ``radius_m / (2 sqrt 3)``; two points in the same or in
    26-adjacent cells are closer than ``radius_m``, so 26-connected groups of occupied cells (labelled on a
    dense occupancy grid) lie inside one component. Where that grid would exceed ``MAX_GRID_CELLS``, every
    point is its own part.
    """
    cell = radius_m / (2.0 * np.sqrt(3.0)) * (1.0 - GRID_CELL_SHRINK)
    cells = np.floor(points / cell).astype(np.int64)
    cells -= column_min(cells)
    dims = column_max(cells) + 1
    if int(np.prod(dims)) > MAX_GRID_CELLS:
        return np.arange(len(points), dtype=np.int64)
    grid = np.zeros(tuple(dims), dtype=bool)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    return labels[cells[:, 0], cells[:, 1], cells[:, 2]].astype(np.int64) - 1


def euclidean_clusters(points: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
    """Euclidean clustering: connected components of the graph linking points closer than ``radius_m``.

    Exact, but cheaper than testing every pair: :func:`_grid_components` groups points that are surely
    linked; then only the points outside the largest group are tested: each against its nearest point
    of the largest group (within reach of their bounding box), and against each other; groups with a
    pair closer than ``radius_m`` are joined.

    Kept for the object clouds of lifting rather than open3d's ``cluster_dbscan``: on those small sets
    ``python -m benchmarks.geometric`` measured 1.1 ms CPU median against 5.9 ms (same partition for all
    83 objects); on a whole frame open3d wins, so the geometric backend uses it
    (:func:`~visograsp_bt.perception.geometric.dbscan_clusters`).

    Returns:
        (N,) cluster label per point, 0 .. n_clusters - 1.

    """
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    parts = _grid_components(points, radius_m)
    n_parts = int(parts.max()) + 1
    if n_parts == 1:
        return parts
    largest = int(np.argmax(np.bincount(parts)))
    others = np.flatnonzero(parts != largest)
    lo, hi = column_min(points[others]) - radius_m, column_max(points[others]) + radius_m
    big = np.flatnonzero((parts == largest) & rows_within(points, lo, hi))
    a, b = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(big):
        dist, _ = cKDTree(points[big]).query(points[others], k=1, distance_upper_bound=radius_m)
        a = parts[others[np.isfinite(dist)]]
        b = np.full(len(a), largest)
    if n_parts > 2:
        pairs = cKDTree(points[others]).query_pairs(radius_m, output_type="ndarray")
        a, b = (
            np.concatenate([a, parts[others[pairs[:, 0]]]]),
            np.concatenate([b, parts[others[pairs[:, 1]]]]),
        )
    cross = a != b
    links = np.unique(np.minimum(a[cross], b[cross]) * n_parts + np.maximum(a[cross], b[cross]))
    root = _union(n_parts, zip((links // n_parts).tolist(), (links % n_parts).tolist(), strict=True))
    return np.unique(root, return_inverse=True)[1].astype(np.int64)[parts]


def _union(n: int, links: Iterable[tuple[int, int]]) -> NDArray[np.int64]:
    """Union-find over ``n`` nodes: the root of each node after joining every linked pair (a few parts)."""
    root = list(range(n))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for i, j in links:
        ri, rj = find(i), find(j)
        if ri != rj:
            root[max(ri, rj)] = min(ri, rj)
    return np.array([find(i) for i in range(n)], dtype=np.int64)


def largest_clusters(points: NDArray[np.float64], *, params: LiftingParams) -> NDArray[np.float64]:
    """Keep the connected components (radius graph) that are not much smaller than the largest one."""
    if params.cluster_radius_m <= 0.0 or len(points) < params.min_points:
        return points
    labels = euclidean_clusters(points, params.cluster_radius_m)
    sizes = np.bincount(labels)
    keep = sizes >= params.min_cluster_fraction * sizes.max()
    return points[keep[labels]]


def veil_pixels(depth_m: NDArray[np.float64], mask: NDArray[np.bool_], jump_m: float) -> NDArray[np.bool_]:
    """Flying pixels of ``mask``: far (> ``jump_m``) from their 3x3 median, or between both extremes.

    "Between" means more than ``jump_m`` behind the nearest and in front of the farthest 3x3 neighbour.
    A flying pixel between a foreground edge and the background is far from both sides (also when the
    fliers form a whole line, which the median test misses); a silhouette pixel matches its nearest
    neighbours, a background pixel its farthest, a surface pixel both. Only the mask's bounding box
    (plus a 1 px margin) is filtered. Invalid depth (0/NaN) counts as far away.
    """
    out = np.zeros_like(mask)
    vs, us = np.nonzero(mask)
    if len(vs) == 0:
        return out
    v0, v1 = max(vs.min() - 1, 0), vs.max() + 2
    u0, u1 = max(us.min() - 1, 0), us.max() + 2
    crop = depth_m[v0:v1, u0:u1]
    crop = np.where(np.isfinite(crop) & (crop > 0), crop, INVALID_DEPTH_AS_M)
    lo = ndimage.minimum_filter(crop, size=3, mode="nearest")
    hi = ndimage.maximum_filter(crop, size=3, mode="nearest")
    med = ndimage.median_filter(crop, size=3, mode="nearest")
    between = (crop - lo > jump_m) & (hi - crop > jump_m)
    out[v0:v1, u0:u1] = mask[v0:v1, u0:u1] & (between | (np.abs(crop - med) > jump_m))
    return out


def lift_mask(
    mask: NDArray[np.bool_],
    depth_m: NDArray[np.float32],
    intrinsics: CameraIntrinsics,
    T_world_camera: Mat4,
    *,
    params: LiftingParams,
) -> NDArray[np.float64]:
    """World points of one instance mask, filtered and voxel-downsampled (paper Eq. 2).

    Args:
        mask: (H, W) instance mask.
        depth_m: (H, W) metric depth; 0/NaN invalid.
        intrinsics: pinhole model of the depth image.
        T_world_camera: camera pose at capture time.
        params: tuning.

    Returns:
        (N, 3) world points (possibly fewer than ``params.min_points``; the caller decides).

    """
    window = _mask_window(mask)
    if window is None:
        return np.zeros((0, 3))
    m = erode_mask(mask[window], params=params)
    d = depth_m[window].astype(np.float64)
    valid = m & np.isfinite(d) & (d > 0)
    if params.veil_jump_m > 0.0:
        valid &= ~veil_pixels(d, m, params.veil_jump_m)
    keep = np.zeros_like(valid)
    keep[valid] = depth_inliers(d[valid], params=params)
    rows, cols = window
    height, width = keep.shape
    shifted = replace(
        intrinsics, width=width, height=height, cx=intrinsics.cx - cols.start, cy=intrinsics.cy - rows.start
    )
    points = backproject_pixels(depth_m[window], shifted, T_world_camera, keep)
    points = voxel_downsample(points, params.voxel_size_m)
    return largest_clusters(points, params=params)


def _mask_window(mask: NDArray[np.bool_]) -> tuple[slice, slice] | None:
    """The mask's bounding box grown by ``WINDOW_MARGIN_PX`` (clipped to the image), None if empty.

    Erosion, the depth filters and the veil filter (its own 3x3 window included) give the same pixels on
    this window as on the whole image, at a fraction of the cost; the window is back-projected with the
    principal point shifted by its corner (the same pixel rays).
    """
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return None
    v0, u0 = max(int(rows[0]) - WINDOW_MARGIN_PX, 0), max(int(cols[0]) - WINDOW_MARGIN_PX, 0)
    return slice(v0, int(rows[-1]) + 1 + WINDOW_MARGIN_PX), slice(u0, int(cols[-1]) + 1 + WINDOW_MARGIN_PX)


def _pca_rotation(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation (columns = principal axes, right-handed) of the 3D points."""
    centered = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centered, full_matrices=False)
    R = vt.T
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    return R


def _maybe_on_hull(xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Points that may be convex-hull vertices: all but those inside the octagon of extreme points.

    The points extreme along x, x+y, y, y-x and their opposites, in counter-clockwise order, span a
    convex polygon inside the hull (Akl-Toussaint); a point inside it by more than ``HULL_INSIDE_MARGIN_M``
    (against rounding) is no hull vertex, so qhull only needs the rest.
    """
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    s, d = x + y, y - x
    order = [x.argmax(), s.argmax(), y.argmax(), d.argmax(), x.argmin(), s.argmin(), y.argmin(), d.argmin()]
    distinct = [int(e) for k, e in enumerate(order) if e != order[k - 1]]
    if len(distinct) < 3:
        return np.ones(len(xy), dtype=bool)
    corners = xy[distinct]
    edges = xy[distinct[1:] + distinct[:1]] - corners
    inside = np.ones(len(xy), dtype=bool)
    for (cx, cy), (ex, ey) in zip(corners, edges, strict=True):
        inside &= ex * y - ey * x > ex * cy - ey * cx + HULL_INSIDE_MARGIN_M * np.hypot(ex, ey)
    return ~inside


def min_area_yaw(xy: NDArray[np.float64]) -> float:
    """Yaw (rad) of the minimum-area rectangle around 2D points (rotating calipers on the hull edges)."""
    try:
        candidates = xy[_maybe_on_hull(xy)]
        hull = candidates[ConvexHull(candidates).vertices]
    except (QhullError, ValueError):
        centered = xy - xy.mean(axis=0)
        _, _, vt = np.linalg.svd(centered, full_matrices=False)
        return float(np.arctan2(vt[0, 1], vt[0, 0]))
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2.0)
    c, s = np.cos(angles), np.sin(angles)
    u = hull @ np.vstack([c, s])
    v = hull @ np.vstack([-s, c])
    areas = (u.max(axis=0) - u.min(axis=0)) * (v.max(axis=0) - v.min(axis=0))
    return float(angles[int(np.argmin(areas))])


def _upright_rotation(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation with z = world z and x/y along the minimum-area footprint rectangle."""
    yaw = min_area_yaw(points[:, :2])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def fit_box(points: NDArray[np.float64], *, params: LiftingParams) -> OrientedBox:
    """Oriented box around ``points`` (N >= 1, world frame) with the fit chosen by ``params.box_fit``.

    The box axes come from PCA (paper §IV-B1) or from the upright footprint fit; the extent is the
    min/max span of the points along those axes, at least ``params.min_extent_m``.
    """
    R = _pca_rotation(points) if params.box_fit == "pca" and len(points) >= 3 else _upright_rotation(points)
    local = points @ R
    if params.extent_percentile > 0.0:
        lo = np.percentile(local, params.extent_percentile, axis=0)
        hi = np.percentile(local, 100.0 - params.extent_percentile, axis=0)
    else:
        lo, hi = column_min(local), column_max(local)
    center_local = 0.5 * (lo + hi)
    extent = np.maximum(hi - lo, params.min_extent_m)
    return OrientedBox(center_world=R @ center_local, R_world_box=R, extent_m=extent)
