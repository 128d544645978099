"""The shipped trees' decisions and recoveries, tick by tick, with scripted leaves (BehaviorTree.CPP style).

Each test loads a shipped file from ``trees/`` unchanged, replaces its domain leaves by stand-ins
(``tests/scripted_tree.py``) and asserts which leaves ran in which order. The recovery tests keep the
real planning and recovery leaves (pure blackboard logic) and script only perception, grasping and
motion.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard
from py_trees.common import Status
from scripted_tree import run_scripted, writes

from behaviours.base import Leaf
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.types import OrientedBox, SceneObject

OBSERVE = ["Capture", "AMOV3D", "GenerateGrasps", "FuseGrasps"]
CYCLE_START = ["TargetHeld", "SomethingLeftToTry", "ReturnToStartView", "NoRemovalTargetYet"]
SHIPPED = ("viso_grasp.yaml", "no_fusion.yaml", "init_view.yaml", "top_down.yaml")

# A scene with nothing special: the target is known, nothing lies on it, no High occluder.
PLAIN: dict[str, Any] = {
    "GraspRemovalTarget": "FAILURE",
    "FocusBelowObject": "FAILURE",
    "HighOccluderNear": "FAILURE",
    "CriteriaHoldAlready": "FAILURE",
    "ViewFinal": "FAILURE",
}


def _held(leaf: Leaf) -> Status:
    leaf.write("target_held", True)
    return Status.SUCCESS


def _criteria_at_final_view(leaf: Leaf) -> Status:
    """Criterion i holds, ii does not: the grasp is ready only once the view is final."""
    return Status.SUCCESS if leaf.read("at_stagnation", False) else Status.FAILURE


def test_known_target_with_criteria_met_is_grasped_and_the_run_ends() -> None:
    run = run_scripted(
        "viso_grasp.yaml",
        {
            **PLAIN,
            "CriteriaHoldAlready": "SUCCESS",
            "ExecuteGrasp": ["RUNNING", "SUCCESS"],
            "PlaceAside": _held,
        },
    )
    assert run.tick(10) == Status.SUCCESS
    assert run.script.ran(0) == [
        *CYCLE_START, *OBSERVE,
        "TargetKnown", "FocusTarget",
        "GraspRemovalTarget", "FocusBelowObject", "GraspFocus",
        "CriteriaHoldAlready",
        "CriteriaHold", "ExecutableGraspExists",
        "ExecuteGrasp",
    ]  # fmt: skip
    assert run.script.ran(1) == ["TargetHeld", "SomethingLeftToTry", "ExecuteGrasp", "PlaceAside"]
    assert run.script.ran(2) == ["TargetHeld"]


def test_unknown_target_focuses_on_the_object_the_vlm_names() -> None:
    run = run_scripted(
        "viso_grasp.yaml", {**PLAIN, "TargetKnown": "FAILURE", "AskWhatHidesTarget": ["RUNNING", "SUCCESS"]}
    )
    run.tick(2)
    assert run.script.ran(0)[len(CYCLE_START) + len(OBSERVE) :] == ["TargetKnown", "AskWhatHidesTarget"]
    after_observe = run.script.ran(1)[2 + len(OBSERVE) :]
    assert after_observe[:4] == ["TargetKnown", "AskWhatHidesTarget", "FocusOccluder", "GraspRemovalTarget"]
    assert "FocusTarget" not in run.script.all_ran()


def test_rule_i_grasps_what_lies_on_the_focus_first() -> None:
    run = run_scripted(
        "viso_grasp.yaml", {**PLAIN, "FocusBelowObject": "SUCCESS", "CriteriaHoldAlready": "SUCCESS"}
    )
    run.tick()
    ran = run.script.ran(0)
    i = ran.index("GraspRemovalTarget")
    assert ran[i : i + 4] == [
        "GraspRemovalTarget",
        "FocusBelowObject",
        "GraspWhatLiesOnFocus",
        "CriteriaHoldAlready",
    ]
    assert "GraspFocus" not in ran


def test_high_occluder_follows_vnbv_until_it_stagnates_then_grasps_at_the_final_view() -> None:
    def stagnate(leaf: Leaf) -> Status:
        leaf.write("at_stagnation", True)
        return Status.SUCCESS

    moves = iter([Status.RUNNING, Status.RUNNING])
    run = run_scripted(
        "viso_grasp.yaml",
        {
            **PLAIN,
            "HighOccluderNear": "SUCCESS",
            "ViewFinal": _criteria_at_final_view,  # ViewFinal stands in: true once at_stagnation is set
            "CriteriaHold": _criteria_at_final_view,
            "MoveAlongField": lambda leaf: next(moves, None) or stagnate(leaf),
            "ExecuteGrasp": "RUNNING",
        },
    )
    run.tick(4)
    improve = [
        "CriteriaHoldAlready", "ViewFinal", "ViewPlanningOn", "HighOccluderNear", "FieldNotFollowedYet",
        "MoveAlongField",
    ]  # fmt: skip
    for tick in (0, 1):
        assert run.script.ran(tick)[-len(improve) :] == improve
        assert run.script.status(tick, "MoveAlongField") == "RUNNING"
    tail = run.script.ran(2)[run.script.ran(2).index("CriteriaHoldAlready") :]
    assert tail == [*improve, "CriteriaHold", "ExecutableGraspExists", "ExecuteGrasp"]
    assert run.bb("at_stagnation") is True
    assert run.script.ran(3)[-1] == "ExecuteGrasp"


@pytest.mark.parametrize("tree", ["init_view.yaml", "top_down.yaml"])
def test_fixed_views_never_plan_a_view_the_start_view_is_final(tree: str) -> None:
    run = run_scripted(
        tree,
        {
            **PLAIN,
            "HighOccluderNear": "SUCCESS",
            "CriteriaHold": _criteria_at_final_view,
            "ExecuteGrasp": "RUNNING",
        },
    )
    run.tick(3)
    ran = run.script.ran(0)
    assert ran[ran.index("CriteriaHoldAlready") :] == [
        "CriteriaHoldAlready", "ViewFinal", "ViewPlanningOn", "NothingToPlan",
        "CriteriaHold", "ExecutableGraspExists", "ExecuteGrasp",
    ]  # fmt: skip
    assert "MoveAlongField" not in run.script.all_ran()
    views = {
        info.path.rsplit("/", 1)[-1]: info.params.view
        for info in run.tree.leaves
        if info.type == "MoveToView"
    }
    expected = "top_down" if tree == "top_down.yaml" else "initial"
    assert views == {
        "ReturnToStartView": expected,
        "MoveToFallbackView": expected,
        "MoveToStartView": expected,
    }


def test_no_fusion_fuses_nothing_and_switches_criterion_ii_off_by_name() -> None:
    params = {
        info.path.rsplit("/", 1)[-1]: info.params for info in run_scripted("no_fusion.yaml").tree.leaves
    }
    assert params["FuseGrasps"].fuse is False
    assert (
        params["CriteriaHold"].kappa_criterion is False
        and params["CriteriaHoldAlready"].kappa_criterion is False
    )
    assert params["CriteriaHold"].kappa_max == 30.0  # the threshold stays a threshold
    viso = {info.path.rsplit("/", 1)[-1]: info.params for info in run_scripted("viso_grasp.yaml").tree.leaves}
    assert viso["FuseGrasps"].fuse is True and viso["CriteriaHold"].kappa_criterion is True


def test_a_failed_attempt_is_cleared_and_the_next_cycle_starts_over() -> None:
    run = run_scripted(
        "viso_grasp.yaml", {**PLAIN, "CriteriaHoldAlready": "SUCCESS", "ExecuteGrasp": ["FAILURE", "RUNNING"]}
    )
    run.tick(2)
    assert run.script.ran(0)[-2:] == ["ExecuteGrasp", "ClearFailedAttempt"]
    assert run.script.ran(1)[:4] == CYCLE_START


def test_every_shipped_strategy_shares_the_same_recovery() -> None:
    def recovery(tree: str) -> list[tuple[str, str]]:
        leaves = run_scripted(tree).tree.leaves
        return [(i.path.split("/Recover/", 1)[1], i.type) for i in leaves if "/Recover/" in i.path]

    base = recovery("viso_grasp.yaml")
    assert [t for _, t in base] == [
        "RecordNoGraspHere", "ChooseBlockingObject", "ViewUntried", "MoveToView", "ViewUntried", "MoveToView",
        "FindApproachBlockers", "ChooseBlockingObject", "AskRemovalOrder", "ChooseNextRemoval",
        "ReportEverythingTried",
    ]  # fmt: skip
    for tree in SHIPPED[1:]:
        assert recovery(tree) == base


# --- recovery with the real planning and recovery leaves -----------------------------------------

LOGIC = (
    "TargetKnown", "SetFocus", "SetGraspTarget", "FocusBelowObject", "TargetObjectAbove", "HighOccluderNear",
    "ViewFinal", "RecordNoGraspHere", "ChooseBlockingObject", "ChooseNextRemoval", "ViewUntried",
    "ObjectUntried", "ReportEverythingTried", "SomethingLeftToTry",
)  # fmt: skip

TARGET, BOWL, SPONGE = 1, 5, 6


def _obj(object_id: int, label: str, x: float) -> SceneObject:
    box = OrientedBox(np.array([x, 0.0, 0.03]), np.eye(3), np.array([0.06, 0.06, 0.06]))
    return SceneObject(object_id, label, "red", "plain", "", box, np.zeros((0, 3)))


OBJECTS = [_obj(TARGET, "red cup", 0.5), _obj(BOWL, "green bowl", 0.3), _obj(SPONGE, "yellow sponge", 0.7)]
START_POSE = make_transform(np.eye(3), np.array([0.2, 0.0, 0.4]))
TOP_POSE = make_transform(np.eye(3), np.array([0.5, 0.0, 0.5]))


def _frame_at(T: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(T_world_camera=T)


def _move_to(view: str, T: np.ndarray) -> Any:
    def behave(leaf: Leaf) -> Status:
        leaf.write("at_stagnation", False)
        leaf.write("current_view", view)
        Blackboard.set("/frame", _frame_at(T))  # the next capture sees the new view
        return Status.SUCCESS

    return behave


def _recovery_run(behaviours: dict[str, Any], tree: str = "viso_grasp.yaml") -> Any:
    base: dict[str, Any] = {
        "ReturnToStartView": _move_to("initial", START_POSE),
        "MoveToFallbackView": _move_to("top_down", TOP_POSE),
        "MoveToStartView": _move_to("initial", START_POSE),
        "AMOV3D": writes(objects=OBJECTS, target_id=TARGET),
        "CriteriaHoldAlready": "FAILURE",
        "CriteriaHold": "FAILURE",
        "ExecutableGraspExists": "FAILURE",
        "WhatCrowdsTheApproach": "FAILURE",
        "AskRemovalOrder": writes(removal_order=[BOWL, SPONGE]),
        "ExecuteGrasp": "RUNNING",
    }
    return run_scripted(
        tree, {**base, **behaviours}, real_leaves=LOGIC, blackboard={"frame": _frame_at(START_POSE)}
    )


def _recovery_steps(run: Any, tick: int) -> list[str]:
    ran = run.script.ran(tick)
    return ran[ran.index("RememberNoGraspHere") :] if "RememberNoGraspHere" in ran else []


def _grasp_target(run: Any, tick: int) -> str:
    ran = run.script.ran(tick)
    return next(
        n
        for n in ran
        if n in ("GraspRemovalTarget", "GraspFocus", "GraspWhatLiesOnFocus")
        and run.script.status(tick, n) == "SUCCESS"
    )


def test_no_executable_grasp_removes_what_blocks_the_best_approach_then_replans() -> None:
    def executable(leaf: Leaf) -> Status:
        if leaf.read("current_target_id") == TARGET:
            leaf.write("approach_blockers", {"object_id": TARGET, "blockers": [SPONGE]})
            return Status.FAILURE
        return Status.SUCCESS

    run = _recovery_run({"CriteriaHold": "SUCCESS", "ExecutableGraspExists": executable})
    run.tick(3)
    assert _grasp_target(run, 0) == "GraspFocus"
    assert _recovery_steps(run, 0) == ["RememberNoGraspHere", "RemoveWhatBlocksTheApproach"]
    assert run.bb("removal_id") == SPONGE
    assert _grasp_target(run, 1) == "GraspRemovalTarget" and run.bb("current_target_id") == SPONGE
    assert run.script.ran(1)[-3:] == ["CriteriaHold", "ExecutableGraspExists", "ExecuteGrasp"]


def test_a_crowded_target_seen_from_both_views_loses_the_neighbour_that_blocks_most_bins() -> None:
    """Criteria fail at both views (every grasp's quality fell with its blocked bins): the neighbour whose
    surface blocks the most approach bins is removed before the VLM's ranking is asked; once it had no
    grasp at a view, the ranking decides there.
    """

    def crowded(leaf: Leaf) -> Status:
        leaf.write("approach_blockers", {"object_id": leaf.read("current_target_id"), "blockers": [SPONGE]})
        return Status.SUCCESS

    run = _recovery_run({"WhatCrowdsTheApproach": crowded})
    run.tick(2)
    steps = [_recovery_steps(run, t) for t in range(2)]
    assert steps[0][-2:] == ["FallbackViewUntried", "MoveToFallbackView"]
    assert steps[1][-4:] == [
        "FallbackViewUntried", "StartViewUntried", "WhatCrowdsTheApproach", "RemoveTheMostCrowding",
    ]  # fmt: skip
    assert "AskRemovalOrder" not in run.script.ran(1)
    assert run.bb("removal_id") == SPONGE
    assert run.bb("approach_blockers") == {}  # its own key: SelectGrasp's finding stays SelectGrasp's
    run.tick(2)
    assert _grasp_target(run, 2) == "GraspRemovalTarget" and run.bb("current_target_id") == SPONGE
    # the sponge has no grasp from the top (tick 2) nor the start view (tick 3): the crowding choice
    # cannot repeat it there, so the ranking names the next object
    assert run.script.ran(2)[-2:] == ["StartViewUntried", "MoveToStartView"]
    assert run.script.status(3, "RemoveTheMostCrowding") == "FAILURE"
    assert run.script.ran(3)[-2:] == ["AskRemovalOrder", "NextInRemovalOrder"]
    assert run.bb("removal_id") == BOWL


def test_without_grasps_each_object_is_looked_at_from_both_views_before_the_next_then_it_stops() -> None:
    run = _recovery_run({})
    status = run.tick(20)
    steps = [_recovery_steps(run, t) for t in range(len(run.script.ticks))]
    # tick 0, start view: the target has no grasp -> look at it from the fallback view first
    assert steps[0] == [
        "RememberNoGraspHere", "RemoveWhatBlocksTheApproach", "FallbackViewUntried", "MoveToFallbackView",
    ]  # fmt: skip
    # tick 1, from the top: none either, and the start view was tried -> the first object of the ranking
    assert steps[1][-5:] == [
        "FallbackViewUntried", "StartViewUntried", "WhatCrowdsTheApproach", "AskRemovalOrder",
        "NextInRemovalOrder",
    ]  # fmt: skip
    assert run.script.status(1, "NextInRemovalOrder") == "SUCCESS"
    assert run.bb("no_grasp_at")[1].view == "top_down"
    # tick 2: the bowl has none from the top -> back to the start view for it; tick 3: none there ->
    # the sponge, which has none at the start view (tick 4) -> the top view for it (tick 5): nothing left
    assert steps[2][-3:] == ["FallbackViewUntried", "StartViewUntried", "MoveToStartView"]
    assert steps[3][-1] == "NextInRemovalOrder" and run.script.status(3, "NextInRemovalOrder") == "SUCCESS"
    assert steps[4][-2:] == ["FallbackViewUntried", "MoveToFallbackView"]
    assert steps[5][-2:] == ["NextInRemovalOrder", "EverythingTried"]
    assert run.script.status(5, "NextInRemovalOrder") == "FAILURE"
    assert status == Status.FAILURE and len(run.script.ticks) == 7
    assert run.script.ran(6) == ["TargetHeld", "SomethingLeftToTry"]
    reason = run.bb("gave_up")
    assert "red cup, green bowl, yellow sponge from the initial view" in reason
    assert "red cup, green bowl, yellow sponge from the top_down view" in reason
    # never the same object at the same view twice
    records = [(r.object_id, r.view) for r in run.bb("no_grasp_at")]
    assert len(records) == len(set(records)) == 6
    assert run.script.all_ran().count("ReturnToStartView") == 1  # no cycle repeated the failing one


def test_the_fixed_view_ablation_tries_the_ranking_and_stops_without_moving() -> None:
    run = _recovery_run({}, tree="init_view.yaml")
    assert run.tick(20) == Status.FAILURE
    assert "MoveToFallbackView" not in run.script.all_ran() and "MoveAlongField" not in run.script.all_ran()
    assert {(r.object_id, r.view) for r in run.bb("no_grasp_at")} == {
        (TARGET, "initial"),
        (BOWL, "initial"),
        (SPONGE, "initial"),
    }


def test_a_grasp_attempt_makes_the_memory_stale_so_the_next_cycle_may_try_again() -> None:
    attempts = {"n": 0}

    def execute(leaf: Leaf) -> Status:
        attempts["n"] += 1
        leaf.write(
            "grasp_attempt", {"number": attempts["n"], "phase": "finished", "held": False, "object_id": BOWL}
        )
        return Status.FAILURE

    ready = {"n": 0}

    def bowl_once(leaf: Leaf) -> Status:  # the bowl has an executable grasp once, the attempt fails
        if leaf.read("current_target_id") == BOWL and ready["n"] == 0:
            ready["n"] += 1
            return Status.SUCCESS
        return Status.FAILURE

    run = _recovery_run(
        {"CriteriaHold": "SUCCESS", "ExecutableGraspExists": bowl_once, "ExecuteGrasp": execute}
    )
    run.tick(30)
    ran = run.script.all_ran()
    assert ran.count("ExecuteGrasp") == 1 and ran.count("ClearFailedAttempt") == 1
    assert ran.count("ReturnToStartView") == 2  # the failed attempt started a second cycle
    # the second cycle tried the target, bowl and sponge at the start view again (the scene may have changed)
    assert {(r.object_id, r.view, r.attempt) for r in run.bb("no_grasp_at")} >= {
        (TARGET, "initial", 0),
        (TARGET, "initial", 1),
    }


def test_vnbv_runs_once_per_object_then_the_look_from_the_fallback_view_is_final() -> None:
    # The field about the target stagnates without a grasp; the top view is looked from as it is (no
    # second run of the same field), then the ranked removal order; V-NBV runs again for another object.
    nbv_pose = make_transform(np.eye(3), np.array([0.35, 0.1, 0.35]))
    followed: list[object] = []

    def follow_field(leaf: Leaf) -> Status:
        followed.append(leaf.read("current_target_id"))
        leaf.write("at_stagnation", True)
        Blackboard.set("/frame", _frame_at(nbv_pose))
        return Status.SUCCESS

    tall = OrientedBox(np.array([0.5, 0.1, 0.1]), np.eye(3), np.array([0.06, 0.06, 0.2]))
    occluder = SceneObject(7, "tall box", "blue", "plain", "", tall, np.zeros((0, 3)))
    run = _recovery_run(
        {
            "AMOV3D": writes(objects=[*OBJECTS, occluder], target_id=TARGET),
            "MoveAlongField": follow_field,
            "AskRemovalOrder": writes(removal_order=[BOWL]),
        }
    )
    assert run.tick(40) == Status.FAILURE
    target_records = [(r.view, r.position_m) for r in run.bb("no_grasp_at") if r.object_id == TARGET]
    assert target_records == [("initial", (0.35, 0.1, 0.35)), ("top_down", (0.5, 0.0, 0.5))]
    assert run.script.status(1, "FieldNotFollowedYet") == "FAILURE"  # at the top view: final as it is
    assert followed.count(TARGET) == 1
    assert "everything tried" in run.bb("gave_up")
