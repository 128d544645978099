"""Properties of the V-NBV velocity field (paper §IV-C, Eq. 5-7, superposition, Fig. 3 truncation)."""

from __future__ import annotations

import numpy as np

from visograsp_bt.core.types import OrientedBox
from visograsp_bt.planning.velocity_field import (
    FieldParams,
    Hemisphere,
    VelocityField,
    occluder_points,
    up_meridian,
)
from visograsp_bt.planning.view_motion import follow_field

TARGET = np.array([0.0, 0.0, 0.03])
NO_TRUNCATION = Hemisphere(TARGET, min_elevation_rad=-np.pi / 2)
HEMI = Hemisphere(TARGET)
TALL = OrientedBox(np.array([-0.08, 0.0, 0.1]), np.eye(3), np.array([0.04, 0.12, 0.2]))


def sphere_grid(sphere: Hemisphere, min_el_deg: float = 0.0, n_el: int = 7, n_az: int = 24) -> np.ndarray:
    return np.array(
        [
            sphere.point(np.radians(el), np.radians(az))
            for el in np.linspace(min_el_deg, 88.0, n_el)
            for az in np.arange(n_az) * 360.0 / n_az
        ]
    )


def test_occluder_points_are_centre_and_corners() -> None:
    pts = occluder_points([TALL, TALL])
    assert pts.shape == (18, 3)
    assert np.allclose(pts[0], TALL.center_world)
    assert np.allclose(pts[1:9], TALL.corners())


def test_beta_is_one_on_the_occluder_side_and_zero_at_the_stagnation_point() -> None:
    p_oc = np.array([-0.06, 0.02, 0.0])  # below-left of the target: e points up, no truncation involved
    field = VelocityField(TARGET, p_oc[None], NO_TRUNCATION)
    e = field.directions[0]
    occluded_view = TARGET - NO_TRUNCATION.radius_m * e  # looks at the target across the occluder
    best_view = TARGET + NO_TRUNCATION.radius_m * e  # the occluder lies straight behind the target
    assert np.isclose(field.strength(occluded_view)[0, 0], 1.0)
    assert np.isclose(field.strength(best_view)[0, 0], 0.0, atol=1e-6)
    assert np.linalg.norm(field.velocity(best_view)) < 1e-6
    # Integrating from next to the occluded view decreases beta monotonically down to ~0.
    start = NO_TRUNCATION.project(occluded_view + np.array([0.0, 0.01, 0.0]))
    path = follow_field(field, start)
    beta = field.strength(path.positions_world)[:, 0]
    assert path.reached_stagnation
    assert beta[0] > 0.95 and beta[-1] < 0.03
    assert np.all(np.diff(beta) < 1e-9)
    # |v| ~ beta * theta / sin(10 deg) near the sink: |v| < 0.01 stops within ~4 deg (~22 mm at 0.3 m).
    assert np.linalg.norm(path.positions_world[-1] - best_view) < 0.025


def test_field_is_tangent_to_the_sphere_everywhere() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    X = sphere_grid(HEMI)
    V = field.velocity_batch(X)
    r = (X - TARGET) / HEMI.radius_m
    assert np.abs(np.einsum("ki,ki->k", V, r)).max() < 1e-9
    assert np.linalg.norm(V, axis=1).max() <= field.num_points + 1e-9


def test_batch_and_single_queries_agree() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    X = sphere_grid(HEMI, n_el=3, n_az=8)
    assert np.allclose(field.velocity_batch(X), np.array([field.velocity(x) for x in X]))


def test_truncation_never_points_down_below_45_degrees_and_never_moves_below() -> None:
    field = VelocityField.from_boxes(TARGET, [TALL], HEMI)
    X = sphere_grid(HEMI, min_el_deg=1.0)
    V = field.velocity_batch(X)
    r = (X - TARGET) / HEMI.radius_m
    low = np.degrees(np.arcsin(r[:, 2])) <= 45.0
    assert (np.einsum("ki,ki->k", V, up_meridian(r))[low] >= -1e-12).all()
    untruncated = VelocityField.from_boxes(TARGET, [TALL], NO_TRUNCATION).velocity_batch(X)
    assert (np.einsum("ki,ki->k", untruncated, up_meridian(r))[low] < -1e-3).any()  # truncation matters here
    for x0 in sphere_grid(HEMI, min_el_deg=45.0, n_el=4, n_az=12):
        path = follow_field(field, x0)
        assert np.degrees(HEMI.elevation_rad(path.positions_world)).min() >= 45.0 - 1e-9


