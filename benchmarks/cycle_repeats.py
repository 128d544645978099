"""Count grasp cycles that ended in the same failure as the cycle before, from a bench folder's tick logs.

    python -m benchmarks.cycle_repeats BENCH_DIR [BENCH_DIR ...]

Works on any tree whose cycle node is named ``GraspCycle`` (the shipped trees, old and new), from the
``ticks.jsonl`` of every trial: a cycle starts when ``GraspCycle`` starts RUNNING and ends when it
leaves RUNNING. A cycle *failed* when it ended in FAILURE (nothing grasped in its budget) or in a
released failed attempt (``ClearFailedAttempt``). Its failure is the tree path at which it ended (which
names the waiting or failing node, and so the view for the fixed-view waits) and the last object it
worked on (``current_target_id``). A *repeat* is a failed cycle whose failure equals the one of the
cycle just before it. Prints, per tree, the trials with at least one repeat and the repeats in all.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from collections.abc import Iterable

from benchmarks.tick_logs import trial_logs

CYCLE = "/GraspCycle"
FAILED_ATTEMPT = "ClearFailedAttempt"


def cycle_failures(ticks: Iterable[dict]) -> list[tuple[str, str] | None]:
    """Per cycle, in order: (end path, object) for a failed cycle, None for one that did not fail."""
    out: list[tuple[str, str] | None] = []
    target, running, failed_attempt = "None", False, False
    for tick in ticks:
        target = str(tick.get("written", {}).get("current_target_id", target))
        for change in tick.get("changes", []):
            if not change["path"].endswith(CYCLE):
                continue
            if change["to"] == "RUNNING" and change["from"] != "RUNNING":
                running, failed_attempt = True, False
            elif running and change["from"] == "RUNNING" and change["to"] != "RUNNING":
                running = False
                if change["to"] == "FAILURE" or failed_attempt:
                    out.append((tick["tip"], target))
                else:
                    out.append(None)
        if FAILED_ATTEMPT in tick.get("tip", ""):
            failed_attempt = True
    return out


def repeats(failures: list[tuple[str, str] | None]) -> int:
    """Failed cycles equal to the failed cycle just before them."""
    return sum(1 for a, b in zip(failures, failures[1:], strict=False) if a is not None and a == b)


def main(dirs: list[str]) -> int:
    """Print the counts of each bench folder's trials, per tree."""
    per_tree: dict[str, list[int]] = defaultdict(list)
    for trial in trial_logs(dirs):
        per_tree[trial.tree].append(repeats(cycle_failures(trial.ticks)))
    for tree, counts in sorted(per_tree.items()):
        with_repeat = sum(1 for c in counts if c)
        print(
            f"{tree}: {with_repeat}/{len(counts)} trials with a repeated failing cycle, {sum(counts)} repeats"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
