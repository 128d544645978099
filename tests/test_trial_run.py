"""A short end-to-end trial: the real tree on a paper scene, with all its files."""

from __future__ import annotations

import json
from pathlib import Path

from visograsp_bt.executive.mcap_summary import summarise_mcap
from visograsp_bt.executive.result import RESULT_FILE
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.schema import load_scene

RESULT_KEYS = {
    "scene", "tree", "seed", "target", "final_success", "grasp_attempts", "grasp_successes", "aborted",
    "abort_reason", "events", "views", "camera_path_m", "sim_time_s", "wall_time_s", "ticks", "vlm_calls",
}


def test_short_trial_writes_result_ticks_and_recording(tmp_path: Path) -> None:
    scene = load_scene("paper-3-pringles")
    options = TrialOptions(max_sim_time_s=2.0, progress=False, record=True)
    result = run_trial(scene, options, tmp_path)
    data = json.loads((tmp_path / RESULT_FILE).read_text())
    assert RESULT_KEYS <= set(data)
    assert data["scene"] == "paper-3-pringles" and data["target"] == "pringles can"
    assert result.ticks == 20 and abs(result.sim_time_s - 2.0) < 1e-6
    # The first 2 s observe from the start view: frame ticks were timed.
    assert result.median_frame_tick_ms > 0.0 and data["median_frame_tick_ms"] == result.median_frame_tick_ms
    assert not result.final_success and result.aborted and "max sim time" in result.abort_reason
    lines = [json.loads(line) for line in (tmp_path / "ticks.jsonl").read_text().splitlines()]
    ticks = [line for line in lines if "tick" in line]
    assert len(ticks) == 20
    assert ticks[1]["t_s"] == 0.1  # one period of sim time per tick
    written = set().union(*(t["written"].keys() for t in ticks))
    assert {"frame", "objects", "fused_grasps", "focus_id", "current_target_id"} <= written
    summary = summarise_mcap(tmp_path / "run.mcap")
    topics = {t.topic for t in summary.topics}
    assert {"/camera/color", "/objects", "/grasps", "/tree/state"} <= topics
    assert 0.0 <= summary.start_s <= summary.end_s <= 2.0  # recorded on sim time, not wall time
