"""Velocity-field next-best view, V-NBV (paper §IV-C, Eq. 5–7, field superposition, Fig. 3).

For every occluder point p_oc (centre and 8 corners of every High occluder) and target centre p*:

- ``e = (p* - p_oc) / ||p* - p_oc||`` and ``r = (x - s) / ||x - s||`` (Eq. 5; on the sphere
  ``||x - s|| = R_s``);
- ``tangent = normalize(e - (e·r) r)`` (Eq. 6): the direction in the sphere's tangent plane at x that
  best follows e;
- ``β = arccos(e · (x - p_oc) / ||x - p_oc||) / π`` (Eq. 7): 1 when the camera looks at the target
  across the occluder, 0 when the occluder lies straight behind the target;
- ``ẋ = Σ β · tangent`` over all occluder points (superposition).

Below ``min_elevation_rad`` (45°) the component of ẋ along the "up" meridian is dropped when it points
down (Fig. 3 caption), applied to the summed field as in the public code. The stagnation point
(‖ẋ‖ ≈ 0) is the next-best view.

The occluder-side trap, and our remedy (:attr:`FieldParams.clamp_sinks`): the tangent of Eq. 6 flows
along the great circle toward the pole ``s + R_s e``. An occluder *higher* than the target makes e point
down; when e points more than 45° below the horizon, the shorter great circle from the camera's 45°
initial view on the occluder's side runs *under* the sphere, the truncation removes exactly that
downward component, and the camera stagnates where it started, looking across the occluder (β ≈ 1).
The corners of a tall box next to the target do this routinely. With ``clamp_sinks`` the tangent of
each point aims at e with its elevation raised to ``min_elevation_rad`` (β keeps the true e), so the
flow goes over the top to the reachable view behind the target; great circles between points of the
45° cap stay in the cap, so the truncation then only acts on starts below 45°.

Degenerate cases: an occluder point that coincides with the target has no direction e and is dropped;
where ``e ∥ r`` the tangent is undefined: with ``e·r > 0`` the camera is at that point's sink and it
contributes nothing, with ``e·r < 0`` (the camera looks straight across the occluder point at the
target, an unstable equilibrium) it contributes the "up" meridian so the camera leaves over the top.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from visograsp_bt.core.transforms import Vec3
from visograsp_bt.core.types import OrientedBox

_UP = np.array([0.0, 0.0, 1.0])
_TANGENT_EPS = 1e-9
"""Rejections (Eq. 6) shorter than this are treated as ``e ∥ r`` (tangent undefined)."""
TRUNCATION_BAND_RAD = 2e-3
"""The truncation also acts this far above ``min_elevation_rad`` (rad, ~0.6 mm at 0.3 m): a camera held
on the 45° circle (numerically, or by an arm within a fraction of a millimetre) must see the truncated
field, or its full downward field would make large steps that the elevation floor then cuts short."""
DEFAULT_RADIUS_M = 0.30
"""R_s of the public code (m)."""
COINCIDENT_EPS_M = 1e-6
"""An occluder point closer than this to the target centre has no direction e and is dropped (m)."""


@dataclass(frozen=True)
class Hemisphere:
    """The camera's constraint surface: a sphere around s, used above the horizontal plane through s.

    Attributes:
        center_world: sphere centre s (m). The public code uses the scene's point-cloud centre; the
            callers in this project pass the target's centre, so the camera-target distance stays R_s
            and the sink of the field of the occluder *centre* coincides with its β = 0 point.
        radius_m: R_s (m); public code 0.3.
        min_elevation_rad: below this elevation the field's downward component is truncated (45°).
    """

    center_world: Vec3
    radius_m: float = DEFAULT_RADIUS_M
    min_elevation_rad: float = np.pi / 4

    def project(self, x_world: ArrayLike) -> NDArray[np.float64]:
        """Closest point(s) on the sphere to ``x_world`` ((3,) or (K, 3))."""
        d = np.asarray(x_world, dtype=float) - self.center_world
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        return self.center_world + self.radius_m * d / np.maximum(n, _TANGENT_EPS)

    def elevation_rad(self, x_world: ArrayLike) -> NDArray[np.float64] | float:
        """Elevation of ``x_world`` above the horizontal plane through s (rad)."""
        d = np.asarray(x_world, dtype=float) - self.center_world
        return np.arcsin(np.clip(d[..., 2] / np.maximum(np.linalg.norm(d, axis=-1), _TANGENT_EPS), -1.0, 1.0))

    def point(self, elevation_rad: float, azimuth_rad: float) -> Vec3:
        """The point of the sphere at an elevation and azimuth (azimuth 0 along world +x)."""
        ce = np.cos(elevation_rad)
        return self.center_world + self.radius_m * np.array(
            [ce * np.cos(azimuth_rad), ce * np.sin(azimuth_rad), np.sin(elevation_rad)]
        )


def occluder_points(boxes: Sequence[OrientedBox]) -> NDArray[np.float64]:
    """Occluder points of V-NBV: the centre and the 8 corners of every box, (9 M, 3) world frame."""
    if not boxes:
        return np.zeros((0, 3))
    return np.vstack([np.vstack([np.asarray(b.center_world, dtype=float)[None], b.corners()]) for b in boxes])


def up_meridian(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit tangent toward higher elevation at unit radial directions r (K, 3); zero at the poles."""
    u = _UP - r[..., 2:3] * r
    return u / np.maximum(np.sqrt((u * u).sum(axis=-1, keepdims=True)), _TANGENT_EPS)


