"""benchmarks.where_time_goes: a trial's sim time is split by the phase its tick tips name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.where_time_goes import main, phase_seconds

CYCLE = "FetchTarget/Retry/GraspCycle"


def _tick(t_s: float, tip: str) -> dict[str, object]:
    return {"tick": 1, "t_s": t_s, "tip": tip}


def test_each_interval_counts_for_the_phase_its_tick_names_and_gaps_keep_the_last() -> None:
    ticks = [
        _tick(0.0, f"{CYCLE}/ReturnToStartView"),
        _tick(2.0, f"{CYCLE}/SeekBudget/SeekGrasp/ImproveViewUntilFinal/FollowVNBV/MoveAlongField"),
        _tick(5.0, ""),  # between two nodes: still V-NBV
        _tick(6.0, f"{CYCLE}/SeekBudget/Recover/NextStrategy/LookFromFallbackView/MoveToFallbackView"),
        _tick(7.5, f"{CYCLE}/GraspAndRelease/GraspHeld/ExecuteGrasp"),
        _tick(14.0, f"{CYCLE}/ReturnToStartView"),
    ]
    seconds = phase_seconds(ticks)
    assert seconds == {
        "ReturnToStartView": 2.0,
        "FollowVNBV": 4.0,
        "LookFromFallbackView": 1.5,
        "GraspAndRelease": 6.5,
    }
    # A node whose name only ends like a phase's is not that phase.
    assert phase_seconds([_tick(0.0, "X/MyFollowVNBV"), _tick(1.0, "")]) == {"other": 1.0}


def test_main_reports_all_and_lost_trials_per_tree(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for scene, held in (("a", True), ("b", False)):
        run = tmp_path / "runs" / "viso_grasp" / scene / "trial-0"
        run.mkdir(parents=True)
        lines = [
            {"header": {}},
            _tick(0.0, f"{CYCLE}/GraspAndRelease"),
            _tick(4.0, f"{CYCLE}/ReturnToStartView"),
        ]
        (run / "ticks.jsonl").write_text("\n".join(json.dumps(x) for x in lines) + "\n", encoding="utf-8")
        (run / "result.json").write_text(json.dumps({"final_success": held}), encoding="utf-8")
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "viso_grasp: 2 trials, mean sim s per phase: GraspAndRelease 4.0" in out
    assert "viso_grasp: 1 not held, mean sim s per phase: GraspAndRelease 4.0" in out
