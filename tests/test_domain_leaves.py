"""Domain leaves against the fake world: perception, planning and grasping adapters."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard
from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf
from behaviours.grasping import (
    ExecuteGrasp,
    FindApproachBlockers,
    FuseGrasps,
    GenerateGrasps,
    GraspCriteriaMet,
    ReleaseObject,
    unseen_floor_z,
)
from behaviours.perception import CaptureFrame, FindOccluder
from behaviours.planning import (
    FocusBelowObject,
    HighOccluderNear,
    MoveAlongField,
    MoveToView,
    SetFocus,
    SetGraspTarget,
    TargetKnown,
    TargetObjectAbove,
)
from drivers.fake import FakeWorld
from drivers.grasp_execution import GraspOutcome
from drivers.protocols import MotionError, MotionState
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.types import GraspPose, GraspSet, OrientedBox, RGBDFrame, SceneObject
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.fusion import GraspBuffer
from visograsp_bt.grasping.learning.calibration import SuccessCalibration
from visograsp_bt.perception.interfaces import OccluderAnswer


def _obj(
    object_id: int, label: str, center: tuple[float, float, float], extent: tuple[float, float, float]
) -> SceneObject:
    box = OrientedBox(np.array(center), np.eye(3), np.array(extent))
    return SceneObject(object_id, label, "red", "plain", "", box, np.zeros((0, 3)))


def _bb(**values: Any) -> None:
    for key, value in values.items():
        Blackboard.set("/" + key, value)


def _get(key: str) -> Any:
    return Blackboard.get("/" + key)


def _tick(leaf: Leaf, times: int = 1) -> list[Status]:
    """Tick up to ``times`` times, stopping after the first tick that is not RUNNING."""
    out = []
    for _ in range(times):
        leaf.tick_once()
        out.append(leaf.status)
        if leaf.status != Status.RUNNING:
            break
    return out


def _tick_until_done(leaf: Leaf, timeout_s: float = 10.0) -> list[Status]:
    """Tick every 5 ms until a tick is not RUNNING or ``timeout_s`` of wall time passed: for leaves whose
    answer comes from a worker thread (its scheduling, not the tick count, sets when it is ready).
    """
    out = []
    deadline = time.monotonic() + timeout_s
    while True:
        leaf.tick_once()
        out.append(leaf.status)
        if leaf.status != Status.RUNNING or time.monotonic() > deadline:
            return out
        time.sleep(0.005)


@dataclass
class StubAmov3D:
    """Stands in for Amov3D: a fixed object list and a fixed occluder answer."""

    objects_by_label: dict[str, SceneObject]
    occluder: str | None = None
    removed: list[int] = field(default_factory=list)

    def find_occluder(self, target: str) -> OccluderAnswer:
        return OccluderAnswer(self.occluder, {self.occluder or "": 3}, {"spatial": "covers it"}, "stub")

    def find_object(self, label: str) -> SceneObject | None:
        return self.objects_by_label.get(label)

    def remove(self, object_id: int) -> bool:
        self.removed.append(object_id)
        return True

    @property
    def objects(self) -> Any:
        stub = self

        class _List:
            def objects(self) -> list[SceneObject]:
                return [o for o in stub.objects_by_label.values() if o.object_id not in stub.removed]

        return _List()


def test_capture_frame_writes_frame_and_rejects_empty_depth() -> None:
    world = FakeWorld()
    leaf = CaptureFrame("Capture")
    leaf.setup(world=world)
    # Expect: SUCCESS with a frame on the blackboard
    assert _tick(leaf) == [Status.SUCCESS]
    assert isinstance(_get("frame"), RGBDFrame)
    empty = world.camera.capture()
    world.camera.capture = lambda: RGBDFrame(  # type: ignore[method-assign]
        empty.color, np.zeros_like(empty.depth_m), empty.intrinsics, empty.T_world_camera, 0.1, 2
    )
    # Expect: FAILURE (INVALID_INPUT) on a frame without valid depth
    assert _tick(leaf) == [Status.FAILURE]
    assert _get("error_code") is ErrorCode.INVALID_INPUT


def test_rule_i_condition_and_action_pick_what_lies_on_the_focus() -> None:
    target = _obj(1, "red cup", (0.0, 0.0, 0.05), (0.08, 0.08, 0.10))
    ball = _obj(2, "tennis ball", (0.0, 0.0, 0.13), (0.065, 0.065, 0.065))
    _bb(objects=[target, ball], focus_id=1)
    below, above = FocusBelowObject("Below"), TargetObjectAbove("Above")
    assert _tick(below) == [Status.SUCCESS]
    assert _tick(above) == [Status.SUCCESS] and _get("current_target_id") == 2
    _bb(focus_id=2)
    # Expect: nothing lies on the ball: the condition fails, the action refuses
    assert _tick(below) == [Status.FAILURE]
    assert _tick(above) == [Status.FAILURE] and _get("error_code") is ErrorCode.TARGET_NOT_FOUND


def test_focus_and_grasp_target_copy_only_known_ids() -> None:
    block = _obj(5, "wooden block", (-0.1, 0.0, 0.075), (0.05, 0.15, 0.15))
    _bb(objects=[block], target_id=None, occluder_id=5)
    assert _tick(TargetKnown("Known")) == [Status.FAILURE]
    assert _tick(SetFocus("FocusTarget", remap={"object_id": "target_id"})) == [Status.FAILURE]
    assert _tick(SetFocus("FocusOccluder", remap={"object_id": "occluder_id"})) == [Status.SUCCESS]
    assert _get("focus_id") == 5
    _bb(removal_id=9)  # no longer in O' (grasped away)
    assert _tick(SetGraspTarget("Removal", remap={"object_id": "removal_id"})) == [Status.FAILURE]
    assert _tick(SetGraspTarget("Focus", remap={"object_id": "focus_id"})) == [Status.SUCCESS]
    assert _get("current_target_id") == 5


def test_high_occluder_condition_and_proximity() -> None:
    target = _obj(1, "pear", (0.0, 0.0, 0.03), (0.06, 0.06, 0.06))
    tall = _obj(2, "cereal box", (-0.08, 0.0, 0.12), (0.05, 0.2, 0.24))
    far_tall = _obj(3, "bottle", (0.4, 0.0, 0.12), (0.06, 0.06, 0.24))
    _bb(objects=[target, far_tall], current_target_id=1)
    assert _tick(HighOccluderNear("High")) == [Status.SUCCESS]
    assert _tick(HighOccluderNear("Near", HighOccluderNear.Params(proximal_only=True))) == [Status.FAILURE]
    _bb(objects=[target, tall])
    assert _tick(HighOccluderNear("Near", HighOccluderNear.Params(proximal_only=True))) == [Status.SUCCESS]
    _bb(current_target_id=2)
    assert _tick(HighOccluderNear("High")) == [Status.FAILURE]


def test_grasp_criteria_thresholds_and_stagnation() -> None:
    leaf = GraspCriteriaMet("Ready", GraspCriteriaMet.Params(q_max=0.5, kappa_max=30.0))
    leaf.setup(world=FakeWorld())
    _bb(current_target_id=3, grasp_quality={3: (0.7, 10.0)}, at_stagnation=False)
    assert _tick(leaf) == [Status.FAILURE]  # kappa* too low while the view still improves
    _bb(at_stagnation=True)
    assert _tick(leaf) == [Status.SUCCESS]  # criterion iii: q* alone at stagnation
    _bb(grasp_quality={3: (0.4, 100.0)})
    assert _tick(leaf) == [Status.FAILURE]  # q* below q_max never executes
    no_kappa = GraspCriteriaMet("NoKappa", GraspCriteriaMet.Params(kappa_criterion=False))
    no_kappa.setup(world=FakeWorld())
    _bb(grasp_quality={3: (0.7, 1000.0)}, at_stagnation=False)
    assert _tick(no_kappa) == [Status.FAILURE]  # criterion ii switched off: only a final view executes
    _bb(at_stagnation=True)
    assert _tick(no_kappa) == [Status.SUCCESS]


def test_a_calibrated_success_map_replaces_the_two_thresholds(tmp_path: Path) -> None:
    # p = sigmoid(-4 + 2 q + 1.5 log(1 + kappa)) at q 0.7: kappa 10 -> 0.73, kappa 20 -> 0.88
    path = tmp_path / "cal.json"
    SuccessCalibration(-4.0, 2.0, 1.5, n=40, successes=30).save(path)
    leaf = GraspCriteriaMet(
        "Calibrated", GraspCriteriaMet.Params(q_max=0.5, success_calibration=str(path), p_success_min=0.8)
    )
    leaf.setup(world=FakeWorld())
    _bb(current_target_id=3, grasp_quality={3: (0.7, 20.0)}, at_stagnation=False)
    assert _tick(leaf) == [Status.SUCCESS]  # kappa* below kappa_max, but likely to succeed
    _bb(grasp_quality={3: (0.7, 10.0)})
    assert _tick(leaf) == [Status.FAILURE] and "p_success_min" in leaf.feedback_message
    _bb(at_stagnation=True)
    assert _tick(leaf) == [Status.SUCCESS]  # criterion iii is unchanged
    gone = str(tmp_path / "no.json")
    missing = GraspCriteriaMet("Missing", GraspCriteriaMet.Params(success_calibration=gone))
    with pytest.raises(UserInputError, match="grasp calibration .*no.json"):
        missing.setup(world=FakeWorld())


def test_find_occluder_asks_off_thread_and_writes_the_occluder() -> None:
    block = _obj(5, "wooden block", (-0.1, 0.0, 0.075), (0.05, 0.15, 0.15))
    stub = StubAmov3D({"wooden block": block}, occluder="wooden block")
    _bb(target_label="red cup", vlm_log=[])
    leaf = FindOccluder("AskVLM")
    leaf.setup(world=FakeWorld(), amov3d=stub, vlm_blocking=False)
    statuses = _tick_until_done(leaf)  # bounded in wall time: the worker thread answers when scheduled
    # Expect: RUNNING ... then SUCCESS with the occluder's id and a log entry
    assert statuses[-1] == Status.SUCCESS
    assert _get("occluder_id") == 5
    assert _get("vlm_log")[-1]["answer"] == "wooden block"


def test_find_occluder_fails_when_the_vlm_names_nothing_known() -> None:
    stub = StubAmov3D({}, occluder="ghost")
    _bb(target_label="red cup", vlm_log=[])
    leaf = FindOccluder("AskVLM")
    leaf.setup(world=FakeWorld(), amov3d=stub, vlm_blocking=True)
    assert _tick(leaf) == [Status.FAILURE]
    assert _get("error_code") is ErrorCode.NO_OCCLUDER


def test_move_to_view_and_move_along_field_without_occluders() -> None:
    world = FakeWorld()
    world.arm._tcp = make_transform(t=[0.0, 0.0, 0.5])
    _bb(view_center=np.zeros(3), at_stagnation=True)
    move = MoveToView("Return")
    move.setup(world=world)
    assert _tick(move) == [Status.SUCCESS]
    assert _get("at_stagnation") is False
    assert _get("current_view") == "initial"
    _bb(objects=[], current_target_id=1, camera_path=None)
    field_leaf = MoveAlongField("Field")
    field_leaf.setup(world=world)
    # Expect: no High occluder -> no field: FAILURE (the tree asks HighOccluderNear first)
    assert _tick(field_leaf) == [Status.FAILURE]
    assert _get("error_code") is ErrorCode.INVALID_INPUT and _get("at_stagnation") is False


def _grasps(n: int, offset: float = 0.0) -> GraspSet:
    # on the fake camera's depth surface (through the origin), so free-space carving keeps them
    contacts = np.column_stack([np.full(n, offset), np.linspace(0, 0.05, n), np.zeros(n)])
    mu = np.tile([1.0, 0.0, 0.0], (n, 1))
    return GraspSet(contacts, mu, np.full(n, 10.0), np.ones((n, 4)), np.full(n, 0.05), np.full(n, 0.8))


def test_fuse_grasps_fuses_new_views_only() -> None:
    world = FakeWorld()
    buffer = GraspBuffer(4)
    leaf = FuseGrasps("Fuse")
    leaf.setup(world=world, grasp_buffer=buffer)
    frame = world.camera.capture()
    _bb(frame=frame, frame_grasps=_grasps(3), objects=[], grasp_attempt={"number": 0})
    _tick(leaf)
    kappa_once = buffer.grasps().kappa.copy()
    _tick(leaf)  # same camera pose: a repeated observation is not new evidence
    np.testing.assert_allclose(buffer.grasps().kappa, kappa_once)
    _bb(grasp_attempt={"number": 1})  # the scene may have changed: fuse again
    _tick(leaf)
    assert np.all(buffer.grasps().kappa > kappa_once)


def test_find_approach_blockers_names_the_neighbour_over_the_fingers_never_the_container() -> None:
    """A grasp closing along x on a 4 cm object at 10 cm: a lamp-like neighbour's point hangs over the
    finger's path from above (it blocks the top approaches), a far object blocks nothing, and the bowl the
    object stands in is never named, whatever its points block.
    """
    K = 8
    c = np.array([[-0.02, 0.0, 0.10]])
    grasps = GraspSet(c, np.array([[1.0, 0.0, 0.0]]), np.array([20.0]), np.zeros((1, K)), np.array([0.04]),
                      np.array([0.3]))  # fmt: skip
    buffer = GraspBuffer(K)
    buffer.update(grasps, 0.0)

    def with_points(obj: SceneObject, *points: tuple[float, float, float]) -> SceneObject:
        return SceneObject(obj.object_id, obj.label, "red", "plain", "", obj.box, np.array(points))

    target = with_points(
        _obj(1, "red cup", (0.0, 0.0, 0.1), (0.04,) * 3), (-0.02, 0.0, 0.1), (0.02, 0.0, 0.1)
    )
    over = with_points(_obj(2, "lamp", (0.036, 0.0, 0.15), (0.01, 0.01, 0.05)), (0.036, 0.0, 0.13))
    far = with_points(_obj(3, "box", (0.4, 0.4, 0.05), (0.05,) * 3), (0.4, 0.4, 0.05))
    bowl_box = OrientedBox(np.array([0.0, 0.0, 0.08]), np.eye(3), np.array([0.2, 0.2, 0.16]))
    bowl = SceneObject(4, "bowl", "red", "plain", "", bowl_box, np.array([[0.0, 0.0, 0.0]]))  # its floor
    objects = [target, over, far, bowl]
    buffer.attribute(objects)
    leaf = FindApproachBlockers("WhatCrowdsTheApproach")
    leaf.setup(world=FakeWorld(), grasp_buffer=buffer)
    _bb(current_target_id=1, objects=objects)
    assert _tick(leaf) == [Status.SUCCESS]
    assert _get("approach_blockers") == {"object_id": 1, "blockers": [2]}
    assert "lamp" in leaf.feedback_message
    # the lamp gone and the bowl's rim over the other finger: only the bowl blocks, and it is never removed
    bowl = SceneObject(4, "bowl", "red", "plain", "", bowl_box, np.array([[-0.036, 0.0, 0.13]]))
    _bb(objects=[target, far, bowl])
    assert _tick(leaf) == [Status.FAILURE]
    assert _get("approach_blockers") == {"object_id": 1, "blockers": []}
    _bb(current_target_id=3)  # no fused grasp on it
    assert _tick(leaf) == [Status.FAILURE] and leaf.feedback_message.startswith("no fused grasp")


def test_execute_grasp_then_release_marks_target_held() -> None:
    world = FakeWorld()
    world.gripper.holds = True
    target = _obj(1, "red cup", (0.0, 0.0, 0.05), (0.08, 0.08, 0.10))
    stub = StubAmov3D({"red cup": target})
    buffer = GraspBuffer(4)
    _bb(grasp_pose=GraspPose(make_transform(t=[0.0, 0.0, 0.1]), 0.04, 0.8, 50.0, object_id=1), target_id=1)
    execute = ExecuteGrasp("Execute")
    execute.setup(world=world)
    statuses = _tick(execute, 20)
    # Expect: RUNNING through pre-grasp, approach, close, lift, then SUCCESS with the object held
    assert Status.RUNNING in statuses and statuses[-1] == Status.SUCCESS
    assert _get("grasp_attempt") == {"number": 1, "phase": "finished", "held": True, "object_id": 1}
    release = ReleaseObject("Release")
    release.setup(world=world, grasp_buffer=buffer, amov3d=stub)
    assert _tick(release) == [Status.SUCCESS]
    assert _get("target_held") is True and stub.removed == [1]


def test_release_does_not_believe_a_held_object_of_the_wrong_width() -> None:
    world = FakeWorld()
    world.gripper.holds = True  # the fake gripper closes at 0.03 m on whatever it holds
    target = _obj(1, "red cup", (0.0, 0.0, 0.05), (0.08, 0.08, 0.10))
    stub = StubAmov3D({"red cup": target})
    _bb(grasp_pose=GraspPose(make_transform(t=[0.0, 0.0, 0.1]), 0.08, 0.8, 50.0, object_id=1), target_id=1)
    execute = ExecuteGrasp("Execute")
    execute.setup(world=world)
    assert _tick(execute, 20)[-1] == Status.SUCCESS
    release = ReleaseObject("Release")
    release.setup(world=world, grasp_buffer=GraspBuffer(4), amov3d=stub)
    # Expect: SUCCESS, but 3 cm closed on an 8 cm estimate is not the target: not held, still in O'
    assert _tick(release) == [Status.SUCCESS]
    assert not Blackboard.exists("/target_held") and stub.removed == []


def test_execute_grasp_reports_nothing_held() -> None:
    world = FakeWorld()
    _bb(grasp_pose=GraspPose(make_transform(t=[0.0, 0.0, 0.1]), 0.05, 0.8, 50.0, object_id=4))
    execute = ExecuteGrasp("Execute")
    execute.setup(world=world)
    statuses = _tick(execute, 20)
    assert statuses[-1] == Status.FAILURE
    assert _get("error_code") is ErrorCode.GRASP_FAILED
    assert _get("grasp_attempt")["held"] is False


def test_execute_grasp_watchdog_ends_a_phase_that_never_finishes() -> None:
    world = FakeWorld()
    world.arm.motion_state = lambda: MotionState(active=True, reached=False, error=MotionError.NONE)  # type: ignore[method-assign]
    _bb(grasp_pose=GraspPose(make_transform(t=[0.0, 0.0, 0.1]), 0.05, 0.8, 50.0, object_id=4))
    execute = ExecuteGrasp("Execute", ExecuteGrasp.Params(phase_timeout_s=2.0))
    execute.setup(world=world)
    statuses = []
    for _ in range(40):
        statuses += _tick(execute)
        world.step(0.1)
        if statuses[-1] != Status.RUNNING:
            break
    # Expect: RUNNING for the 2 s watchdog, then FAILURE (motion failed) with the arm stopped
    assert statuses[-1] == Status.FAILURE and 19 <= len(statuses) <= 23
    assert _get("error_code") is ErrorCode.MOTION_FAILED
    assert "did not finish within 2 s" in _get("grasp_outcome").message
    assert world.arm.stops >= 1 and _get("grasp_attempt")["phase"] == "finished"


def test_leaves_register_their_types() -> None:
    from visograsp_bt.executive.registry import default_registry

    names = set(default_registry().names())
    assert {"CaptureFrame", "UpdateObjectList", "TargetKnown", "MoveAlongField", "ExecuteGrasp"} <= names


def test_release_after_a_failed_attempt_forbids_only_the_executed_grasp() -> None:
    world = FakeWorld()
    target = _obj(1, "red cup", (0.025, 0.025, 0.0), (0.08, 0.08, 0.10))
    stub = StubAmov3D({"red cup": target})
    buffer = GraspBuffer(4)
    buffer.update(_grasps(3), 0.0)  # centres (0.025, 0 / 0.025 / 0.05, 0), baselines along x
    buffer.attribute([target])
    # The grasp centred at (0.025, 0, 0) was executed (baseline x, approach down) and failed.
    executed = make_transform(np.diag([1.0, -1.0, -1.0]), [0.025, 0.0, 0.0])
    _bb(grasp_pose=GraspPose(executed, 0.05, 0.8, 10.0, object_id=1), target_id=1)
    _bb(grasp_outcome=GraspOutcome(held=False, width_m=0.0))
    release = ReleaseObject("Release")
    release.setup(world=world, grasp_buffer=buffer, amov3d=stub)
    assert _tick(release) == [Status.SUCCESS]
    # Expect: the executed grasp is gone, the object's other two stay, the object stays in O'
    assert len(buffer) == 2 and np.all(buffer.grasps().contacts[:, 1] > 0.01)
    assert stub.removed == [] and "/target_held" not in Blackboard.storage


def test_release_remembers_a_stop_on_the_way_as_a_blocked_path() -> None:
    from drivers.grasp_execution import GraspPhase
    from drivers.protocols import MotionError

    world = FakeWorld()
    buffer = GraspBuffer(4)
    stub = StubAmov3D({})
    executed = make_transform(np.diag([1.0, -1.0, -1.0]), [0.025, 0.0, 0.0])
    _bb(grasp_pose=GraspPose(executed, 0.05, 0.8, 10.0, object_id=1), target_id=1, failed_grasps=[])
    _bb(grasp_outcome=GraspOutcome(False, 0.07, MotionError.COLLISION, "hover: stop", GraspPhase.HOVER))
    release = ReleaseObject("Release")
    release.setup(world=world, grasp_buffer=buffer, amov3d=stub)
    assert _tick(release) == [Status.SUCCESS]
    assert [f.on_the_way for f in _get("failed_grasps")] == [True]


def test_generate_grasps_runs_the_generator_on_new_views_only() -> None:
    world = FakeWorld()
    calls: list[float] = []

    class CountingGenerator:
        num_bins = 4

        def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
            calls.append(frame.stamp_s)
            return _grasps(2)

    leaf = GenerateGrasps("Generate")
    leaf.setup(world=world, grasp_generator=CountingGenerator())
    frame = world.camera.capture()
    _bb(frame=frame, grasp_attempt={"number": 0})
    _tick(leaf)
    _tick(leaf)  # same camera pose, no attempt since: the last grasps are kept
    assert len(calls) == 1 and len(_get("frame_grasps")) == 2
    _bb(grasp_attempt={"number": 1})  # an attempt may have changed the scene
    _tick(leaf)
    assert len(calls) == 2


def test_select_grasp_never_repeats_a_failed_grasp_and_names_blocking_neighbours() -> None:
    from behaviours.grasping import SelectGrasp
    from visograsp_bt.planning.failure_memory import FailedGrasp

    target = _obj(1, "red cup", (0.025, 0.025, 0.0), (0.08, 0.08, 0.04))
    buffer = GraspBuffer(4)
    buffer.update(_grasps(3), 0.0)
    buffer.attribute([target])
    _bb(current_target_id=1, objects=[target], failed_grasps=[])
    select = SelectGrasp("Select")
    select.setup(world=FakeWorld(), grasp_buffer=buffer)
    assert _tick(select) == [Status.SUCCESS]
    first: GraspPose = _get("grasp_pose")
    assert _get("approach_blockers") == {"object_id": 1, "blockers": []}
    c, a = first.T_world_grasp[:3, 3], first.T_world_grasp[:3, 2]
    _bb(failed_grasps=[FailedGrasp(1, tuple(c), tuple(a))])
    # Expect: the next pose lies elsewhere or approaches from another side
    assert _tick(select) == [Status.SUCCESS]
    second: GraspPose = _get("grasp_pose")
    moved = np.linalg.norm(second.T_world_grasp[:3, 3] - c) >= 0.02
    turned = float(np.dot(second.T_world_grasp[:3, 2], a)) <= np.cos(np.radians(30.0))
    assert moved or turned
    # A neighbour standing where one finger goes, over the whole approach circle: every approach puts
    # a finger into it
    wall = _obj(2, "box", (0.085, 0.025, 0.0), (0.06, 0.4, 0.4))
    _bb(objects=[target, wall], failed_grasps=[])
    assert _tick(select) == [Status.FAILURE]
    assert _get("approach_blockers") == {"object_id": 1, "blockers": [2]}


def _bowl_around(target: SceneObject, wall_radius_m: float) -> SceneObject:
    """A bowl whose box holds ``target``: surface points on a ring of ``wall_radius_m`` around it."""
    c = np.asarray(target.box.center_world)
    angles = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
    ring = [
        c + [wall_radius_m * np.cos(a), wall_radius_m * np.sin(a), z]
        for a in angles
        for z in np.linspace(-0.02, 0.04, 7)
    ]
    box = OrientedBox(c, np.eye(3), np.array([2 * wall_radius_m, 2 * wall_radius_m, 0.08]))
    return SceneObject(3, "green bowl", "green", "plain", "", box, np.array(ring))


def test_select_grasp_checks_a_container_by_its_points_and_never_names_it_a_blocker() -> None:
    from behaviours.grasping import SelectGrasp

    target = _obj(1, "red block", (0.025, 0.025, 0.0), (0.05, 0.05, 0.04))
    buffer = GraspBuffer(4)
    buffer.update(_grasps(3), 0.0)
    buffer.attribute([target])
    select = SelectGrasp("Select")
    select.setup(world=FakeWorld(), grasp_buffer=buffer)
    # Expect: the bowl's box holds the target, yet fingers inside its wide opening are executable
    _bb(current_target_id=1, objects=[target, _bowl_around(target, 0.09)], failed_grasps=[])
    assert _tick(select) == [Status.SUCCESS]
    # Expect: a wall where the fingers go blocks every approach, but taking the bowl away would take
    # the target with it: it is no blocker to remove
    _bb(objects=[target, _bowl_around(target, 0.04)])
    assert _tick(select) == [Status.FAILURE]
    assert _get("approach_blockers") == {"object_id": 1, "blockers": []}


def test_ask_removal_order_writes_the_ranking_as_known_ids_without_the_target() -> None:
    from behaviours.perception import AskRemovalOrder
    from visograsp_bt.perception.interfaces import RemovalOrder

    cup = _obj(1, "red cup", (0.0, 0.0, 0.03), (0.08, 0.08, 0.06))
    bowl = _obj(5, "green bowl", (0.2, 0.0, 0.03), (0.15, 0.15, 0.06))
    box = _obj(6, "blue box", (-0.2, 0.0, 0.03), (0.06, 0.06, 0.06))

    @dataclass
    class RankingAmov3D(StubAmov3D):
        labels: tuple[str, ...] = ()

        def removal_order(self, target: str) -> RemovalOrder:
            return RemovalOrder(self.labels, "stub ranking", "stub")

    stub = RankingAmov3D({"red cup": cup, "green bowl": bowl, "blue box": box})
    stub.labels = ("green bowl", "red cup", "ghost", "blue box", "green bowl")
    _bb(target_label="red cup", vlm_log=[])
    leaf = AskRemovalOrder("Ask")
    leaf.setup(world=FakeWorld(), amov3d=stub, vlm_blocking=True)
    assert _tick(leaf) == [Status.SUCCESS]
    assert _get("removal_order") == [5, 6]  # unknown labels, the target and repeats left out
    assert _get("vlm_log")[-1]["answer"] == list(stub.labels)
    stub.labels = ("red cup", "ghost")
    assert _tick(leaf) == [Status.FAILURE] and _get("error_code") is ErrorCode.NO_OCCLUDER


def test_the_finger_floor_lies_below_the_lowest_seen_point_of_an_object_seen_only_in_part() -> None:
    # seen from z 0.045 up; its box, completed down to the table, reaches z 0
    pts = np.stack(np.meshgrid([0.0, 0.05], [0.0, 0.08], np.linspace(0.045, 0.09, 10)), -1).reshape(-1, 3)
    box = OrientedBox(np.array([0.025, 0.04, 0.045]), np.eye(3), np.array([0.05, 0.08, 0.09]))
    on_stack = SceneObject(1, "yellow box", "", "", "", box, pts)
    kw = {"unseen_below_m": 0.01, "reach_m": 0.01}
    assert unseen_floor_z(on_stack, in_container=False, **kw) == pytest.approx(0.035)
    assert unseen_floor_z(on_stack, in_container=True, **kw) == -np.inf  # a bowl's walls bound it
    seen_down = SceneObject(1, "yellow box", "", "", "", box, np.vstack([pts, [[0.0, 0.0, 0.005]]]))
    assert unseen_floor_z(seen_down, in_container=False, **kw) == -np.inf
