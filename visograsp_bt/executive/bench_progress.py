"""``BenchProgress``: a bench's progress bar (finished / total, elapsed, time left, running AFSR per tree)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from visograsp_bt.executive.bench_folder import row_key
from visograsp_bt.executive.metrics import scene_metrics, tree_metrics

if TYPE_CHECKING:
    from visograsp_bt.executive.bench import Job


def running_afsr(rows: Iterable[dict[str, Any]]) -> dict[str, float]:
    """AFSR so far per tree (in order of appearance): mean over its scenes of FS / N of finished trials."""
    by_tree: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for row in rows:
        tree, scene, _ = row_key(row)
        by_tree.setdefault(tree, {}).setdefault(scene, []).append(row)
    out = {}
    for tree, scenes in by_tree.items():
        afsr = tree_metrics(scene_metrics(trials) for trials in scenes.values()).afsr
        if afsr is not None:
            out[tree] = afsr
    return out


class BenchProgress:
    """A bench's progress bar on a rich console: finished / total, elapsed, time left, running AFSR.

    The time left is the remaining trials at this session's pace (its wall time per finished trial, so
    the parallelism is in it); the AFSR per tree counts the trials finished so far, earlier sessions'
    included. One line per finished trial is printed above the bar.
    """

    def __init__(self, console: Console) -> None:
        self.progress = Progress(
            TextColumn("bench"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("left {task.fields[eta]}  AFSR {task.fields[afsr]}"),
            console=console,
        )
        self.task = self.progress.add_task("bench", total=None, eta="?", afsr="–")
        self.t0 = time.perf_counter()
        self.rows: list[dict[str, Any]] = []
        self.ran = 0
        self.total = 0

    def start(self, total: int, rows: Sequence[dict[str, Any]]) -> None:
        """The bench has ``total`` trials, ``rows`` of them finished earlier."""
        self.t0 = time.perf_counter()
        self.total, self.rows = total, list(rows)
        self.progress.reset(self.task, total=total, completed=len(self.rows), eta="?", afsr=self._afsr())

    def trial(self, job: Job, row: dict[str, Any]) -> None:
        """A trial finished: print its line, advance the bar."""
        self.ran += 1
        self.rows.append(row)
        outcome = "target held" if row["final_success"] else f"not held ({row['abort_reason']})"
        self.progress.console.print(
            f"{job.tree} {job.scene} trial {job.trial}: {outcome}, {row['grasp_successes']}/"
            f"{row['grasp_attempts']} grasps, {row['wall_time_s']:.0f} s",
            markup=False,
            highlight=False,
        )
        self.progress.update(self.task, completed=len(self.rows), afsr=self._afsr())
        self.poll()

    def poll(self) -> None:
        """Refresh the time left."""
        if self.ran:
            left = (time.perf_counter() - self.t0) / self.ran * (self.total - len(self.rows))
            self.progress.update(self.task, eta=time.strftime("%H:%M:%S", time.gmtime(left)))

    def _afsr(self) -> str:
        return "  ".join(f"{tree} {afsr:.1f} %" for tree, afsr in running_afsr(self.rows).items()) or "–"
