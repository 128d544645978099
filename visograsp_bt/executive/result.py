"""``result.json``: the summary of one run, a contract for other tools (benchmarks, ``logs show``).

The keys of :class:`RunResult` are stable; tools may rely on every one of them being present.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.runner import RunOutcome

RESULT_FILE = "result.json"


@dataclass
class RunResult:
    """One run's summary.

    Attributes:
        scene: scene name.
        tree: tree file the run used.
        seed: random seed of the trial.
        target: the user's target object (label).
        final_success: whether the target was finally held.
        grasp_attempts: grasps tried (of any object).
        grasp_successes: grasps that lifted an object.
        aborted: whether the trial was aborted (four failures of one kind, an exception, Ctrl-C).
        abort_reason: why it was aborted ("" otherwise).
        events: chronological events, each a dict with at least ``t_s`` and ``kind``.
        views: camera views the run observed from (count).
        camera_path_m: length of the camera's path (m).
        sim_time_s: run time (s).
        wall_time_s: wall time (s).
        ticks: ticks executed.
        vlm_calls: questions asked of the VLM.
        end_reason: the runner's reason (``EndReason`` value).
        median_tick_ms: median wall time of a tree tick (ms), every tick counted (grasp-execution ticks
            take well under a millisecond and pull it down).
        median_frame_tick_ms: median wall time of the ticks that captured and processed a frame (ms):
            the figure for the 10 Hz budget of the perception-planning-fusion loop.
        parameters: the tree's parameters as used.
        repeated_failures: failed grasp attempts that repeated the one before (same object, region and
            side; from the tree's ``failed_grasps`` record of the executed poses).
    """

    scene: str
    tree: str
    seed: int
    target: str
    final_success: bool = False
    grasp_attempts: int = 0
    grasp_successes: int = 0
    aborted: bool = False
    abort_reason: str = ""
    events: list[dict[str, Any]] = field(default_factory=list)
    views: int = 0
    camera_path_m: float = 0.0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    ticks: int = 0
    vlm_calls: int = 0
    end_reason: str = ""
    median_tick_ms: float = 0.0
    median_frame_tick_ms: float = 0.0
    parameters: dict[str, Any] = field(default_factory=dict)
    repeated_failures: int = 0

    @classmethod
    def from_outcome(cls, outcome: RunOutcome, **fields: Any) -> RunResult:
        """A result with the runner's figures (time, ticks, end reason) filled in from ``outcome``."""
        return cls(
            sim_time_s=outcome.sim_time_s,
            wall_time_s=outcome.wall_time_s,
            ticks=outcome.ticks,
            end_reason=outcome.reason.value,
            median_tick_ms=outcome.median_tick_ms,
            **fields,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return dataclasses.asdict(self)

    def write(self, directory: Path | str) -> Path:
        """Write ``DIR/result.json`` (the folder is created if needed) and return its path."""
        path = Path(directory) / RESULT_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=str) + "\n", encoding="utf-8")
        return path

    @classmethod
    def read(cls, path: Path | str) -> RunResult:
        """Read a ``result.json`` (or the one in a run folder).

        Raises:
            UserInputError: missing file, bad JSON or missing keys.
        """
        p = Path(path)
        p = p / RESULT_FILE if p.is_dir() else p
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise UserInputError(f"{p}: cannot read ({exc.strerror})") from exc
        except json.JSONDecodeError as exc:
            raise UserInputError(f"{p}:{exc.lineno}: not valid JSON ({exc.msg})") from exc
        names = {f.name for f in dataclasses.fields(cls)}
        required = {
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }
        missing = sorted(required - set(data))
        if missing:
            raise UserInputError(f"{p}: missing key(s) {missing}")
        return cls(**{k: v for k, v in data.items() if k in names})
