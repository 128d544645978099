"""Camera viewpoints on a sphere around a point of interest (paper §IV-C, §V "Init view", "Top-down")."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from visograsp_bt.core.transforms import Mat4, look_at

INITIAL_ELEVATION_DEG = 45.0
"""Elevation of the paper's initial view (and of the *Init view* ablation)."""

INITIAL_AZIMUTH_DEG = 180.0
"""Azimuth of the initial view: from the robot's side of the table (the robot base stands at -x)."""

TOP_DOWN_ELEVATION_DEG = 89.0
"""Elevation used for the *Top-down* ablation (exactly 90 deg makes the image 'up' direction undefined)."""


def view_on_sphere(
    center_world: ArrayLike, radius_m: float, elevation_deg: float, azimuth_deg: float
) -> Mat4:
    """Camera pose on a sphere, looking at its centre.

    Args:
        center_world: sphere centre s (m), world frame.
        radius_m: sphere radius R_s (m).
        elevation_deg: angle above the horizontal plane through s (deg).
        azimuth_deg: angle about world z, 0 along +x (deg).

    Returns:
        ``T_world_camera`` in the optical convention (z toward the centre, image up = world up).
    """
    c = np.asarray(center_world, dtype=float)
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    eye = c + radius_m * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return look_at(eye, c)
