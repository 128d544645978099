"""``ProgressPrinter``: an observer showing a run's progress on the terminal (one line per change)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TextIO

from visograsp_bt.executive.observers import TickInfo, summarise


class ProgressPrinter:
    """Prints a line whenever the running branch (the tip's parent path) or a watched key changes.

    Line: ``t=  12.3 s  tick  123  RUNNING  Root/Execute/Approach  current_target=red cup  attempts=1``.

    Args:
        keys: blackboard keys to show (e.g. the current target and the attempt counters).
        stream: where to print (stderr by default, so stdout stays clean for results).
    """

    def __init__(self, keys: Sequence[str] = (), stream: TextIO | None = None) -> None:
        self.keys = tuple(keys)
        self.stream = stream or sys.stderr
        self._last: tuple[object, ...] | None = None

    def on_tick(self, info: TickInfo) -> None:
        """Print when the branch, root status or a watched key changed since the last line."""
        branch = info.tip.rsplit("/", 1)[0] if "/" in info.tip else info.tip
        values = tuple(str(summarise(info.blackboard.get(k))) for k in self.keys)
        state = (branch, info.root_status, values)
        if state == self._last:
            return
        self._last = state
        shown = "  ".join(f"{k}={v}" for k, v in zip(self.keys, values, strict=True))
        line = (
            f"t={info.sim_time_s:7.1f} s  tick {info.tick:5d}  {info.root_status.name:8s} {branch}  {shown}"
        )
        print(line.rstrip(), file=self.stream, flush=True)

    def close(self) -> None:
        """Nothing to release."""
