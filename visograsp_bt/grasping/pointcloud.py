"""Surface points with normals from one depth image, table removed (input of the grasp generators)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import CameraIntrinsics, OrientedBox, RGBDFrame


@dataclass(frozen=True)
class CloudParams:
    """How the depth image becomes a surface cloud.

    Attributes:
        grid_width_px: the image is subsampled by the integer stride that brings its width closest to
            this (640x480 -> every 2nd pixel; 320x240 -> every pixel).
        table_z_m: height of the table plane in the world frame (the table top is z = 0).
        table_margin_m: points lower than the table plus this are the table (m).
        max_height_m: points higher than this above the table are ignored (m).
        workspace_half_extent_m: points farther than this from the world origin in x or y are ignored (m).
        max_jump_ratio: neighbouring pixels whose depths differ by more than this fraction of the depth
            lie across a depth edge and give no normal.
        normal_window_px: side of the (subsampled) pixel window over which normals are averaged.

    """

    grid_width_px: int = 320
    table_z_m: float = 0.0
    table_margin_m: float = 0.004
    max_height_m: float = 0.4
    workspace_half_extent_m: float = 0.45
    max_jump_ratio: float = 0.03
    normal_window_px: int = 5


@dataclass(frozen=True)
class SurfaceCloud:
    """Object surface points of one frame (world frame).

    Attributes:
        points: (N, 3) points (m).
        normals: (N, 3) unit normals, oriented toward the camera.
        consistency: (N,) mean resultant length of the normals in the pixel window, in [0, 1]
            (1 = locally flat and noise-free).
        view_cos: (N,) cosine between normal and the ray to the camera (0 = seen edge-on).
        camera_world: (3,) camera position.

    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    consistency: NDArray[np.float64]
    view_cos: NDArray[np.float64]
    camera_world: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def take(self, index: NDArray[np.int64] | NDArray[np.bool_]) -> SurfaceCloud:
        """The subset selected by an index."""
        return SurfaceCloud(
            self.points[index],
            self.normals[index],
            self.consistency[index],
            self.view_cos[index],
            self.camera_world,
        )


@lru_cache(maxsize=8)
def _ray_grid(intrinsics: CameraIntrinsics, stride_px: int) -> NDArray[np.float32]:
    """(h, w, 3) camera-frame rays with z = 1 through the centres of every ``stride_px``-th pixel."""
    k = intrinsics
    v, u = np.mgrid[0 : k.height : stride_px, 0 : k.width : stride_px].astype(np.float32)
    return np.stack([(u + 0.5 - k.cx) / k.fx, (v + 0.5 - k.cy) / k.fy, np.ones_like(u)], axis=-1)


def surface_cloud(frame: RGBDFrame, *, params: CloudParams = CloudParams()) -> SurfaceCloud:
    """Back-project the frame (paper Eq. 2) on a pixel grid and estimate normals from the grid.

    Normals are cross products of central differences of the organised point grid, averaged over
    ``normal_window_px`` among the kept pixels; pixels across depth edges, the table and points
    outside the workspace are dropped.

    Args:
        frame: the RGB-D frame.
        params: subsampling, table and normal settings.

    Returns:
        The surface cloud in the world frame.

    """
    s = max(1, round(frame.intrinsics.width / params.grid_width_px))
    z = np.nan_to_num(frame.depth_m[::s, ::s].astype(np.float32), nan=0.0)
    pts = _ray_grid(frame.intrinsics, s) * z[..., None]
    R = frame.T_world_camera[:3, :3].astype(np.float32)
    t = frame.T_world_camera[:3, 3].astype(np.float32)
    world = pts @ R.T + t
    height = world[..., 2] - params.table_z_m
    keep = (
        (z > 0)
        & (height > params.table_margin_m)
        & (height < params.max_height_m)
        & (np.abs(world[..., 0]) < params.workspace_half_extent_m)
        & (np.abs(world[..., 1]) < params.workspace_half_extent_m)
    )
    # Central differences on the whole grid's interior (slices, no gathers); (a, b) indexes the interior.
    dx_grid = pts[1:-1, 2:] - pts[1:-1, :-2]
    dy_grid = pts[2:, 1:-1] - pts[:-2, 1:-1]
    jump = 2.0 * params.max_jump_ratio * z[1:-1, 1:-1]
    ok = (
        keep[1:-1, 1:-1]
        & (z[1:-1, 2:] > 0)
        & (z[1:-1, :-2] > 0)
        & (z[2:, 1:-1] > 0)
        & (z[:-2, 1:-1] > 0)
        & (np.abs(dx_grid[..., 2]) < jump)
        & (np.abs(dy_grid[..., 2]) < jump)
    )
    a, b = np.nonzero(ok)
    i, j = a + 1, b + 1
    n = np.cross(dx_grid[a, b], dy_grid[a, b])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    p_cam = pts[i, j]
    n *= np.where(np.einsum("ij,ij->i", n, p_cam) > 0, -1.0, 1.0).astype(np.float32)[:, None]
    grid = np.zeros(pts.shape, dtype=np.float32)
    grid[i, j] = n
    mask = np.zeros(z.shape, dtype=np.float32)
    mask[i, j] = 1.0
    win = (params.normal_window_px, params.normal_window_px)
    n_sum = cv2.blur(grid, win)[i, j].astype(np.float64)
    count = cv2.blur(mask, win)[i, j].astype(np.float64)
    n_norm = np.maximum(np.linalg.norm(n_sum, axis=1), 1e-12)
    n_cam = n_sum / n_norm[:, None]
    p_cam = p_cam.astype(np.float64)
    view_cos = -np.einsum("ij,ij->i", n_cam, p_cam) / np.linalg.norm(p_cam, axis=1)
    R64 = frame.T_world_camera[:3, :3]
    return SurfaceCloud(
        points=p_cam @ R64.T + frame.T_world_camera[:3, 3],
        normals=n_cam @ R64.T,
        consistency=np.clip(n_norm / np.maximum(count, 1e-6), 0.0, 1.0),
        view_cos=np.clip(view_cos, 0.0, 1.0),
        camera_world=frame.T_world_camera[:3, 3].copy(),
    )


def voxel_subsample(points: NDArray[np.float64], cell_m: float) -> NDArray[np.int64]:
    """Indices of one point per occupied voxel of side ``cell_m`` (the first in input order)."""
    cells = np.floor(points / cell_m).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first = np.unique(key, return_index=True)
    return np.sort(first)


def in_roi(points: NDArray[np.float64], roi: OrientedBox | None, margin_m: float) -> NDArray[np.bool_]:
    """Which points lie in the region of interest grown by ``margin_m`` (all when there is none)."""
    if roi is None:
        return np.ones(len(points), dtype=bool)
    return roi.contains(points, margin_m=margin_m)
