"""Leaves see the protocol and nothing else: no PyBullet, segmentation buffer, referee or true boxes."""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from behaviours.base import Leaf
from behaviours.breyer import TargetFromPrivilegedBox
from drivers import protocols
from drivers.facade import ArmView, CameraView, GripperView, WorldView, device_view
from drivers.fake import FakeWorld
from drivers.pybullet.trial import SimTrial
from visograsp_bt import REPO_ROOT
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.runner import run_tree
from visograsp_bt.executive.sim_trial_run import PROVIDED_KEYS, privileged_services
from visograsp_bt.executive.trial_referee import RefereedWorld
from visograsp_bt.scenes.schema import load_scene


@pytest.fixture(autouse=True)
def fresh_blackboard() -> Iterator[None]:
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def protocol_members(protocol: type) -> set[str]:
    """Public members a protocol declares (methods, properties and annotated attributes)."""
    names = {n for n, _ in inspect.getmembers(protocol) if not n.startswith("_")}
    return names | set(getattr(protocol, "__annotations__", {})) - {"_is_protocol", "_is_runtime_protocol"}


def public(obj: object) -> set[str]:
    return {n for n in dir(obj) if not n.startswith("_")}


@pytest.mark.parametrize(
    ("view", "protocol"),
    [(WorldView, protocols.World), (ArmView, protocols.Arm), (GripperView, protocols.Gripper),
     (CameraView, protocols.Camera)],
)
def test_each_view_has_exactly_its_protocols_members(view: type, protocol: type) -> None:
    assert public(view) == protocol_members(protocol)


@pytest.fixture(scope="module")
def trial() -> Iterator[SimTrial]:
    t = SimTrial.create(load_scene("paper-8-ball-in-cup"), seed=0)
    yield t
    t.world.close()


class Probe(Leaf):
    """Keeps what setup gave it."""

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.kwargs = kwargs

    def update(self) -> Status:
        return self.running("probing")


def test_a_leaf_cannot_reach_pybullet_segmentation_or_referee(trial: SimTrial) -> None:
    refereed = RefereedWorld(trial.world, trial.referee)
    assert refereed.client_id == trial.world.client_id  # the experimenter's view reaches it all ...
    leaf = Probe("probe")
    leaf.setup(world=refereed)
    world = leaf.world
    assert isinstance(world, WorldView) and isinstance(world, protocols.World)
    # ... the leaf's view only the protocol: no client, no bodies, no referee, no segmentation buffer.
    for name in ("client_id", "robot_body_id", "_referee", "referee", "watching", "teleport_to_joints"):
        assert not hasattr(world, name), name
    for name in ("last_segmentation", "set_instance_metadata", "pose", "_client"):
        assert not hasattr(world.camera, name), name
    for name in ("teleport", "before_substep", "config", "_client", "_body"):
        assert not hasattr(world.arm, name), name
    assert not hasattr(world.gripper, "teleport") and not hasattr(world.gripper, "closing")
    with pytest.raises(AttributeError):
        world.foo = 1  # type: ignore[attr-defined]  # __slots__: nothing can be hung on the view
    frame = world.camera.capture()  # the protocol still works through the view
    assert frame.depth_m.shape == (world.camera.intrinsics.height, world.camera.intrinsics.width)
    with pytest.raises(RuntimeError, match="runner"):
        world.step(0.1)
    with pytest.raises(RuntimeError, match="runner"):
        world.close()


def test_the_runner_hands_leaves_the_view_not_the_world() -> None:
    leaf = Probe("probe")
    fake = FakeWorld()
    run_tree(leaf, fake, max_sim_time_s=0.1)  # type: ignore[arg-type]
    assert isinstance(leaf.kwargs["world"], WorldView) and isinstance(leaf.world, WorldView)
    assert device_view(leaf.world) is leaf.world


class WantsBoxes(Probe):
    PRIVILEGED = frozenset({"privileged_target_boxes"})


def test_privileged_services_reach_only_the_leaves_that_declare_them() -> None:
    plain, breyer = Probe("plain"), WantsBoxes("breyer")
    root = py_trees.composites.Sequence("root", memory=False, children=[plain, breyer])
    run_tree(root, FakeWorld(), max_sim_time_s=0.1, privileged_services={"privileged_target_boxes": {"x": 1}})  # type: ignore[arg-type]
    assert "privileged_target_boxes" not in plain.kwargs
    assert breyer.kwargs["privileged_target_boxes"] == {"x": 1}


def test_only_the_breyer_tree_gets_true_boxes(trial: SimTrial) -> None:
    assert TargetFromPrivilegedBox.PRIVILEGED == {"privileged_target_boxes"}
    for name in ("viso_grasp", "top_down", "init_view", "no_fusion"):
        tree = load_tree(REPO_ROOT / "trees" / f"{name}.yaml", provided_keys=PROVIDED_KEYS)
        assert privileged_services(trial, tree) == {}, name
    breyer = load_tree(REPO_ROOT / "trees" / "breyer_nbv.yaml", provided_keys=PROVIDED_KEYS)
    boxes = privileged_services(trial, breyer)["privileged_target_boxes"]
    assert trial.scene.target in boxes


def test_the_start_view_aims_at_the_table_centre_not_at_the_objects(trial: SimTrial) -> None:
    center = trial.workspace_center_world
    assert center.tolist() == pytest.approx([0.0, 0.0, 0.05])
    objects_xy = [o.position[:2] for o in trial.scene.objects]
    assert abs(sum(p[0] for p in objects_xy) / len(objects_xy) - center[0]) > 0.05  # they differ here
    T = trial.T_world_camera_initial
    # The optical axis passes the workspace centre (within the seeded jitter's lateral offset).
    to_center = center - T[:3, 3]
    miss = to_center - (to_center @ T[:3, 2]) * T[:3, 2]
    assert float((miss**2).sum() ** 0.5) < 0.01
