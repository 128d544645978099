"""Where a trial's sim time goes: seconds per phase of the grasp cycle, from the trials' tick logs.

    python -m benchmarks.where_time_goes BENCH_DIR [BENCH_DIR ...]

Each tick's tip (the deepest running node) names the phase it works in: the first of :data:`PHASES` on
the tip's path; a tick whose tip names none (a tick between two nodes) stays in the phase before it. A
tick interval counts for the phase of the tick that starts it. Prints, per tree, the mean sim seconds per
phase over all trials and over the trials that did not hold the target (a 60 s budget that ran out shows
where it went: looking, V-NBV, or grasping and placing). Works on the shipped trees' node names.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from collections.abc import Iterable

from benchmarks.tick_logs import trial_logs

PHASES = (
    "ReturnToStartView",
    "FollowVNBV",
    "LookFromFallbackView",
    "LookFromStartView",
    "RemoveWhatBlocksTheApproach",
    "RemoveWhatCrowdsTheApproach",
    "RemoveNextInRankedOrder",
    "GraspAndRelease",
)
OTHER = "other"


def phase_seconds(ticks: Iterable[dict]) -> dict[str, float]:
    """Sim seconds per phase (see the module docstring) of one trial's ticks, in order."""
    seconds: dict[str, float] = defaultdict(float)
    phase, start = OTHER, None
    for tick in ticks:
        if start is not None:
            seconds[phase] += float(tick["t_s"]) - start
        tip = tick.get("tip") or ""
        phase = next((p for p in PHASES if f"/{p}" in f"/{tip}"), phase)
        start = float(tick["t_s"])
    return dict(seconds)


def _mean(trials: list[dict[str, float]]) -> str:
    if not trials:
        return "-"
    total: dict[str, float] = defaultdict(float)
    for trial in trials:
        for phase, s in trial.items():
            total[phase] += s
    ranked = sorted(total.items(), key=lambda item: -item[1])
    return ", ".join(f"{p} {s / len(trials):.1f}" for p, s in ranked if s > 0)


def main(dirs: list[str]) -> int:
    """Print, per tree of each bench folder, the mean sim seconds per phase (all trials, lost trials)."""
    every: dict[str, list[dict[str, float]]] = defaultdict(list)
    lost: dict[str, list[dict[str, float]]] = defaultdict(list)
    for trial in trial_logs(dirs):
        seconds = phase_seconds(trial.ticks)
        every[trial.tree].append(seconds)
        if not trial.held:
            lost[trial.tree].append(seconds)
    for tree in sorted(every):
        print(f"{tree}: {len(every[tree])} trials, mean sim s per phase: {_mean(every[tree])}")
        print(f"{tree}: {len(lost[tree])} not held, mean sim s per phase: {_mean(lost[tree])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
