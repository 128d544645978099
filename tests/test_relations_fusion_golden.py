"""Speed-ups of the spatial relations and of grasp attribution keep their outputs (issue #18).

``tests/data/relations_fusion_golden.npz`` holds what :func:`compute_relations` and
:meth:`GraspBuffer.attribute` of commit 8075c4d (before their speed work) made of fixed inputs: the boxes
of the O' that :func:`golden_views` integrates, and seeded random box sets (tilted, stacked, touching,
parallel-edged, duplicated); grasps sampled around that O''s points, attributed to its objects (one of
them without points, so its box decides). Every later version must reproduce them exactly. Regenerate
only when the *results* are meant to change, in the commit that changes them:
``python tests/test_relations_fusion_golden.py tests/data/relations_fusion_golden.npz``.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from test_object_list_golden import golden_views

from visograsp_bt.core.transforms import rpy_deg_to_matrix
from visograsp_bt.core.types import GraspSet, OrientedBox, SceneObject
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.perception.object_list import ObjectList
from visograsp_bt.planning.relations import RelationParams, compute_relations

GOLDEN = Path(__file__).parent / "data" / "relations_fusion_golden.npz"
BINS = 8


def golden_objects() -> list[SceneObject]:
    """The O' of the object-list golden views."""
    objects = ObjectList()
    for k, observations in enumerate(golden_views()):
        objects.integrate(observations, float(k))
    return objects.objects()


def random_boxes(rng: np.random.Generator, n: int) -> list[OrientedBox]:
    """``n`` boxes in a 0.3 m cube; some axis-aligned (parallel edges), some stacked, some duplicated."""
    boxes: list[OrientedBox] = []
    for k in range(n):
        if k > 0 and rng.random() < 0.15:
            boxes.append(boxes[int(rng.integers(k))])
            continue
        extent = rng.uniform(0.02, 0.15, 3)
        if rng.random() < 0.3:
            R = np.eye(3)
        elif rng.random() < 0.5:
            R = rpy_deg_to_matrix([0.0, 0.0, float(rng.uniform(-180.0, 180.0))])
        else:
            R = rpy_deg_to_matrix(rng.uniform(-180.0, 180.0, 3))
        center = rng.uniform(-0.15, 0.15, 3)
        if k > 0 and rng.random() < 0.3:
            below = boxes[int(rng.integers(k))]
            center = np.asarray(below.center_world) + np.array(
                [*rng.uniform(-0.03, 0.03, 2), below.max_z - below.min_z + rng.uniform(-0.05, 0.03)]
            )
        boxes.append(OrientedBox(center, R, extent))
    return boxes


def box_sets() -> list[list[OrientedBox]]:
    """The O' boxes, and random sets of 1 to 30 boxes."""
    rng = np.random.default_rng(18)
    return [[o.box for o in golden_objects()]] + [random_boxes(rng, n) for n in (1, 2, 3, 5, 8, 12, 20, 30)]


def attribution_case() -> tuple[GraspBuffer, list[SceneObject]]:
    """A buffer of grasps around O''s points (some far from all) and O' with one object's points dropped."""
    rng = np.random.default_rng(7)
    objects = golden_objects()
    objects[2] = replace(objects[2], points_world=np.zeros((0, 3)))
    cloud = np.vstack([o.points_world for o in objects if len(o.points_world)] + [objects[2].box.corners()])
    buffer = GraspBuffer(BINS)
    for view in range(4):
        n = 300
        contacts = cloud[rng.integers(len(cloud), size=n)] + rng.normal(0.0, 0.012, (n, 3))
        mu = rng.normal(size=(n, 3))
        mu /= np.linalg.norm(mu, axis=1, keepdims=True)
        new = GraspSet(
            contacts,
            mu,
            rng.uniform(1.0, 50.0, n),
            rng.uniform(0.05, 1.0, (n, BINS)),
            rng.uniform(0.01, 0.08, n),
            rng.uniform(0.0, 1.0, n),
        )
        buffer.update(new, float(view))
    return buffer, objects


def attributed(buffer: GraspBuffer, objects: list[SceneObject]) -> np.ndarray:
    """(N,) object id of every buffered grasp after :meth:`GraspBuffer.attribute` (-1: none)."""
    buffer.attribute(objects)
    ids = np.full(len(buffer), -1, dtype=np.int64)
    for o in objects:
        ids[buffer.ranked_indices(o.object_id)] = o.object_id
    return ids


def compute_all() -> dict[str, np.ndarray]:
    """Relations of every box set (default and zero-margin parameters) and the attribution, as arrays."""
    out: dict[str, np.ndarray] = {}
    for s, boxes in enumerate(box_sets()):
        ids = list(range(100, 100 + len(boxes)))
        for tag, params in (("default", RelationParams()), ("tight", RelationParams(0.0, 0.02, 0.3, 0.03))):
            r = compute_relations(ids, boxes, params=params)
            out[f"{s}_{tag}_ids"] = np.array(r.ids, dtype=np.int64)
            out[f"{s}_{tag}_proximity"] = r.proximity
            out[f"{s}_{tag}_below"] = r.below
            out[f"{s}_{tag}_height"] = r.height_diff_m
    buffer, objects = attribution_case()
    out["attributed"] = attributed(buffer, objects)
    # The same buffer against a changed O' (one object gone, one moved by 5 mm): a cache must notice.
    moved = replace(objects[0], points_world=objects[0].points_world + 0.005)
    out["attributed_changed"] = attributed(buffer, [moved, *objects[2:]])
    # New grasps fused (the contact ends change), the original O' again.
    rng = np.random.default_rng(8)
    n = 200
    contacts = objects[1].points_world[rng.integers(len(objects[1].points_world), size=n)]
    mu = rng.normal(size=(n, 3))
    mu /= np.linalg.norm(mu, axis=1, keepdims=True)
    buffer.update(
        GraspSet(contacts, mu, np.full(n, 5.0), np.ones((n, BINS)), np.full(n, 0.04), np.full(n, 0.5)), 5.0
    )
    out["attributed_updated"] = attributed(buffer, objects)
    return out


def test_relations_and_attribution_of_fixed_inputs_are_unchanged() -> None:
    golden = np.load(GOLDEN)
    now = compute_all()
    assert sorted(now) == sorted(golden.files)
    assert golden["0_default_proximity"].any()
    assert sum(int(golden[k].sum()) for k in golden.files if k.endswith("_below")) >= 10
    assert (golden["attributed"] == -1).any() and (golden["attributed"] != -1).any()
    assert not np.array_equal(golden["attributed"], golden["attributed_changed"])
    assert len(golden["attributed_updated"]) > len(golden["attributed"])
    for key in golden.files:
        np.testing.assert_array_equal(now[key], golden[key], err_msg=key)
        assert now[key].dtype == golden[key].dtype, key


if __name__ == "__main__":
    target = Path(sys.argv[1])
    np.savez_compressed(target, allow_pickle=False, **compute_all())
    print(f"wrote {target}")
