"""Validity and cost of the hidden-target scene generator (prints one JSON object).

Run: ``.venv/bin/python -m benchmarks.occluded_scenes [--per-kind 84] [--first-seed 100] [--lines FILE]``
(``--summarize FILE...`` summarises earlier ``--lines`` files).
For every kind and seed it generates ``occluded:KIND:SEED`` as the commands do (candidate draws checked
in simulation, :func:`drivers.pybullet.occluded_check.generate_occluded_scene`) and reports per kind:
scenes generated, candidate draws tried, the share of candidates that load and settle (spawn without
overlap, at rest, nothing moved more than 15 mm or off the table) and the share that also hide the
target, why the others were refused, the returned scenes' target visibility (max, median), object
counts, and generation time per scene (wall and CPU, median and p99). Every returned scene is then
set up again as trial 0 and its target visibility re-measured (it must repeat exactly and stay
<= 30 %). The default seeds (100+) are neither the dev (0-9) nor the test (1000+) suite's.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from drivers.pybullet.occluded_check import DrawCheckSettings, check_draw, generate_occluded_scene
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.occluded import OCCLUDED_KINDS


def _reason_class(reason: str) -> str:
    for key in ("interpenetrate", "fell off", "did not come to rest", "moved", "outside the start view"):
        if key in reason:
            return key
    return "target too visible" if "visible" in reason else reason[:40]


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["ok"]]
    draws = sum(r["draws"] for r in rows)
    reasons: Counter[str] = Counter()
    for r in rows:
        reasons.update(r["refused"])
    loads = draws - sum(
        v for k, v in reasons.items() if k != "target too visible" and k != "outside the start view"
    )
    wall = np.array([r["seconds"] for r in ok]) if ok else np.zeros(1)
    cpu = np.array([r["cpu_seconds"] for r in ok]) if ok else np.zeros(1)
    vis = np.array([r["visible"] for r in ok]) if ok else np.zeros(1)
    return {
        "scenes": len(rows),
        "generated": len(ok),
        "recheck_equal": sum(r.get("recheck_equal", False) for r in ok),
        "candidate_draws": draws,
        "candidates_load_and_settle": round(loads / max(draws, 1), 3),
        "candidates_valid": round(len(ok) / max(draws, 1), 3),
        "refused": dict(reasons),
        "target_visible_max": round(float(vis.max()), 3),
        "target_visible_median": round(float(np.median(vis)), 3),
        "objects_min_max": [
            min((r["objects"] for r in ok), default=0),
            max((r["objects"] for r in ok), default=0),
        ],
        "seconds_median": round(float(np.median(wall)), 2),
        "seconds_p99": round(float(np.percentile(wall, 99)), 2),
        "cpu_seconds_median": round(float(np.median(cpu)), 2),
        "cpu_seconds_p99": round(float(np.percentile(cpu, 99)), 2),
    }


def main() -> None:
    """Generate, re-check, print the summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-kind", type=int, default=84, help="seeds per kind (default 84: 504 scenes)")
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--kinds", default=",".join(OCCLUDED_KINDS))
    parser.add_argument("--lines", type=Path, help="append one JSON line per scene here as it finishes")
    parser.add_argument(
        "--summarize", type=Path, nargs="+", metavar="LINES", help="only summarise earlier --lines files"
    )
    args = parser.parse_args()
    if args.summarize:
        done = [json.loads(line) for path in args.summarize for line in path.read_text().splitlines()]
        kinds = list(dict.fromkeys(r["kind"] for r in done))
        summary = {k: _summary([r for r in done if r["kind"] == k]) for k in kinds} | {"all": _summary(done)}
        print(json.dumps(summary, indent=1))
        return
    settings = DrawCheckSettings()
    rows: dict[str, list[dict[str, Any]]] = {kind: [] for kind in args.kinds.split(",")}
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.per_kind):  # kinds interleaved
        for kind in rows:
            row: dict[str, Any] = {"kind": kind, "seed": seed}
            try:
                g = generate_occluded_scene(kind, seed, settings=settings)
                again = check_draw(g.scene, g.verdicts[-1].attempt, settings)
                row |= {
                    "ok": True,
                    "draws": len(g.verdicts),
                    "refused": [_reason_class(v.reason) for v in g.verdicts[:-1]],
                    "visible": g.visible_fraction,
                    "recheck_equal": again.valid and again.visible_fraction == g.visible_fraction,
                    "objects": len(g.scene.objects),
                    "seconds": g.seconds,
                    "cpu_seconds": g.cpu_seconds,
                }
            except UserInputError as exc:
                row |= {"ok": False, "draws": settings.max_draws, "refused": [], "error": str(exc)}
            rows[kind].append(row)
            if args.lines is not None:
                with args.lines.open("a", encoding="utf-8") as f:
                    f.write(json.dumps(row) + "\n")
    out: dict[str, Any] = {kind: _summary(r) for kind, r in rows.items()}
    out["all"] = _summary([r for rs in rows.values() for r in rs])
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
