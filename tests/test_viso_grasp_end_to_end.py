"""End to end: the shipped viso_grasp tree holds the target on two paper scenes (simulated perception).

The two fastest paper scenes (README's whole-trial table: the target held after 8-17 s of sim time).
The referee, not the tree, says whether the target is held.
"""

from __future__ import annotations

import re
import shutil
import textwrap
from pathlib import Path

import pytest

from visograsp_bt import REPO_ROOT
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.schema import load_scene

TREES = REPO_ROOT / "trees"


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


def test_the_concurrent_perception_gives_the_trial_of_the_sequential_one(tmp_path: Path) -> None:
    """AMOV3D and grasp generation on two threads (``Concurrent`` PerceiveFrame) change nothing but time."""
    for tree in TREES.glob("*.yaml"):
        shutil.copy(tree, tmp_path / tree.name)
    common = (tmp_path / "common.yaml").read_text()
    concurrent = re.search(r"\n( +)- Concurrent:\n.*?children:\n(.*?GenerateGrasps\}\n)", common, re.S)
    assert concurrent is not None, "common.yaml's PerceiveFrame moved: update this test"
    leaves = textwrap.dedent(concurrent.group(2))
    sequential = textwrap.indent(leaves, concurrent.group(1))
    (tmp_path / "common.yaml").write_text(common.replace(concurrent.group(0)[1:], sequential))

    def run(tree: Path) -> RunResult:
        options = TrialOptions(tree=tree, max_sim_time_s=25.0, progress=False, record=False)
        return run_trial(load_scene("paper-3-pringles"), options, None)

    both, one_by_one = run(TREES / "viso_grasp.yaml"), run(tmp_path / "viso_grasp.yaml")
    assert "Concurrent" not in (tmp_path / "common.yaml").read_text()
    assert (both.sim_time_s, both.ticks, both.grasp_attempts, both.final_success) == (
        one_by_one.sim_time_s,
        one_by_one.ticks,
        one_by_one.grasp_attempts,
        one_by_one.final_success,
    )
    assert [e for e in both.events if e["kind"] == "grasp_attempt"] == [
        e for e in one_by_one.events if e["kind"] == "grasp_attempt"
    ]
