"""Whether a set of arm poses is rich enough in rotation for hand-eye calibration.

``AX = XB`` fixes the camera's rotation on the flange only from motions about at least two non-parallel
axes, and the translation only through those rotations (Tsai and Lenz 1989): a set whose relative
rotations are small, or all about nearly one axis, gives a solution dominated by noise. The relative
rotation of every pair ``R_i^T R_j`` is taken in the tool frame of pose ``i``; the spread of the axes of
the informative pairs (angle above a minimum) is the second eigenvalue of their sign-free scatter
matrix ``sum a a^T / n`` (0: all parallel, 0.5: spread evenly in a plane).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from visograsp_bt.core.transforms import Mat4
from visograsp_bt.errors import UserInputError


@dataclass(frozen=True)
class DiversityLimits:
    """What a usable pose set needs.

    Attributes:
        min_poses: fewest poses (``cv2.calibrateHandEye`` needs 3; a few more make residuals meaningful).
        min_pair_angle_deg: a pair of poses rotated less than this apart says little about the rotation.
        min_informative_pairs: fewest such pairs.
        min_axis_spread: smallest second eigenvalue of the axis scatter (0.05: axes not all within
            about 18 deg of one line).

    """

    min_poses: int = 4
    min_pair_angle_deg: float = 10.0
    min_informative_pairs: int = 3
    min_axis_spread: float = 0.05


@dataclass(frozen=True)
class PoseDiversity:
    """How the poses of a set differ in rotation.

    Attributes:
        poses: number of poses.
        max_pair_angle_deg: largest relative rotation between two poses (deg).
        informative_pairs: pairs rotated at least ``min_pair_angle_deg`` apart.
        axis_spread: second eigenvalue of the scatter of their rotation axes (0 to 0.5).
        dominant_axis_tool: the main rotation axis in the tool frame (unit vector).

    """

    poses: int
    max_pair_angle_deg: float
    informative_pairs: int
    axis_spread: float
    dominant_axis_tool: tuple[float, float, float]


class DegeneratePoseSetError(UserInputError):
    """The poses cannot determine the hand-eye transform; the message says what to add."""


def pose_diversity(T_base_tool: Sequence[Mat4], *, min_pair_angle_deg: float) -> PoseDiversity:
    """Rotation diversity of a set of tool poses (see the module docstring)."""
    rotations = [np.asarray(T, dtype=float)[:3, :3] for T in T_base_tool]
    angles, axes = [], []
    for i in range(len(rotations)):
        for j in range(i + 1, len(rotations)):
            rotvec = Rotation.from_matrix(rotations[i].T @ rotations[j]).as_rotvec()
            angle = float(np.linalg.norm(rotvec))
            angles.append(float(np.degrees(angle)))
            if np.degrees(angle) >= min_pair_angle_deg:
                axes.append(rotvec / angle)
    spread, dominant = 0.0, np.zeros(3)
    if axes:
        a = np.asarray(axes)
        eigenvalues, eigenvectors = np.linalg.eigh(a.T @ a / len(a))
        spread, dominant = float(eigenvalues[1]), eigenvectors[:, 2]
        dominant = dominant * np.sign(dominant[np.argmax(np.abs(dominant))]) + 0.0  # sign-free, no -0.0
    return PoseDiversity(
        poses=len(rotations),
        max_pair_angle_deg=float(max(angles, default=0.0)),
        informative_pairs=len(axes),
        axis_spread=spread,
        dominant_axis_tool=(float(dominant[0]), float(dominant[1]), float(dominant[2])),
    )


def check_pose_diversity(
    T_base_tool: Sequence[Mat4], *, limits: DiversityLimits | None = None
) -> PoseDiversity:
    """Return the diversity of the set, or raise :class:`DegeneratePoseSetError` saying what poses to add."""
    limits = limits or DiversityLimits()
    d = pose_diversity(T_base_tool, min_pair_angle_deg=limits.min_pair_angle_deg)
    if d.poses < limits.min_poses:
        raise DegeneratePoseSetError(
            f"hand-eye calibration needs at least {limits.min_poses} poses that see the board, "
            f"got {d.poses}; "
            "add poses"
        )
    if d.informative_pairs < limits.min_informative_pairs:
        raise DegeneratePoseSetError(
            f"the poses differ too little in rotation (largest relative rotation "
            f"{d.max_pair_angle_deg:.1f} deg, "
            f"{d.informative_pairs} pairs at least {limits.min_pair_angle_deg:g} deg apart, need "
            f"{limits.min_informative_pairs}); add poses that tilt the camera by 15-30 deg toward the board "
            "from different sides and roll it about its optical axis"
        )
    if d.axis_spread < limits.min_axis_spread:
        axis = ", ".join(f"{v:+.2f}" for v in d.dominant_axis_tool)
        raise DegeneratePoseSetError(
            f"the poses rotate about nearly one axis (tool-frame axis [{axis}], spread {d.axis_spread:.3f} < "
            f"{limits.min_axis_spread}); add poses rotated about axes perpendicular to it, e.g. tilt the "
            "camera toward the board from the other sides"
        )
    return d
