"""End to end: the shipped viso_grasp tree holds the target on two paper scenes (simulated perception).

The two fastest paper scenes (README's whole-trial table: the target held after 8-17 s of sim time).
The referee, not the tree, says whether the target is held.
"""

from __future__ import annotations

import multiprocessing

import pytest

from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.schema import load_scene


@pytest.mark.parametrize("scene_name", ["paper-8-ball-in-cup", "paper-3-pringles"])
def test_viso_grasp_holds_the_target(scene_name: str) -> None:
    result = run_trial(
        load_scene(scene_name), TrialOptions(max_sim_time_s=25.0, progress=False, record=False), None
    )
    assert result.final_success, result.abort_reason
    assert not result.aborted and result.grasp_attempts >= 1 and result.sim_time_s < 25.0
    # Each attempt carries what the robot itself reported beside the referee's verdict.
    last = [e for e in result.events if e["kind"] == "grasp_attempt"][-1]
    assert last["target_grasped"], last
    assert (last["robot"]["phase"], last["robot"]["error"]) == ("lifting", "none"), last  # ended lifting


def test_grasps_in_a_child_process_give_the_same_trial_and_the_child_ends_with_it() -> None:
    def run(grasp_process: bool) -> RunResult:
        options = TrialOptions(max_sim_time_s=25.0, progress=False, record=False, grasp_process=grasp_process)
        return run_trial(load_scene("paper-3-pringles"), options, None)

    child, inline = run(True), run(False)
    assert not multiprocessing.active_children()  # run_trial closed the generator's process
    assert (child.sim_time_s, child.ticks, child.grasp_attempts) == (
        inline.sim_time_s,
        inline.ticks,
        inline.grasp_attempts,
    )
    strip = ("t_wall_s", "wall_s")
    assert [{k: v for k, v in e.items() if k not in strip} for e in child.events] == [
        {k: v for k, v in e.items() if k not in strip} for e in inline.events
    ]
