"""benchmarks.cycle_repeats: failed cycles equal to the one before are counted from tick logs."""

from __future__ import annotations

from typing import Any

from benchmarks.cycle_repeats import cycle_failures, repeats

CYCLE = "Fetch/Retry/GraspCycle"


def _tick(tip: str, *changes: tuple[str, str], target: int | None = None) -> dict[str, Any]:
    written = {} if target is None else {"current_target_id": str(target)}
    return {
        "tick": 1,
        "tip": tip,
        "changes": [{"path": CYCLE, "from": a, "to": b} for a, b in changes],
        "written": written,
    }


def test_a_wait_that_ends_two_cycles_the_same_way_is_a_repeat() -> None:
    wait = f"{CYCLE}/SeekBudget/Switch/GraspNewTargetWhenReady"
    ticks = [
        _tick(f"{CYCLE}/Return", ("INVALID", "RUNNING")),
        _tick(wait, target=4),
        _tick(wait, ("RUNNING", "FAILURE")),
        _tick(f"{CYCLE}/Return", ("FAILURE", "RUNNING")),
        _tick(wait, ("RUNNING", "FAILURE")),
        _tick(f"{CYCLE}/Return", ("FAILURE", "RUNNING")),
        _tick(f"{CYCLE}/GraspAndRelease/ClearFailedAttempt", target=5),
        _tick(f"{CYCLE}/GraspAndRelease/ClearFailedAttempt", ("RUNNING", "SUCCESS")),
        _tick(f"{CYCLE}/Return", ("SUCCESS", "RUNNING")),
        _tick(f"{CYCLE}/GraspAndRelease/GraspHeld/PlaceAside", ("RUNNING", "SUCCESS")),
    ]
    failures = cycle_failures(ticks)
    assert failures == [(wait, "4"), (wait, "4"), (f"{CYCLE}/GraspAndRelease/ClearFailedAttempt", "5"), None]
    assert repeats(failures) == 1
    assert repeats([None, None]) == 0
