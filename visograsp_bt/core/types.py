"""Value types shared by every layer: camera data, oriented boxes, objects, grasps.

Frames: ``world`` is the workspace frame (origin at the centre of the table top, z up);
``camera`` is the optical frame of the wrist camera (OpenCV: x right, y down, z forward);
``tcp`` is the gripper's tool centre point between the fingertips (z = approach, x = closing direction).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Mat4, Vec3, apply


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same lens at another resolution (pixel centres scale with the image)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)

    @staticmethod
    def femto_mega(width: int = 640, height: int = 480) -> CameraIntrinsics:
        """Orbbec Femto Mega-like colour intrinsics (about 69 x 55 deg field of view)."""
        return CameraIntrinsics(1280, 960, 920.0, 920.0, 640.0, 480.0).scaled(width, height)

    def pixels_of(
        self, p_camera: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Pixel (column u, row v) of each camera-frame point (N, 3), and whether it lies in front of
        the camera and inside the image.
        """
        z = p_camera[:, 2]
        front = z > 1e-6
        zs = np.where(front, z, 1.0)
        u = np.floor(self.fx * p_camera[:, 0] / zs + self.cx).astype(np.int64)
        v = np.floor(self.fy * p_camera[:, 1] / zs + self.cy).astype(np.int64)
        return u, v, front & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)


@dataclass(frozen=True)
class RGBDFrame:
    """One aligned RGB-D observation, what a real RGB-D camera driver delivers.

    Attributes:
        color: (H, W, 3) uint8 RGB image.
        depth_m: (H, W) float32 metric depth along the optical axis; 0 or NaN where invalid.
        intrinsics: the pinhole model of both images.
        T_world_camera: pose of the optical frame in the world frame when the frame was taken.
        stamp_s: capture time on the run's clock (sim time in simulation).
        seq: frame counter of the camera.
    """

    color: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    T_world_camera: Mat4
    stamp_s: float
    seq: int = 0


@dataclass(frozen=True)
class InstanceSegmentation:
    """Per-pixel instance ids for one frame, from the simulator's renderer.

    Only the explicitly simulated detector stand-in may consume this (DESIGN.md, "Stand-ins").

    Attributes:
        instance_ids: (H, W) int32; -1 where no object (table, robot, background).
        metadata: instance id -> what a perfect detector would name: label, color, pattern, shape.
        seq: the camera frame counter this segmentation belongs to.
    """

    instance_ids: NDArray[np.int32]
    metadata: dict[int, dict[str, str]]
    seq: int


