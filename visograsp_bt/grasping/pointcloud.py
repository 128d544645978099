"""Surface points with normals from one depth image, table removed (input of the grasp generators)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import RGBDFrame, OrientedBox


@dataclass(frozen=True)
class CloudParams:
    """How the depth image becomes a surface cloud.

    Attributes:
        stride_px: keep every n-th pixel in both directions (2 turns 640x480 into 320x240).
        table_z_m: height of the table plane in the world frame (the table top is z = 0).
        table_margin_m: points lower than the table plus this are the table (m).
        max_height_m: points higher than this above the table are ignored (m).
        workspace_half_extent_m: points farther than this from the world origin in x or y are ignored (m).
        max_jump_ratio: neighbouring pixels whose depths differ by more than this fraction of the depth
            lie across a depth edge and give no normal.
        normal_window_px: side of the (subsampled) pixel window over which normals are averaged.
    """

    stride_px: int = 2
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
            self.points[index], self.normals[index], self.consistency[index], self.view_cos[index], self.camera_world
        )


def surface_cloud(frame: RGBDFrame, *, params: CloudParams = CloudParams()) -> SurfaceCloud:
    """Back-project the frame (paper Eq. 2) on a pixel grid and estimate normals from the grid.

    Normals are cross products of central differences of the organised point grid, averaged over
    ``normal_window_px``; pixels across depth edges, the table and points outside the workspace are
    dropped.

    Args:
        frame: the RGB-D frame.
        params: subsampling, table and normal settings.

    Returns:
        The surface cloud in the world frame.
    """
    s = params.stride_px
    k = frame.intrinsics
    z = np.nan_to_num(frame.depth_m[::s, ::s].astype(np.float32), nan=0.0)
    v, u = np.mgrid[0 : frame.depth_m.shape[0] : s, 0 : frame.depth_m.shape[1] : s].astype(np.float32)
    pts = np.stack([(u + 0.5 - k.cx) * z / k.fx, (v + 0.5 - k.cy) * z / k.fy, z], axis=-1)
    valid = z > 0
    dx = pts[1:-1, 2:] - pts[1:-1, :-2]
    dy = pts[2:, 1:-1] - pts[:-2, 1:-1]
    zc = z[1:-1, 1:-1]
    jump = params.max_jump_ratio * zc * 2.0
    ok = (
        valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
        & (np.abs(dx[..., 2]) < jump) & (np.abs(dy[..., 2]) < jump)
    )
    n = np.cross(dx, dy)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    p = pts[1:-1, 1:-1]
    n *= np.where(np.einsum("ijk,ijk->ij", n, p) > 0, -1.0, 1.0)[..., None].astype(np.float32)
    n *= ok[..., None]
    win = (params.normal_window_px, params.normal_window_px)
    n_sum = cv2.blur(n, win)
    count = cv2.blur(ok.astype(np.float32), win)
    n_norm = np.linalg.norm(n_sum, axis=-1)
    consistency = np.where(count > 0, n_norm / np.maximum(count, 1e-6), 0.0)
    R = frame.T_world_camera[:3, :3]
    t = frame.T_world_camera[:3, 3]
    sel = np.flatnonzero(ok.reshape(-1))
    p_cam = p.reshape(-1, 3)[sel].astype(np.float64)
    n_cam = n_sum.reshape(-1, 3)[sel].astype(np.float64) / n_norm.reshape(-1)[sel, None]
    p_world = p_cam @ R.T + t
    height = p_world[:, 2] - params.table_z_m
    keep = (
        (height > params.table_margin_m) & (height < params.max_height_m)
        & (np.abs(p_world[:, 0]) < params.workspace_half_extent_m)
        & (np.abs(p_world[:, 1]) < params.workspace_half_extent_m)
    )
    p_cam, n_cam = p_cam[keep], n_cam[keep]
    view_cos = -np.einsum("ij,ij->i", n_cam, p_cam) / np.linalg.norm(p_cam, axis=1)
    return SurfaceCloud(
        points=p_world[keep],
        normals=n_cam @ R.T,
        consistency=consistency.reshape(-1)[sel][keep].astype(np.float64),
        view_cos=np.clip(view_cos, 0.0, 1.0),
        camera_world=t.copy(),
    )


def voxel_subsample(points: NDArray[np.float64], cell_m: float) -> NDArray[np.int64]:
    """Indices of one point per occupied voxel of side ``cell_m`` (the first in input order)."""
    keys = np.floor(points / cell_m).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def in_roi(points: NDArray[np.float64], roi: OrientedBox | None, margin_m: float) -> NDArray[np.bool_]:
    """Which points lie in the region of interest grown by ``margin_m`` (all when there is none)."""
    if roi is None:
        return np.ones(len(points), dtype=bool)
    return roi.contains(points, margin_m=margin_m)
