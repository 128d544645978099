"""A truncated signed distance field (TSDF) of the workspace around a target (open3d integration).

Breyer et al.'s closed-loop next-best-view baseline integrates every wrist frame into a TSDF (their
code: open3d's ``UniformTSDFVolume`` wrapped by vgn, a 0.3 m cube of 40^3 voxels, truncation 4
voxels). This module does the same and keeps a dense numpy copy of the grid (normalised signed
distance and weight) for the vectorised ray casting of :mod:`visograsp_bt.planning.information_gain`.
Voxels more than the truncation behind every observed surface are never updated, so they stay
*unobserved* (weight 0), which the information gain needs.

Measured with ``benchmarks/breyer_ig.py`` (paper-3-pringles, 320x240 frame, 50x71x28 voxels, shared
2-core machine): open3d integration plus the grid copy 7 ms per frame at load 4.4; at load 7.7 it took
40 ms where a numpy projective integration of the same frame took 183 ms; hence open3d.

Frames: the grid is axis-aligned in the world frame; voxel ``(i, j, k)`` has its centre at
``origin_world + (i + 0.5, j + 0.5, k + 0.5) * voxel_size_m`` (open3d's convention, row-major with
x slowest). open3d's ``extrinsic`` is ``T_camera_world``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import invert
from visograsp_bt.core.types import RGBDFrame

MAX_DEPTH_M = 3.0
"""Depth beyond this is ignored by the integration (m; far beyond the workspace)."""


def _open3d() -> Any:
    """open3d, imported on first use: loading a tree (the leaf registry) must not need its native
    libraries (libusb-1.0), only running this baseline does.
    """
    import open3d

    return open3d


@dataclass(frozen=True)
class TsdfParams:
    """Tuning values of the volume.

    Attributes:
        voxel_size_m: edge of one voxel (m; Breyer: 0.3 m / 40 = 0.0075 m).
        trunc_voxels: truncation distance in voxels (Breyer/vgn: 4).

    """

    voxel_size_m: float = 0.0075
    trunc_voxels: float = 4.0

    @property
    def sdf_trunc_m(self) -> float:
        """Truncation distance (m)."""
        return self.voxel_size_m * self.trunc_voxels


class TsdfVolume:
    """A dense, axis-aligned TSDF over a box of the world.

    ``tsdf`` holds the normalised signed distance in ``[-1, 1]`` (positive in front of a surface, as
    seen from the cameras); ``weight`` is 0 where no frame has observed the voxel. Both are numpy
    copies of the open3d volume (a cube covering the box), refreshed by :meth:`integrate`.

    Args:
        lower_world: (3,) lower corner of the grid (m).
        upper_world: (3,) upper corner of the grid (m); rounded up to whole voxels.
        params: voxel size, truncation and weight cap.

    """

    def __init__(
        self,
        lower_world: NDArray[np.float64],
        upper_world: NDArray[np.float64],
        *,
        params: TsdfParams = TsdfParams(),
    ) -> None:
        self.params = params
        self.origin_world = np.asarray(lower_world, dtype=float)
        extent = np.asarray(upper_world, dtype=float) - self.origin_world
        if np.any(extent <= 0.0):
            raise ValueError(f"empty TSDF region: lower {lower_world}, upper {upper_world}")
        self.shape: tuple[int, int, int] = tuple(int(n) for n in np.ceil(extent / params.voxel_size_m - 1e-9))  # type: ignore[assignment]
        self.tsdf = np.ones(self.shape, dtype=np.float32)
        self.weight = np.zeros(self.shape, dtype=np.float32)
        self.frames_integrated = 0
        self._cube = max(self.shape)
        self._o3d = _open3d()
        self._volume = self._o3d.pipelines.integration.UniformTSDFVolume(
            length=self._cube * params.voxel_size_m,
            resolution=self._cube,
            sdf_trunc=params.sdf_trunc_m,
            color_type=self._o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
            origin=self.origin_world.reshape(3, 1),
        )

    @property
    def voxel_size_m(self) -> float:
        """Edge of one voxel (m)."""
        return self.params.voxel_size_m

    @property
    def upper_world(self) -> NDArray[np.float64]:
        """(3,) upper corner of the grid (m)."""
        return self.origin_world + np.asarray(self.shape) * self.voxel_size_m

    def voxel_centers(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """World centres (N, 3) of voxel indices (N, 3)."""
        return self.origin_world + (np.asarray(index, dtype=float) + 0.5) * self.voxel_size_m

    def voxel_index(self, p_world: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Voxel indices (..., 3) of world points (..., 3) and whether each lies inside the grid."""
        index = np.floor((np.asarray(p_world) - self.origin_world) / self.voxel_size_m).astype(np.int64)
        inside = np.all((index >= 0) & (index < np.asarray(self.shape)), axis=-1)
        return index, inside

    def flat_index(self, index: NDArray[np.int64]) -> NDArray[np.int64]:
        """Row-major linear index of voxel indices (..., 3) (valid only inside the grid)."""
        nx, ny, nz = self.shape
        return (index[..., 0] * ny + index[..., 1]) * nz + index[..., 2]

    @property
    def observed(self) -> NDArray[np.bool_]:
        """Voxels some frame has observed (weight > 0)."""
        return self.weight > 0.0

    def integrate(self, frame: RGBDFrame) -> None:
        """Fuse one depth image (running average of the truncated signed distance, open3d).

        Args:
            frame: depth (m, invalid = 0 or NaN), intrinsics and ``T_world_camera``.

        """
        K = frame.intrinsics
        depth = np.nan_to_num(np.asarray(frame.depth_m, dtype=np.float32), nan=0.0)
        o3d = self._o3d
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(frame.color)),
            o3d.geometry.Image(np.ascontiguousarray(depth)),
            depth_scale=1.0,
            depth_trunc=MAX_DEPTH_M,
            convert_rgb_to_intensity=False,
        )
        intrinsic = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
        self._volume.integrate(rgbd, intrinsic, invert(frame.T_world_camera))
        grid = np.asarray(self._volume.extract_volume_tsdf(), dtype=np.float32).reshape(
            (self._cube,) * 3 + (2,)
        )
        nx, ny, nz = self.shape
        self.tsdf = np.ascontiguousarray(grid[:nx, :ny, :nz, 0])
        self.weight = np.ascontiguousarray(grid[:nx, :ny, :nz, 1])
        self.frames_integrated += 1


def volume_around_box(
    box_lower_world: NDArray[np.float64],
    box_upper_world: NDArray[np.float64],
    *,
    margin_xy_m: float,
    margin_below_m: float,
    margin_above_m: float,
    params: TsdfParams = TsdfParams(),
) -> TsdfVolume:
    """A TSDF covering an axis-aligned box plus margins (sideways, below and above).

    The sideways and upper margins should hold the objects that can occlude the box, so that rays
    of the information gain are stopped by them; the lower margin holds a little of the table.
    """
    lower = np.asarray(box_lower_world, dtype=float) - np.array([margin_xy_m, margin_xy_m, margin_below_m])
    upper = np.asarray(box_upper_world, dtype=float) + np.array([margin_xy_m, margin_xy_m, margin_above_m])
    return TsdfVolume(lower, upper, params=params)