@dataclass(frozen=True)
class OrientedBox:
    """A 3D oriented bounding box in the world frame.

    Attributes:
        center_world: box centre (m).
        R_world_box: columns are the box axes in the world frame.
        extent_m: full side lengths along the box axes (m).
    """

    center_world: Vec3
    R_world_box: NDArray[np.float64]
    extent_m: Vec3

    def corners(self) -> NDArray[np.float64]:
        """The 8 corners (8, 3) in the world frame."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return self.center_world + (signs * (self.extent_m / 2.0)) @ self.R_world_box.T

    @property
    def min_z(self) -> float:
        """Lowest world z of the box (m)."""
        return float(self.corners()[:, 2].min())

    @property
    def max_z(self) -> float:
        """Highest world z of the box (m)."""
        return float(self.corners()[:, 2].max())

    @property
    def volume_m3(self) -> float:
        """Box volume (m^3)."""
        return float(np.prod(self.extent_m))

    def contains(self, p_world: NDArray[np.float64], margin_m: float = 0.0) -> NDArray[np.bool_]:
        """Which points (N, 3) lie inside the box grown by ``margin_m`` on every side."""
        local = (np.atleast_2d(p_world) - self.center_world) @ self.R_world_box
        return np.all(np.abs(local) <= self.extent_m / 2.0 + margin_m, axis=1)

    def to_dict(self) -> dict[str, list[float] | list[list[float]]]:
        """Plain-JSON form."""
        return {
            "center_world": [float(v) for v in self.center_world],
            "R_world_box": [[float(v) for v in row] for row in self.R_world_box],
            "extent_m": [float(v) for v in self.extent_m],
        }


@dataclass
class SceneObject:
    """One entry of AMOV3D's persistent object list O' (paper §IV-B).

    Attributes:
        object_id: stable id within a run.
        label: open-vocabulary label, e.g. "red cup".
        color: colour attribute A_c.
        pattern: pattern attribute A_p.
        relation: spatial-relation attribute A_s as the VLM phrased it (free text).
        box: current oriented box estimate in the world frame.
        points_world: (N, 3) accumulated (voxel-downsampled) points of the object.
        n_views: number of views in which the object was detected.
        last_seen_s: clock time of the latest detection.
    """

    object_id: int
    label: str
    color: str
    pattern: str
    relation: str
    box: OrientedBox
    points_world: NDArray[np.float64]
    n_views: int = 1
    last_seen_s: float = 0.0


@dataclass(frozen=True)
class GraspSet:
    """A batch of contact grasps in the paper's parameterisation (§IV-D), all in the world frame.

    Grasp n touches the object at ``contacts[n]``; the other finger lies at
    ``contacts[n] + widths[n] * baseline_mu[n]``. The approach direction is quantised into ``K`` bins
    in the plane perpendicular to the baseline, see :func:`approach_directions`.

    Attributes:
        contacts: (N, 3) contact points c (m).
        baseline_mu: (N, 3) unit mean direction mu of the baseline vMF.
        kappa: (N,) vMF precision of the baseline.
        approach_scores: (N, K) non-negative approach-bin scores Delta.
        widths: (N,) opening width w (m).
        quality: (N,) contact quality q in [0, 1].
    """

    contacts: NDArray[np.float64]
    baseline_mu: NDArray[np.float64]
    kappa: NDArray[np.float64]
    approach_scores: NDArray[np.float64]
    widths: NDArray[np.float64]
    quality: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.contacts.shape[0])

    @staticmethod
    def empty(num_bins: int) -> GraspSet:
        """A set with no grasps and ``num_bins`` approach bins."""
        z3 = np.zeros((0, 3))
        z1 = np.zeros(0)
        return GraspSet(z3, z3.copy(), z1, np.zeros((0, num_bins)), z1.copy(), z1.copy())

    def take(self, index: NDArray[np.int64] | NDArray[np.bool_]) -> GraspSet:
        """The subset selected by an integer or boolean index."""
        return GraspSet(
            self.contacts[index],
            self.baseline_mu[index],
            self.kappa[index],
            self.approach_scores[index],
            self.widths[index],
            self.quality[index],
        )

    @property
    def centers(self) -> NDArray[np.float64]:
        """(N, 3) grasp centres c + w/2 * mu (m)."""
        return self.contacts + 0.5 * self.widths[:, None] * self.baseline_mu


def approach_reference(baseline: NDArray[np.float64]) -> NDArray[np.float64]:
    """Direction of approach bin 0 for each baseline: world "down" projected onto the plane ⊥ baseline.

    For a baseline (nearly) parallel to world z, world +x projected is used instead.

    Args:
        baseline: (N, 3) unit baselines.

    Returns:
        (N, 3) unit vectors perpendicular to the baselines.
    """
    b = np.atleast_2d(baseline)
    down = np.array([0.0, 0.0, -1.0])
    ref = down - (b @ down)[:, None] * b
    weak = np.linalg.norm(ref, axis=1) < 1e-3
    if np.any(weak):
        ex = np.array([1.0, 0.0, 0.0])
        ref[weak] = ex - (b[weak] @ ex)[:, None] * b[weak]
    return ref / np.linalg.norm(ref, axis=1, keepdims=True)


def approach_directions(baseline: NDArray[np.float64], num_bins: int) -> NDArray[np.float64]:
    """Unit approach vectors of all bins, (N, K, 3).

    Bin k points along ``cos(theta_k) * r + sin(theta_k) * (b x r)`` with ``theta_k = 2*pi*k/K`` and
    ``r = approach_reference(b)``, so bin 0 approaches from above. Flipping the baseline sign maps
    bin k to bin ``(K - k) % K`` (the rotation sense reverses), see ``flip_bins``.
    """
    b = np.atleast_2d(baseline)
    r = approach_reference(b)
    s = np.cross(b, r)
    theta = 2.0 * np.pi * np.arange(num_bins) / num_bins
    return np.cos(theta)[None, :, None] * r[:, None, :] + np.sin(theta)[None, :, None] * s[:, None, :]


def flip_bins(approach_scores: NDArray[np.float64]) -> NDArray[np.float64]:
    """Re-index approach-bin scores for the antiparallel baseline: bin k -> bin (K - k) % K."""
    K = approach_scores.shape[-1]
    return approach_scores[..., (-np.arange(K)) % K]


@dataclass(frozen=True)
class GraspPose:
    """A 6-DoF parallel-jaw grasp ready for the arm.

    Attributes:
        T_world_grasp: grasp frame (x = closing direction/baseline, z = approach, origin between the
            fingertips at the grasp centre).
        width_m: estimated object width between the contacts (m); the grasp primitive opens wider
            by its own margin before closing.
        quality: q of the fused grasp.
        kappa: vMF precision of the fused baseline.
        object_id: id in O' of the object the grasp belongs to, or -1 when unattributed.
    """

    T_world_grasp: Mat4
    width_m: float
    quality: float
    kappa: float
    object_id: int = -1


@dataclass(frozen=True)
class JointState:
    """Joint positions (rad) and velocities (rad/s) of the arm, ordered base to wrist."""

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))


def backproject_pixels(
    depth_m: NDArray[np.float32], intrinsics: CameraIntrinsics, T_world_camera: Mat4, mask: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """World points of the masked pixels with valid depth, paper Eq. (2): (X,Y,Z)^T = D(u,v) K^-1 (u,v,1)^T.

    Args:
        depth_m: (H, W) metric depth; 0, negative and NaN are invalid and skipped.
        intrinsics: pinhole model of the depth image.
        T_world_camera: camera pose at capture time.
        mask: (H, W) pixels to lift.

    Returns:
        (N, 3) points in the world frame.
    """
    d = depth_m.astype(np.float64)
    sel = mask & np.isfinite(d) & (d > 0)
    v, u = np.nonzero(sel)
    z = d[v, u]
    x = (u + 0.5 - intrinsics.cx) * z / intrinsics.fx
    y = (v + 0.5 - intrinsics.cy) * z / intrinsics.fy
    return apply(T_world_camera, np.column_stack([x, y, z]))
