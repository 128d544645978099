"""The geometric generator's speed-ups keep its output: grasps on fixed synthetic frames match a golden file.

``tests/data/geometric_golden.npz`` holds the grasps that the generator of commit 9f3130e (before the
speed work of issue #18) produced on :func:`golden_frames`; every later version must give the same
grasps (same count and order, bins identical, values to 1e-12). Regenerate only when the generator's
*results* are meant to change, in the commit that changes them:
``python -m tests.test_geometric_generator_golden tests/data/geometric_golden.npz``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from visograsp_bt.core.types import CameraIntrinsics, GraspSet, RGBDFrame
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.grasping.synthetic import Box, Cup, Cylinder, Primitive, Sphere, render_depth

GOLDEN = Path(__file__).parent / "data" / "geometric_golden.npz"
FIELDS = ("contacts", "baseline_mu", "kappa", "approach_scores", "widths", "quality")
CLUTTER: list[Primitive] = [
    Box((0.0, 0.0), (0.05, 0.07, 0.06), yaw_rad=np.pi / 4),
    Box((0.09, -0.05), (0.12, 0.04, 0.03), yaw_rad=0.3),
    Cylinder((-0.08, 0.02), 0.033, 0.11),
    Sphere((0.03, 0.09), 0.035),
    Cup((-0.04, -0.09), 0.04, 0.08),
]
VIEWS = [(45.0, 180.0), (60.0, 120.0), (80.0, 200.0), (35.0, 260.0)]
"""(elevation, azimuth) in degrees of the camera around the clutter, 0.45 m away."""


def golden_frames() -> list[RGBDFrame]:
    """The fixed frames: the clutter at 320x240 from each of :data:`VIEWS`."""
    intrinsics = CameraIntrinsics.femto_mega(320, 240)
    return [
        render_depth(CLUTTER, intrinsics, view_on_sphere([0.0, 0.0, 0.03], 0.45, el, az)) for el, az in VIEWS
    ]


def _flatten(grasps: list[GraspSet]) -> dict[str, np.ndarray]:
    return {f"{i}_{f}": getattr(g, f) for i, g in enumerate(grasps) for f in FIELDS}


def test_grasps_on_the_golden_frames_are_unchanged() -> None:
    golden = np.load(GOLDEN)
    generator = GeometricGraspGenerator()
    for i, frame in enumerate(golden_frames()):
        grasps = generator.generate(frame)
        assert len(grasps) == len(golden[f"{i}_kappa"]) > 20, f"frame {i}"
        for f in FIELDS:
            expected = golden[f"{i}_{f}"]
            if f == "approach_scores":
                np.testing.assert_array_equal(getattr(grasps, f), expected, err_msg=f"frame {i} {f}")
            else:
                np.testing.assert_allclose(
                    getattr(grasps, f), expected, rtol=0, atol=1e-12, err_msg=f"{i} {f}"
                )


if __name__ == "__main__":
    out = Path(sys.argv[1])
    np.savez_compressed(
        out, allow_pickle=False, **_flatten([GeometricGraspGenerator().generate(f) for f in golden_frames()])
    )
    print(f"wrote {out}")
