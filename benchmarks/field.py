"""Micro-benchmark of the V-NBV field query (prints one JSON object).

Run: ``.venv/bin/python -m benchmarks.field``. Reports the median time of one single-point query
(:meth:`VelocityField.velocity`, what a leaf does every tick) and the per-point cost of a batch query
(what a plot does), for one and three occluder boxes (9 and 27 occluder points), and the steps that
:func:`follow_field` needs to stagnate from random starts above 45° (10 Hz ticks at 0.15 m/s).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from visograsp_bt.core.types import OrientedBox
from visograsp_bt.planning.velocity_field import Hemisphere, VelocityField
from visograsp_bt.planning.view_motion import MotionParams, follow_field

REPEATS = 2000
"""Timed calls per measurement."""
BATCH_SIZE = 1000
"""Query points of the batch measurement."""
CONVERGENCE_STARTS = 100
"""Random starts of the convergence measurement."""


def _median_us(fn: Callable[[], object], repeats: int) -> float:
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def _field(num_boxes: int) -> VelocityField:
    target = np.array([0.0, 0.0, 0.03])
    boxes = [
        OrientedBox(
            np.array([-0.08 * np.cos(a), 0.08 * np.sin(a), 0.1]), np.eye(3), np.array([0.04, 0.1, 0.2])
        )
        for a in np.linspace(-0.6, 0.6, num_boxes)
    ]
    return VelocityField.from_boxes(target, boxes, Hemisphere(target))


def main() -> None:
    """Measure and print the JSON figures."""
    rng = np.random.default_rng(0)
    result: dict[str, object] = {"repeats": REPEATS, "batch_size": BATCH_SIZE}
    for num_boxes in (1, 3):
        field = _field(num_boxes)
        x = field.sphere.point(np.pi / 4, np.pi)
        batch = field.sphere.project(field.sphere.center_world + rng.normal(size=(BATCH_SIZE, 3)))
        starts = [
            field.sphere.point(e, a)
            for e, a in zip(
                rng.uniform(np.pi / 4, np.radians(89.0), CONVERGENCE_STARTS),
                rng.uniform(-np.pi, np.pi, CONVERGENCE_STARTS),
                strict=True,
            )
        ]
        paths = [follow_field(field, x) for x in starts]
        steps = np.array([len(p.steps) for p in paths])
        result[f"{num_boxes}_box"] = {
            "stagnated": int(sum(p.reached_stagnation for p in paths)),
            "starts": CONVERGENCE_STARTS,
            "steps_median": float(np.median(steps)),
            "steps_max": int(steps.max()),
            "max_steps_bound": MotionParams().max_steps,
            "occluder_points": field.num_points,
            "single_query_median_us": round(_median_us(partial(field.velocity, x), REPEATS), 2),
            "batch_per_point_median_us": round(
                _median_us(partial(field.velocity_batch, batch), REPEATS // 20) / BATCH_SIZE, 3
            ),
        }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
