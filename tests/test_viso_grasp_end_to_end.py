"""End to end: the shipped viso_grasp tree holds the target on two paper scenes (simulated perception).

The two fastest paper scenes (README's whole-trial table: the target held after 8-17 s of sim time).
The referee, not the tree, says whether the target is held.
"""

from __future__ import annotations

import pytest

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
