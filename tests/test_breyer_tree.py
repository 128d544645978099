"""Breyer's baseline tree: the file loads; target box, grasps in it, stop rule; a short sim trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from behaviours.breyer import GenerateGraspsInBox, NbvSearchDone, TargetFromPrivilegedBox, axis_aligned
from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.types import GraspSet, OrientedBox
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.sim_trial_run import TrialOptions, privileged_target_boxes, run_trial
from visograsp_bt.scenes.schema import load_scene

TREE = Path(__file__).resolve().parents[1] / "trees" / "breyer_nbv.yaml"


def test_tree_loads_with_the_run_keys() -> None:
    tree = load_tree(TREE, provided_keys=("target_label", "view_center"))
    types = set(tree.node_types.values())
    assert {"IntegrateTsdf", "SelectNextBestView", "MoveToViewPose", "NbvSearchDone"} <= types
    assert {"ExecuteGrasp", "SelectGrasp", "ReleaseObject", "TargetFromPrivilegedBox"} <= types
    assert "UpdateObjectList" not in types  # no detector, no VLM: the target comes from its box
    py_trees.blackboard.Blackboard.clear()


def _writer(*keys: str) -> py_trees.blackboard.Client:
    client = py_trees.blackboard.Client(name="test")
    for key in keys:
        client.register_key(key=key, access=py_trees.common.Access.WRITE)
    return client


def test_target_box_is_axis_aligned_and_becomes_the_only_object() -> None:
    py_trees.blackboard.Blackboard.clear()
    yaw = np.radians(45.0)
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    box = OrientedBox(np.array([0.1, 0.0, 0.05]), R, np.array([0.1, 0.1, 0.1]))
    leaf = TargetFromPrivilegedBox("TargetBox")
    leaf.setup(privileged_target_boxes={"pringles can": box})
    _writer("target_label").target_label = "pringles can"
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS
    lower, upper = leaf.bb.get("target_box")
    assert np.allclose(upper - lower, [0.1 * np.sqrt(2.0), 0.1 * np.sqrt(2.0), 0.1])
    assert np.allclose((lower, upper), axis_aligned(box))
    objects = leaf.bb.get("objects")
    assert len(objects) == 1 and leaf.bb.get("current_target_id") == objects[0].object_id
    _writer("target_label").target_label = "red cup"
    leaf.tick_once()
    assert leaf.status == Status.FAILURE
    py_trees.blackboard.Blackboard.clear()


class _RoiGenerator:
    """Records the region of interest it is asked for and returns one grasp at its centre."""

    def __init__(self) -> None:
        self.roi: OrientedBox | None = None

    def generate(self, frame: object, *, roi: OrientedBox | None = None) -> GraspSet:
        self.roi = roi
        assert roi is not None
        c = np.asarray(roi.center_world)[None, :]
        return GraspSet(
            c, np.array([[1.0, 0.0, 0.0]]), np.ones(1), np.ones((1, 4)), np.full(1, 0.05), np.ones(1)
        )


def test_grasps_are_generated_inside_the_target_box_only() -> None:
    py_trees.blackboard.Blackboard.clear()
    generator = _RoiGenerator()
    leaf = GenerateGraspsInBox("Generate")
    leaf.setup(grasp_generator=generator)
    writer = _writer("frame", "target_box")
    writer.frame = object()
    lower, upper = np.array([-0.04, -0.04, 0.0]), np.array([0.04, 0.06, 0.2])
    writer.target_box = (lower, upper)
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS
    assert generator.roi is not None
    assert np.allclose(generator.roi.corners().min(axis=0), lower)
    assert np.allclose(generator.roi.corners().max(axis=0), upper)
    assert len(leaf.bb.get("frame_grasps")) == 1
    py_trees.blackboard.Blackboard.clear()


class _Frame:
    def __init__(self, seq: int) -> None:
        self.seq = seq


def _grasps(centers: list[list[float]], quality: list[float]) -> GraspSet:
    n = len(centers)
    c = np.array(centers, dtype=float).reshape(n, 3)
    return GraspSet(
        c, np.tile([1.0, 0.0, 0.0], (n, 1)), np.ones(n), np.ones((n, 4)), np.zeros(n), np.array(quality)
    )


class _Best:
    def __init__(self, grasp: GraspSet) -> None:
        self.grasp = grasp
        self.quality = float(grasp.quality[0])


class _Buffer:
    """The part of GraspBuffer the stop rule uses, holding one frame's grasps of the target."""

    def __init__(self) -> None:
        self.current = _grasps([], [])

    def grasps(self) -> GraspSet:
        return self.current

    def ranked_indices(self, object_id: int | None = None) -> np.ndarray:
        return np.argsort(-self.current.quality)

    def best_grasp(self, object_id: int | None = None) -> _Best | None:
        ranked = self.ranked_indices(object_id)
        return None if len(ranked) == 0 else _Best(self.current.take(ranked[:1]))


