"""The trials of bench folders as their tick logs: what the tick-log benchmarks iterate over."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class TrialLog:
    """One trial of a bench folder (``runs/TREE/SCENE/trial-K``).

    Attributes:
        tree: the tree's name (its folder under ``runs/``).
        ticks: the tick records of ``ticks.jsonl``, in order (the header left out).
        held: whether its ``result.json`` says the target was held (False when there is none).

    """

    tree: str
    ticks: list[dict[str, Any]]
    held: bool


def trial_logs(dirs: list[str]) -> Iterator[TrialLog]:
    """Every trial with a tick log in the bench folders ``dirs``, sorted by path within each folder."""
    for directory in dirs:
        for log in sorted(Path(directory).glob("runs/*/*/*/ticks.jsonl")):
            lines = [json.loads(x) for x in log.read_text(encoding="utf-8").splitlines() if x.strip()]
            result = log.with_name("result.json")
            held = result.is_file() and bool(
                json.loads(result.read_text(encoding="utf-8")).get("final_success")
            )
            yield TrialLog(log.parts[-4], [line for line in lines if "tick" in line], held)