def test_superposition_of_two_symmetric_occluders() -> None:
    left = OrientedBox(np.array([-0.06, 0.07, 0.1]), np.eye(3), np.array([0.04, 0.04, 0.2]))
    right = OrientedBox(np.array([-0.06, -0.07, 0.1]), np.eye(3), np.array([0.04, 0.04, 0.2]))
    both = VelocityField.from_boxes(TARGET, [left, right], NO_TRUNCATION)
    one = VelocityField.from_boxes(TARGET, [left], NO_TRUNCATION)
    other = VelocityField.from_boxes(TARGET, [right], NO_TRUNCATION)
    X = sphere_grid(NO_TRUNCATION, n_el=4, n_az=12)
    assert np.allclose(both.velocity_batch(X), one.velocity_batch(X) + other.velocity_batch(X))
    # Mirror symmetry y -> -y: the field in the plane y = 0 has no y component, and a start on that
    # plane stays on it up to the stagnation point (truncated hemisphere).
    plane = X[np.abs(X[:, 1]) < 1e-12]
    assert np.abs(both.velocity_batch(plane)[:, 1]).max() < 1e-9
    sym = VelocityField.from_boxes(TARGET, [left, right], HEMI)
    path = follow_field(sym, HEMI.point(np.radians(45.0), np.pi))
    assert path.reached_stagnation
    assert np.abs(path.positions_world[:, 1]).max() < 1e-9
    assert path.positions_world[-1][0] > 0.0  # ends on the far side from the occluders


def test_degenerate_points_coincident_source_and_sink() -> None:
    field = VelocityField(TARGET, np.vstack([TARGET, TARGET + [0.0, 0.0, -0.05]]), NO_TRUNCATION)
    assert field.num_points == 1  # the point at the target itself has no direction and is dropped
    sink = TARGET + NO_TRUNCATION.radius_m * np.array([0.0, 0.0, 1.0])  # e = +z, r = +z
    assert np.linalg.norm(field.velocity(sink)) < 1e-12
    source = TARGET - NO_TRUNCATION.radius_m * np.array([0.0, 0.0, 1.0])  # r = -e: tangent undefined
    assert np.isfinite(field.velocity(source)).all()
    side_field = VelocityField(TARGET, (TARGET + [-0.05, 0.0, 0.0])[None], NO_TRUNCATION)
    source_side = TARGET + NO_TRUNCATION.radius_m * np.array([-1.0, 0.0, 0.0])
    v = side_field.velocity(source_side)
    assert np.allclose(v, [0.0, 0.0, 1.0])  # leaves the unstable point upward with beta = 1
    assert VelocityField(TARGET, np.zeros((0, 3)), HEMI).normalized_speed(source_side) == 0.0


def test_occluder_side_trap_of_the_paper_field_and_the_clamped_sinks() -> None:
    # A tall box right in front of the target: its top corners' e point more than 45 deg down.
    front = OrientedBox(np.array([-0.06, 0.0, 0.12]), np.eye(3), np.array([0.03, 0.1, 0.24]))
    start = HEMI.point(np.radians(45.0), np.pi)  # the initial view, looking across the box
    paper = VelocityField.from_boxes(TARGET, [front], HEMI, params=FieldParams(clamp_sinks=False))
    trapped = follow_field(paper, start)
    assert trapped.reached_stagnation and len(trapped.steps) == 1  # stagnates where it started
    assert paper.strength(start).mean() > 0.5  # ... on the occluder's side
    clamped = VelocityField.from_boxes(TARGET, [front], HEMI)
    escaped = follow_field(clamped, start)
    assert escaped.reached_stagnation
    end = escaped.positions_world[-1]
    assert end[0] > TARGET[0] + 0.1  # behind the target, seen from the occluder
    assert clamped.strength(end).mean() < 0.5


def test_field_fades_continuously_at_a_raised_sink() -> None:
    p_oc = TARGET + np.array([-0.05, 0.0, 0.0866])  # e points 60 deg down: its sink is raised to 45 deg
    field = VelocityField(TARGET, p_oc[None], HEMI)
    sink = HEMI.point(np.radians(45.0), 0.0)
    assert field.strength(sink)[0, 0] > 0.05  # beta is not 0 there: plain Eq. 6 would flip by beta
    for d_az in (-0.02, 0.02):
        near = HEMI.point(np.radians(45.0), d_az)
        assert np.linalg.norm(field.velocity(near)) < 0.2 * field.strength(near)[0, 0]
    unsmoothed = VelocityField(TARGET, p_oc[None], HEMI, FieldParams(sink_smoothing_rad=0.0))
    near = HEMI.point(np.radians(45.0), 0.02)
    assert np.isclose(np.linalg.norm(unsmoothed.velocity(near)), unsmoothed.strength(near)[0, 0], rtol=0.05)
    path = follow_field(field, HEMI.point(np.radians(45.0), np.pi * 0.8))
    assert path.reached_stagnation and np.linalg.norm(path.positions_world[-1] - sink) < 0.03
