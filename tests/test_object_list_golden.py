"""O' speed-ups keep its output: integrating fixed views of a clutter matches a golden file.

``tests/data/object_list_golden.npz`` holds what :class:`ObjectList` of commit 9f3130e (before the speed
work of issue #18) made of :func:`golden_views` (per-view merge results, the final objects with labels,
view counts, boxes and a sample of the points, and the fused duplicates); every later version must
reproduce it (ids, labels and counts equal, geometry to 1e-12). Regenerate only when O''s *results* are
meant to change, in the commit that changes them:
``python tests/test_object_list_golden.py tests/data/object_list_golden.npz``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from synthetic_rgbd import Prim, render

from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.perception.interfaces import ObjectDescription
from visograsp_bt.perception.lifting import LiftingParams, lift_mask
from visograsp_bt.perception.object_list import ObjectList, Observation

GOLDEN = Path(__file__).parent / "data" / "object_list_golden.npz"
INTR = CameraIntrinsics.femto_mega(320, 240)
CLUTTER = [
    Prim("jello box", (200, 30, 30), (0.0, 0.0, 0.0), (0.10, 0.07, 0.05), yaw_rad=0.3),
    Prim("pringles can", (20, 160, 20), (0.12, 0.02, 0.0), radius=0.037, size=(0, 0, 0.2)),
    Prim("cup", (0, 0, 255), (-0.1, 0.1, 0.0), radius=0.04, size=(0, 0, 0.1)),
    Prim("sugar box", (230, 230, 30), (0.02, -0.12, 0.0), (0.09, 0.04, 0.17), yaw_rad=-0.4),
    Prim("tea box", (120, 60, 20), (0.075, -0.12, 0.0), (0.06, 0.05, 0.08), yaw_rad=-0.4),
    Prim("baseball", (240, 240, 240), (-0.12, -0.05, 0.0), radius=0.036, size=(0, 0, 0.072)),
    Prim("sponge", (240, 200, 0), (0.0, 0.11, 0.0), (0.09, 0.06, 0.03), yaw_rad=1.0),
]
# (elevation, azimuth) of each view, and the labels a confused detector gives in some views: only the
# geometry (a strong overlap) can merge those.
VIEWS: list[tuple[float, float, dict[str, str]]] = [
    (45.0, 180.0, {}),
    (35.0, 130.0, {"pringles can": "green bottle"}),
    (60.0, 230.0, {"jello box": "toy car", "cup": "blue mug"}),
    (80.0, 0.0, {"sponge": "jello box"}),
    (30.0, 300.0, {"tea box": "lemon"}),
    (50.0, 60.0, {"sugar box": "tea box", "baseball": "orange"}),
]


def golden_views() -> list[list[Observation]]:
    """The observations of each view: every instance with enough pixels, lifted, with its view's label."""
    views = []
    for seq, (elevation, azimuth, labels) in enumerate(VIEWS):
        T = view_on_sphere((0.0, 0.0, 0.05), 0.5, elevation, azimuth)
        frame, seg = render(CLUTTER, INTR, T, seq=seq)
        observations = []
        for i, prim in enumerate(CLUTTER):
            mask = seg.instance_ids == i
            if mask.sum() < 30:
                continue
            points = lift_mask(mask, frame.depth_m, INTR, T, params=LiftingParams())
            if len(points) >= LiftingParams().min_points:
                label = labels.get(prim.label, prim.label)
                observations.append(Observation(ObjectDescription(label), points, 0.9, int(mask.sum())))
        views.append(observations)
    return views


def integrate_all() -> dict[str, np.ndarray]:
    """Integrate :func:`golden_views` into a fresh O'; everything it then holds, as arrays."""
    objects = ObjectList()
    results = []
    for k, observations in enumerate(golden_views()):
        results += [(k, r.object_id, int(r.merged)) for r in objects.integrate(observations, float(k))]
    out: dict[str, np.ndarray] = {
        "results": np.array(results, dtype=np.int64),
        "absorbed": np.array(sorted(objects.absorbed.items()), dtype=np.int64).reshape(-1, 2),
        "ids": np.array([o.object_id for o in objects.objects()], dtype=np.int64),
        "labels": np.array([f"{o.label}|{o.color}|{o.pattern}" for o in objects.objects()]),
        "n_views": np.array([o.n_views for o in objects.objects()], dtype=np.int64),
    }
    for o in objects.objects():
        out[f"box_{o.object_id}"] = np.concatenate(
            [o.box.center_world, o.box.R_world_box.ravel(), o.box.extent_m]
        )
        # Every 16th accumulated point and the mean of all (the whole arrays would make a large file).
        out[f"points_{o.object_id}"] = np.vstack([o.points_world[::16], o.points_world.mean(axis=0)])
    return out


def test_the_object_list_of_the_golden_views_is_unchanged() -> None:
    golden = np.load(GOLDEN)
    now = integrate_all()
    assert sorted(now) == sorted(golden.files)
    assert len(golden["ids"]) >= 5
    for key in ("results", "absorbed", "ids", "labels", "n_views"):
        np.testing.assert_array_equal(now[key], golden[key], err_msg=key)
    for key in golden.files:
        if key.startswith(("box_", "points_")):
            np.testing.assert_allclose(now[key], golden[key], rtol=0, atol=1e-12, err_msg=key)


if __name__ == "__main__":
    target = Path(sys.argv[1])
    np.savez_compressed(target, allow_pickle=False, **integrate_all())
    print(f"wrote {target}")
