"""What the recording costs a real trial, and proof that it does not change what the tree sees.

Run from the repository root: ``.venv/bin/python -m benchmarks.recording [--scene S] [--sim-time T]``.
The same trial (scene, seed, tree) runs twice, without and with ``run.mcap`` (robot feed, 5 Hz images
peeked from the camera while the tree captures none, TF every tick, ground truth on /sim/). Prints one
JSON line: wall and CPU seconds of each trial, the recording's cost per tick (difference of the two,
over the ticks), the median and p99 of the tree's own tick (from ticks.jsonl), image and TF rates over
run time, the file size per simulated minute, and whether both tick logs are identical apart from the
wall-clock fields (same statuses, same blackboard writes: the recording changed nothing the tree saw).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from visograsp_bt.executive.mcap_summary import summarise_mcap
from visograsp_bt.executive.sim_trial_run import TrialOptions, run_trial
from visograsp_bt.scenes.resolve import resolve_scene

WALL_FIELDS = ("wall_ms",)
"""Fields of a tick line that measure the machine, not the run."""


def trial(scene_name: str, sim_time_s: float, record: bool, out: Path) -> dict[str, Any]:
    """Run one trial; its wall/CPU time and its tick lines."""
    scene, hidden = resolve_scene(scene_name)
    options = TrialOptions(max_sim_time_s=sim_time_s, progress=False, record=record)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = run_trial(scene, options, out, hidden_target=hidden)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    lines = [json.loads(line) for line in (out / "ticks.jsonl").read_text().splitlines()]
    ticks = [line for line in lines if "tick" in line]
    return {"wall_s": wall, "cpu_s": cpu, "ticks": ticks, "result": result}


def main() -> None:
    """Run both trials and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="paper-1-red-cup")
    parser.add_argument("--sim-time", type=float, default=12.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        off = trial(args.scene, args.sim_time, False, Path(tmp) / "off")
        on = trial(args.scene, args.sim_time, True, Path(tmp) / "on")
        summary = summarise_mcap(Path(tmp) / "on" / "run.mcap")
        size_mb = (Path(tmp) / "on" / "run.mcap").stat().st_size / 1e6
    n = len(on["ticks"])
    counts = {t.topic: t.count for t in summary.topics}
    tree_ms = np.array([t["wall_ms"] for t in on["ticks"]])
    strip = [
        [{k: v for k, v in t.items() if k not in WALL_FIELDS} for t in run["ticks"]] for run in (off, on)
    ]
    sim_s = on["result"].sim_time_s
    print(
        json.dumps(
            {
                "scene": args.scene,
                "sim_time_s": sim_s,
                "ticks": n,
                "grasp_attempts": on["result"].grasp_attempts,
                "wall_s": {"no_record": round(off["wall_s"], 2), "record": round(on["wall_s"], 2)},
                "cpu_s": {"no_record": round(off["cpu_s"], 2), "record": round(on["cpu_s"], 2)},
                "recording_ms_per_tick": {
                    "wall": round((on["wall_s"] - off["wall_s"]) * 1e3 / n, 2),
                    "cpu": round((on["cpu_s"] - off["cpu_s"]) * 1e3 / n, 2),
                },
                "tree_tick_ms_with_recording": {
                    "median": round(float(np.median(tree_ms)), 2),
                    "p99": round(float(np.percentile(tree_ms, 99)), 2),
                },
                "color_hz": round(counts.get("/camera/color", 0) / sim_s, 2),
                "points_hz": round(counts.get("/camera/points", 0) / sim_s, 2),
                "tf_hz": round(counts.get("/tf", 0) / sim_s, 2),
                "mb_per_sim_minute": round(size_mb * 60.0 / sim_s, 1),
                "tick_logs_identical": strip[0] == strip[1],
            }
        )
    )


if __name__ == "__main__":
    main()
