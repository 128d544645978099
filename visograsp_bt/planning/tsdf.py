"""A truncated signed distance field (TSDF) of the workspace around a target, in plain numpy.

Breyer et al.'s closed-loop next-best-view baseline integrates every wrist frame into a TSDF (their
code: open3d's ``UniformTSDFVolume`` wrapped by vgn, a 0.3 m cube of 40^3 voxels, truncation 4
voxels). This module does the same projective integration in numpy: every voxel centre is projected
into the depth image and its signed distance along the optical axis, ``sdf = D(u, v) - z``, is
truncated to ``[-1, 1] * sdf_trunc`` and averaged over frames (Curless & Levoy). Voxels behind a
surface by more than the truncation are not updated, so they stay *unobserved* (weight 0), which the
information gain needs. Measured (``benchmarks/breyer_ig.py``): the numpy integration of a 320x240
frame into 50^3 voxels takes a few milliseconds, which is why open3d is not used here.

Frames: the grid is axis-aligned in the world frame; voxel ``(i, j, k)`` has its centre at
``origin_world + (i + 0.5, j + 0.5, k + 0.5) * voxel_size_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import invert
from visograsp_bt.core.types import RGBDFrame


@dataclass(frozen=True)
class TsdfParams:
    """Tuning values of the volume.

    Attributes:
        voxel_size_m: edge of one voxel (m; Breyer: 0.3 m / 40 = 0.0075 m).
        trunc_voxels: truncation distance in voxels (Breyer/vgn: 4).
        max_weight: cap of the per-voxel weight, so old observations fade after a scene change.
    """

    voxel_size_m: float = 0.0075
    trunc_voxels: float = 4.0
    max_weight: float = 50.0

    @property
    def sdf_trunc_m(self) -> float:
        """Truncation distance (m)."""
        return self.voxel_size_m * self.trunc_voxels


class TsdfVolume:
    """A dense, axis-aligned TSDF over a box of the world.

    ``tsdf`` holds the normalised signed distance in ``[-1, 1]`` (positive in front of a surface, as
    seen from the cameras); ``weight`` is 0 where no frame has observed the voxel.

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
        ii, jj, kk = np.meshgrid(*(np.arange(n) for n in self.shape), indexing="ij")
        self._centers_world = self.voxel_centers(np.stack([ii, jj, kk], axis=-1).reshape(-1, 3))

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

    def integrate(self, frame: RGBDFrame) -> int:
        """Fuse one depth image (running weighted average of the truncated signed distance).

        Args:
            frame: depth (m, invalid = 0 or NaN), intrinsics and ``T_world_camera``.

        Returns:
            The number of voxels updated.
        """
        K = frame.intrinsics
        T_camera_world = invert(frame.T_world_camera)
        p_cam = self._centers_world @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
        z = p_cam[:, 2]
        in_front = z > 1e-6
        z_safe = np.where(in_front, z, 1.0)
        u = np.floor(K.fx * p_cam[:, 0] / z_safe + K.cx).astype(np.int64)
        v = np.floor(K.fy * p_cam[:, 1] / z_safe + K.cy).astype(np.int64)
        ok = in_front & (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
        idx = np.flatnonzero(ok)
        depth = np.asarray(frame.depth_m, dtype=np.float64)[v[idx], u[idx]]
        sdf = depth - z[idx]
        trunc = self.params.sdf_trunc_m
        good = np.isfinite(depth) & (depth > 0.0) & (sdf >= -trunc)
        idx, sdf = idx[good], sdf[good]
        tsdf_new = np.minimum(1.0, sdf / trunc).astype(np.float32)
        flat_t, flat_w = self.tsdf.reshape(-1), self.weight.reshape(-1)
        w_old = flat_w[idx]
        flat_t[idx] = (flat_t[idx] * w_old + tsdf_new) / (w_old + 1.0)
        flat_w[idx] = np.minimum(w_old + 1.0, self.params.max_weight)
        self.frames_integrated += 1
        return int(idx.size)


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
