"""Hand-eye calibration error in simulation versus image noise and pose count (JSON lines and a table).

Run: ``.venv/bin/python -m benchmarks.hand_eye_accuracy [--seeds N]``. Each cell of the grid runs
``visograsp calibrate hand-eye --sim --poses P --noise SIGMA --seed S`` for seeds ``0..N-1`` (each seed
draws another true camera mount, 5 mm and 2 deg from the drawings, another noise pattern and another
shift of the view plan) and reports the median and the largest rotation and translation error against
the true mount, and the median board residual.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import time

import numpy as np

from visograsp_bt.cli import main

NOISE_SIGMAS = (0.0, 2.0, 5.0)
"""Image noise levels (grey levels)."""
POSE_COUNTS = (5, 10, 20)
"""Numbers of planned views."""


def _run(poses: int, noise: float, seed: int) -> dict[str, float]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(
            [
                "calibrate",
                "hand-eye",
                "--sim",
                "--poses",
                str(poses),
                "--noise",
                str(noise),
                "--seed",
                str(seed),
            ]
        )
    if code != 0:
        raise RuntimeError(f"calibrate hand-eye exited {code} for poses={poses} noise={noise} seed={seed}")
    result: dict[str, float] = json.loads(out.getvalue())
    return result


def main_benchmark() -> None:
    """Run the grid and print one JSON line per run, then the summary table in Markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seeds", type=int, default=3, help="seeds per grid cell")
    args = parser.parse_args()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    rows = []
    for noise in NOISE_SIGMAS:
        for poses in POSE_COUNTS:
            runs = []
            for seed in range(args.seeds):
                t0, c0 = time.perf_counter(), time.process_time()
                r = _run(poses, noise, seed)
                r["wall_s"], r["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
                print(
                    json.dumps(
                        {
                            k: r[k]
                            for k in (
                                "poses",
                                "noise_sigma",
                                "seed",
                                "method",
                                "rotation_error_deg",
                                "translation_error_mm",
                                "residual_mm",
                                "wall_s",
                                "cpu_s",
                            )
                        }
                    )
                )
                runs.append(r)
            rot = [r["rotation_error_deg"] for r in runs]
            trans = [r["translation_error_mm"] for r in runs]
            rows.append(
                f"| {noise:g} | {poses} | {np.median(rot):.3f} / {max(rot):.3f} | "
                f"{np.median(trans):.2f} / {max(trans):.2f} | "
                f"{np.median([r['residual_mm'] for r in runs]):.2f} |"
            )
    print(f"\ncommit {commit}, {args.seeds} seeds per row, 640x480, board 7x5 x 40 mm")
    print(
        "| noise (grey levels) | poses | rotation error deg (median / max) "
        "| translation error mm (median / max) | residual mm (median) |"
    )
    print("|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main_benchmark()
