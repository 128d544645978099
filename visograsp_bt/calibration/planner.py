"""Camera views for hand-eye calibration: well-spread orientations that all look at the board.

Views lie on a band of a sphere about the board centre: the angle between the line of sight and the
board normal (tilt), the direction of that tilt around the normal (azimuth, a sector centred on the
side the first view came from, which the arm can reach), the camera roll about its optical axis and
the distance vary together. Azimuth is stratified in order (consecutive views are neighbours, so the
arm moves little between them); tilt, roll and distance follow Halton sequences in bases 2, 3 and 5 with
a seeded shift, so neighbouring views differ in every rotation axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from visograsp_bt.core.transforms import Mat4, look_at, make_transform, normalize, rpy_deg_to_matrix


@dataclass(frozen=True)
class ViewPlanSettings:
    """Where calibration views may be.

    Attributes:
        distance_m: range of camera distances to the board centre (m); the board must fill a good part
            of the image and stay in focus.
        tilt_deg: range of angles between the line of sight and the board normal (deg); beyond about
            50 deg the corners blur into ellipses and detection gets unreliable.
        azimuth_span_deg: width of the sector of tilt directions around the first view's side (deg).
        roll_deg: largest camera roll about its optical axis either way (deg).

    """

    distance_m: tuple[float, float] = (0.35, 0.5)
    tilt_deg: tuple[float, float] = (15.0, 40.0)
    azimuth_span_deg: float = 200.0
    roll_deg: float = 35.0


def halton(index: int, base: int) -> float:
    """Return the ``index``-th element (from 1) of the van der Corput sequence in ``base``, in [0, 1)."""
    f, r, i = 1.0, 0.0, index
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def plan_board_views(
    T_base_board: Mat4,
    center_board: ArrayLike,
    reference_direction_base: ArrayLike,
    count: int,
    *,
    seed: int,
    settings: ViewPlanSettings | None = None,
) -> list[Mat4]:
    """``count`` camera poses looking at the board centre, in visiting order.

    Args:
        T_base_board: board pose (OpenCV board frame: z into the board).
        center_board: the point to look at, in the board frame (m).
        reference_direction_base: a direction from the board toward where the camera may be (the first
            view's position minus the board centre; only its part along the board plane is used).
        count: number of views.
        seed: shifts the tilt, roll and distance sequences.
        settings: the band of allowed views.

    Returns:
        ``T_base_camera`` of each view (optical frame: z toward the board centre).

    """
    settings = settings or ViewPlanSettings()
    normal = -T_base_board[:3, 2]  # the side the board faces
    center = T_base_board[:3, :3] @ np.asarray(center_board, dtype=float) + T_base_board[:3, 3]
    ref = np.asarray(reference_direction_base, dtype=float)
    ref = ref - normal * float(ref @ normal)
    if np.linalg.norm(ref) < 1e-6:
        ref = T_base_board[:3, 0]
    u = normalize(ref)
    v = np.cross(normal, u)
    shift = np.random.default_rng(seed).random(3)
    views = []
    for k in range(count):
        az = np.radians(settings.azimuth_span_deg * ((k + 0.5) / count - 0.5))
        h_tilt, h_roll, h_dist = ((halton(k + 1, b) + s) % 1.0 for b, s in zip((2, 3, 5), shift, strict=True))
        # Equal-area spacing of the tilt over its band: cos(tilt) uniform.
        c0, c1 = np.cos(np.radians(settings.tilt_deg))
        tilt = np.arccos(c0 + (c1 - c0) * h_tilt)
        distance = settings.distance_m[0] + (settings.distance_m[1] - settings.distance_m[0]) * h_dist
        radial = np.cos(az) * u + np.sin(az) * v
        eye = center + distance * (np.sin(tilt) * radial + np.cos(tilt) * normal)
        T_base_camera = look_at(eye, center, up_world=-radial)
        roll = settings.roll_deg * (2.0 * h_roll - 1.0)
        views.append(T_base_camera @ make_transform(rpy_deg_to_matrix([0.0, 0.0, roll])))
    return views