def test_stop_rule_needs_a_stable_good_grasp_or_exhaustion() -> None:
    py_trees.blackboard.Blackboard.clear()
    buffer = _Buffer()
    leaf = NbvSearchDone("Stop", NbvSearchDone.Params(stable_updates=3, min_quality=0.5, max_views=50))
    leaf.setup(grasp_buffer=buffer)
    writer = _writer("frame", "current_target_id", "tsdf", "tsdf_views", "ig_exhausted")
    writer.current_target_id, writer.tsdf, writer.tsdf_views, writer.ig_exhausted = 0, object(), 1, False
    seq = iter(range(100))

    def tick(grasps: GraspSet) -> Status:
        writer.frame, buffer.current = _Frame(next(seq)), grasps
        leaf.tick_once()
        return leaf.status

    here, there = [0.0, 0.0, 0.0], [0.1, 0.0, 0.0]
    good = _grasps([here, there], [0.8, 0.6])
    assert [tick(good) for _ in range(3)] == [Status.FAILURE, Status.FAILURE, Status.SUCCESS]
    # the best grasp moved 'there': it had grasps in all three updates (0.6, 0.6, 0.9): stable
    assert tick(_grasps([there], [0.9])) == Status.SUCCESS
    writer.tsdf = object()  # a fresh TSDF restarts the history
    assert tick(good) == Status.FAILURE
    assert tick(_grasps([here], [0.1])) == Status.FAILURE
    assert tick(_grasps([here], [0.1])) == Status.FAILURE  # mean quality (0.8, 0.1, 0.1) too low
    assert tick(_grasps([there], [0.9])) == Status.FAILURE  # no grasp 'there' in the two updates before
    assert tick(_grasps([], [])) == Status.FAILURE  # no grasp at all
    writer.ig_exhausted = True
    assert tick(_grasps([], [])) == Status.SUCCESS
    writer.ig_exhausted, writer.tsdf_views = False, 50
    assert tick(_grasps([], [])) == Status.SUCCESS
    py_trees.blackboard.Blackboard.clear()


SANITY_SCENE = """\
# A standing can with a box beside it and a far ball: the Breyer baseline's sanity scene.
name: breyer-sanity
description: red can next to a box
target: red can
objects:
  - {label: red can, shape: cylinder, size: [0.066, 0.066, 0.122], color: red,
     position: [0.05, 0.0, 0.062], mass: 0.35}
  - {label: white box, shape: box, size: [0.06, 0.14, 0.08], color: white,
     position: [-0.06, 0.0, 0.041], mass: 0.1}
  - {label: orange, shape: sphere, size: [0.07, 0.07, 0.07], color: darkorange,
     position: [0.05, 0.3, 0.036], mass: 0.14}
"""


def test_tree_grasps_a_free_target_in_simulation(tmp_path: Path) -> None:
    scene_file = tmp_path / "breyer-sanity.yaml"
    scene_file.write_text(SANITY_SCENE)
    scene = load_scene(scene_file)
    trial = SimTrial.create(scene, seed=0)
    try:
        boxes = privileged_target_boxes(trial)
    finally:
        trial.world.close()
    assert set(boxes) == {"red can", "white box"}  # the orange lies more than 0.15 m from the can
    options = TrialOptions(tree=TREE, max_sim_time_s=20.0, progress=False, record=False)
    result = run_trial(scene, options, None)
    assert result.final_success and result.grasp_attempts == 1
    assert result.vlm_calls == 0
