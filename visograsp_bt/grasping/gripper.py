"""The parallel-jaw gripper as grasp planning sees it: stroke and a box model of fingers, palm, camera.

The numbers follow the simulated UR10e + Robotiq 2F-85 cell (``drivers/pybullet/assets/ur10e_2f85.py``);
grasp planning must not import drivers, so they are repeated here as documented defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

ROBOTIQ_2F85_STROKE_M = 0.085
"""Largest opening of the Robotiq 2F-85 (m)."""


@dataclass(frozen=True)
class GripperModel:
    """Boxes of a Robotiq 2F-85-like gripper in the grasp (TCP) frame: x = closing, z = approach.

    The TCP lies between the fingers in the middle of the finger pads. Each finger is a box outside
    the pre-shape opening, from its tip back to the palm face; the palm and the wrist camera are boxes
    behind the fingers. Only the first ``palm_checked_depth_m`` of the palm is checked for collisions.
    The jaws are symmetric, so a grasp may be executed rotated by 180 deg about the approach (and fused
    grasps mix both forms): the camera is taken to sit on either side of the palm (at +-y).

    Attributes:
        stroke_m: largest opening (m).
        min_width_m: smallest object width worth grasping (m).
        width_margin_m: the pre-shape opening exceeds the object width by this (m); matches the grasp
            primitive's ``open_margin_m``.
        finger_thickness_m: finger size along the closing direction (m).
        finger_width_m: finger size along the grasp frame's y (m).
        finger_length_m: palm face to fingertip along the approach (m).
        pad_depth_m: depth of the pads back from the tip; the TCP lies at their middle (m).
        palm_half_x_m: palm half extent along the closing direction (m).
        palm_half_y_m: palm half extent along y (m).
        palm_checked_depth_m: depth of the palm behind its face that is collision-checked (m); the
            whole gripper body (coupling included, flange to palm face).
        camera_center_m: centre of the wrist camera housing in the TCP frame (m): the housing lies
            behind the optical centre at (0, 0.075, -0.08), see ``ur10e_2f85.CAMERA_OFFSET_IN_TCP_M``.
        camera_half_extents_m: half extents of the housing along the TCP axes (m).
        tcp_depth_m: the TCP sits this far beyond the grasp centre along the approach (m); 0 puts the
            contacts in the middle of the pads.
        max_tcp_rise_m: near the table the TCP may back off this far against the approach, so the
            fingertips clear the table while the contacts stay on the pads (m). Off by default: 15 mm
            lowered ``visograsp grasps eval`` success (ellipsoids, thin cylinders: the low grasps it
            enables are worse than the grasps it displaces).

    """

    stroke_m: float = ROBOTIQ_2F85_STROKE_M
    min_width_m: float = 0.003
    width_margin_m: float = 0.02
    finger_thickness_m: float = 0.012
    finger_width_m: float = 0.022
    finger_length_m: float = 0.06
    pad_depth_m: float = 0.04
    palm_half_x_m: float = 0.06
    palm_half_y_m: float = 0.035
    palm_checked_depth_m: float = 0.10
    camera_center_m: tuple[float, float, float] = (0.0, 0.075, -0.1125)
    camera_half_extents_m: tuple[float, float, float] = (0.0575, 0.02, 0.0325)
    tcp_depth_m: float = 0.0
    max_tcp_rise_m: float = 0.0

    @property
    def tip_m(self) -> float:
        """Fingertips' coordinate along the approach in the TCP frame (m)."""
        return 0.5 * self.pad_depth_m

    @property
    def palm_face_m(self) -> float:
        """Palm face's coordinate along the approach in the TCP frame (m)."""
        return self.tip_m - self.finger_length_m

    def opening_m(self, width_m: float) -> float:
        """Pre-shape opening for an object of ``width_m``: the width plus margin, at most the stroke."""
        return min(self.stroke_m, width_m + self.width_margin_m)

    def lowest_z_m(
        self,
        center_z: NDArray[np.float64],
        half_open: NDArray[np.float64],
        baseline_z: NDArray[np.float64],
        y_z: NDArray[np.float64],
        approach_z: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Lowest world z of fingers, palm and camera (on either side), from the grasp centre and axes' z.

        Args:
            center_z: grasp centre height (m).
            half_open: half the pre-shape opening (m).
            baseline_z: z component of the grasp frame's x axis (closing direction).
            y_z: z component of its y axis.
            approach_z: z component of its z axis (approach).

        Returns:
            The lowest height (m), broadcast over the inputs.

        """
        bz = np.abs(baseline_z)
        tcp_z = center_z + self.tcp_depth_m * approach_z

        def lowest(
            x0: NDArray[np.float64] | float, y0: float, z0: float, h: tuple[float, float, float]
        ) -> NDArray[np.float64]:
            spread = h[0] * bz + h[1] * np.abs(y_z) + h[2] * np.abs(approach_z)
            return tcp_z - np.abs(x0) * bz - abs(y0) * np.abs(y_z) + z0 * approach_z - spread

        finger_x = half_open + 0.5 * self.finger_thickness_m
        finger_h = (0.5 * self.finger_thickness_m, 0.5 * self.finger_width_m, 0.5 * self.finger_length_m)
        palm_h = (self.palm_half_x_m, self.palm_half_y_m, 0.5 * self.palm_checked_depth_m)
        cx, cy, cz = self.camera_center_m
        return np.minimum.reduce(
            [
                lowest(finger_x, 0.0, 0.5 * (self.tip_m + self.palm_face_m), finger_h),
                lowest(0.0, 0.0, self.palm_face_m - 0.5 * self.palm_checked_depth_m, palm_h),
                lowest(cx, cy, cz, self.camera_half_extents_m),
            ]
        )

    def tcp_rise_m(
        self, lowest_z: NDArray[np.float64], approach_z: NDArray[np.float64], floor_z_m: float
    ) -> NDArray[np.float64]:
        """Back-off against the approach that lifts the lowest point to ``floor_z_m``; inf beyond the limit.

        Args:
            lowest_z: lowest point of the gripper without back-off (m), see :meth:`lowest_z_m`.
            approach_z: z component of the approach.
            floor_z_m: the height the gripper must stay above (table plus clearance, m).

        Returns:
            The back-off (m), 0 where none is needed, inf where more than ``max_tcp_rise_m`` would be.

        """
        need = np.maximum(0.0, floor_z_m - lowest_z)
        down = np.maximum(-approach_z, 0.0)
        rise = np.where(need > 0.0, need / np.maximum(down, 1e-9), 0.0)
        return np.where(rise <= self.max_tcp_rise_m, rise, np.inf)

    def finger_points(
        self, T_world_grasp: NDArray[np.float64], width_m: float, spacing_m: float = 0.006
    ) -> NDArray[np.float64]:
        """Points filling the space both fingers sweep (world frame, m) when closing on ``width_m``.

        Each finger sweeps from the pre-shape (:meth:`opening_m`) in to the estimated contact at half
        the width: its fingertips pass over whatever the object stands in or on.

        Args:
            T_world_grasp: the TCP pose (x = closing direction, z = approach).
            width_m: estimated object width.
            spacing_m: largest distance between neighbouring points along each finger axis (m).

        Returns:
            (N, 3) points on a regular grid in each finger's swept box, faces included.

        """
        half_open = 0.5 * self.opening_m(width_m)

        def axis(lo: float, hi: float) -> NDArray[np.float64]:
            return np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / spacing_m)) + 1))

        xs = axis(min(0.5 * width_m, half_open), half_open + self.finger_thickness_m)
        ys = axis(-0.5 * self.finger_width_m, 0.5 * self.finger_width_m)
        zs = axis(self.palm_face_m, self.tip_m)
        grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
        local = np.vstack([grid, grid * np.array([-1.0, 1.0, 1.0])])
        return local @ T_world_grasp[:3, :3].T + T_world_grasp[:3, 3]

    def reach_m(self) -> float:
        """Radius around the TCP that contains every checked box (m)."""
        cx, cy, cz = self.camera_center_m
        hx, hy, hz = self.camera_half_extents_m
        x = max(0.5 * self.stroke_m + self.finger_thickness_m, self.palm_half_x_m, abs(cx) + hx)
        y = max(0.5 * self.finger_width_m, self.palm_half_y_m, abs(cy) + hy)
        z = max(self.tip_m, -(self.palm_face_m - self.palm_checked_depth_m), abs(cz) + hz)
        return float((x * x + y * y + z * z) ** 0.5)