@dataclass(frozen=True)
class FieldParams:
    """Tuning of the field's use.

    Attributes:
        stagnation_speed: stagnation threshold on the *normalised* field magnitude
            ``||ẋ|| / M`` (M = number of occluder points; each term has magnitude ≤ 1, so the ratio
            lies in [0, 1] whatever the number of occluders). The public code uses ``||ẋ|| < 0.01``
            unnormalised with 9 points per occluder; 0.01 normalised stops within about 2-4° of
            the stagnation point in the test layouts.
        clamp_sinks: aim each tangent at e raised to the truncation elevation (module docstring,
            "occluder-side trap"); False gives the paper's and the public code's field exactly.
        sink_smoothing_rad: within this angle of a point's sink its unit tangent (Eq. 6) fades
            linearly to zero instead of flipping direction across the sink. At the sink β is not 0
            in general (it is only for the occluder centre with s = p* and no clamping), so the
            normalised field is discontinuous there and a camera chatters around it; 0 disables.
    """

    stagnation_speed: float = 0.01
    clamp_sinks: bool = True
    sink_smoothing_rad: float = np.radians(10.0)


@dataclass(frozen=True)
class VelocityField:
    """The V-NBV field of one target and a set of occluder points; query it with :meth:`velocity`.

    Attributes:
        target_world: p*, the target's centre (m).
        points_world: (M, 3) occluder points p_oc (coincident ones already dropped).
        sphere: the constraint hemisphere.
        params: stagnation threshold.
        directions: (M, 3) unit e of each occluder point (Eq. 5), precomputed.
        tangent_targets: (M, 3) unit directions the tangents of Eq. 6 aim at: e, or e raised to the
            truncation elevation when ``params.clamp_sinks``.
    """

    target_world: Vec3
    points_world: NDArray[np.float64]
    sphere: Hemisphere
    params: FieldParams = FieldParams()
    directions: NDArray[np.float64] = field(init=False, repr=False)
    tangent_targets: NDArray[np.float64] = field(init=False, repr=False)
    _p_dot_e: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _sin_min_elevation: float = field(init=False, repr=False, compare=False)
    _sink_radius: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        target = np.asarray(self.target_world, dtype=float)
        pts = np.asarray(self.points_world, dtype=float).reshape(-1, 3)
        diff = target - pts
        dist = np.linalg.norm(diff, axis=1)
        keep = dist > COINCIDENT_EPS_M
        object.__setattr__(self, "target_world", target)
        object.__setattr__(self, "points_world", pts[keep])
        object.__setattr__(self, "directions", diff[keep] / dist[keep, None])
        object.__setattr__(self, "tangent_targets", self._aim(self.directions))
        object.__setattr__(self, "_p_dot_e", np.einsum("mi,mi->m", self.points_world, self.directions))
        object.__setattr__(self, "_sink_radius", float(np.sin(self.params.sink_smoothing_rad)))
        object.__setattr__(
            self, "_sin_min_elevation", float(np.sin(self.sphere.min_elevation_rad + TRUNCATION_BAND_RAD))
        )

    def _aim(self, e: NDArray[np.float64]) -> NDArray[np.float64]:
        floor = self.sphere.min_elevation_rad
        if not self.params.clamp_sinks or e.size == 0:
            return e.copy()
        el = np.arcsin(np.clip(e[:, 2], -1.0, 1.0))
        az = np.arctan2(e[:, 1], e[:, 0])
        raised = np.column_stack(
            [np.cos(floor) * np.cos(az), np.cos(floor) * np.sin(az), np.full(len(e), np.sin(floor))]
        )
        return np.where((el < floor)[:, None], raised, e)

    @staticmethod
    def from_boxes(
        target_world: ArrayLike,
        occluders: Sequence[OrientedBox],
        sphere: Hemisphere,
        *,
        params: FieldParams = FieldParams(),
    ) -> VelocityField:
        """The field of the centre + 8 corners of every occluder box."""
        return VelocityField(
            np.asarray(target_world, dtype=float), occluder_points(occluders), sphere, params
        )

    @property
    def num_points(self) -> int:
        """M, the number of occluder points in the superposition."""
        return int(self.points_world.shape[0])

    def strength(self, x_world: ArrayLike) -> NDArray[np.float64]:
        """β of every occluder point at every query point, (K, M) (Eq. 7)."""
        X = np.atleast_2d(np.asarray(x_world, dtype=float))
        d = X[:, None, :] - self.points_world[None, :, :]
        cos = np.einsum("kmi,mi->km", d, self.directions) / np.maximum(
            np.linalg.norm(d, axis=2), _TANGENT_EPS
        )
        return np.arccos(np.clip(cos, -1.0, 1.0)) / np.pi

    def velocity_batch(self, x_world: ArrayLike) -> NDArray[np.float64]:
        """ẋ = Σ β · tangent at K query points (K, 3), with the 45° truncation (unitless, ≤ M).

        Computed as ``Σ (β / ||rej||) · rej`` (Eq. 6–7 without materialising the unit tangents).

        Args:
            x_world: (K, 3) camera positions (only their directions from s matter for the tangents).

        Returns:
            (K, 3) field vectors, tangent to the sphere.
        """
        X = np.asarray(x_world, dtype=float).reshape(-1, 3)
        E = self.directions
        A = self.tangent_targets
        rel = X - self.sphere.center_world
        r = rel / np.maximum(np.sqrt((rel * rel).sum(axis=1, keepdims=True)), _TANGENT_EPS)
        er = r @ A.T
        rej_sq = 1.0 - er * er
        d = X[:, None, :] - self.points_world
        cos = (X @ E.T - self._p_dot_e) / np.maximum(np.sqrt((d * d).sum(axis=2)), _TANGENT_EPS)
        beta = np.arccos(np.clip(cos, -1.0, 1.0)) * (1.0 / np.pi)
        defined = rej_sq > _TANGENT_EPS**2
        norm = np.sqrt(np.maximum(rej_sq, _TANGENT_EPS**2))
        # Near a point's sink (a·r > 0, rejection shorter than sin(sink_smoothing_rad)) the tangent
        # fades linearly instead of being normalised: Eq. 6 is discontinuous there.
        w = beta * defined / np.where(er > 0.0, np.maximum(norm, self._sink_radius), norm)
        # Σ w (a - (a·r) r) = w A - (Σ w a·r) r, with a the tangent target (e unless clamped)
        v = w @ A - (w * er).sum(axis=1, keepdims=True) * r
        up = up_meridian(r)
        if not defined.all():
            v += (beta * (~defined & (er < 0.0))).sum(axis=1, keepdims=True) * up
        vu = (v * up).sum(axis=1, keepdims=True)
        v -= np.minimum(vu, 0.0) * (r[:, 2:3] <= self._sin_min_elevation) * up
        return v

    def velocity(self, x_world: ArrayLike) -> Vec3:
        """ẋ at one camera position (3,); see :meth:`velocity_batch`."""
        return self.velocity_batch(x_world)[0]

    def normalized_speed(self, x_world: ArrayLike) -> float:
        """``||ẋ|| / M`` in [0, 1]; 0 when there are no occluder points."""
        if self.num_points == 0:
            return 0.0
        return float(np.linalg.norm(self.velocity(x_world)) / self.num_points)
