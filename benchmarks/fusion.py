"""Latency of one RT-UMGF update and of the geometric grasp generator (prints one JSON line).

Run from the repository root: ``.venv/bin/python -m benchmarks.fusion``. The fusion update fuses
2,000 new grasps (half of them re-observations of buffered grasps, half new) into a buffer of 5,000;
the generator runs on a 640x480 analytic depth frame of six objects seen from the initial view.
Both run single-threaded (``OMP_NUM_THREADS=1`` is set before numpy loads). Besides wall-clock
percentiles it reports CPU-time figures (``*_cpu_*``), which stay meaningful on a shared, loaded machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import copy  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from visograsp_bt.core.types import CameraIntrinsics, GraspSet  # noqa: E402
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, INITIAL_ELEVATION_DEG, view_on_sphere  # noqa: E402
from visograsp_bt.grasping.fusion import GraspBuffer  # noqa: E402
from visograsp_bt.grasping.generator import NUM_APPROACH_BINS  # noqa: E402
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator  # noqa: E402
from visograsp_bt.grasping.synthetic import Box, Cylinder, Primitive, render_depth  # noqa: E402

BUFFER_SIZE = 5000
"""Fused grasps already in the buffer."""
NEW_GRASPS = 2000
"""Grasps of the frame being fused."""
REOBSERVED_FRACTION = 0.5
"""Share of the new grasps that re-observe a buffered grasp (within gamma_d, aligned)."""
FUSION_REPEATS = 200
"""Timed fusion updates."""
GENERATOR_REPEATS = 30
"""Timed generator calls."""
VIEW_RADIUS_M = 0.45
"""Camera distance of the initial view (m)."""

SCENE: list[Primitive] = [
    Box((0.0, 0.0), (0.05, 0.07, 0.06), yaw_rad=0.4),
    Box((0.08, 0.1), (0.04, 0.04, 0.12)),
    Box((-0.05, -0.12), (0.06, 0.03, 0.04), yaw_rad=1.1),
    Cylinder((0.1, -0.05), 0.03, 0.1),
    Cylinder((-0.08, 0.08), 0.025, 0.07),
    Cylinder((0.02, 0.2), 0.035, 0.05),
]


def _random_grasps(rng: np.random.Generator, n: int) -> GraspSet:
    mu = rng.normal(size=(n, 3))
    mu /= np.linalg.norm(mu, axis=1, keepdims=True)
    return GraspSet(
        contacts=rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.15], size=(n, 3)),
        baseline_mu=mu,
        kappa=rng.uniform(1.0, 100.0, n),
        approach_scores=rng.uniform(0.0, 1.0, (n, NUM_APPROACH_BINS)),
        widths=rng.uniform(0.01, 0.085, n),
        quality=rng.uniform(0.0, 1.0, n),
    )


def _percentiles_ms(times_s: list[float]) -> tuple[float, float]:
    a = np.asarray(times_s) * 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def bench_fusion(rng: np.random.Generator) -> dict[str, float]:
    """p50/p99 of one update of 2,000 grasps into a buffer of 5,000."""
    base = GraspBuffer(NUM_APPROACH_BINS)
    while len(base) < BUFFER_SIZE:
        base.update(_random_grasps(rng, BUFFER_SIZE - len(base)), 0.0)
    buffered = base.grasps()
    times, cpu = [], []
    proximal = []
    for i in range(FUSION_REPEATS):
        n_re = int(NEW_GRASPS * REOBSERVED_FRACTION)
        pick = rng.choice(len(buffered), size=n_re, replace=False)
        re = buffered.take(pick)
        jitter = GraspSet(
            re.contacts + rng.normal(0.0, 0.002, re.contacts.shape),
            re.baseline_mu,
            re.kappa,
            re.approach_scores,
            re.widths,
            re.quality,
        )
        fresh = _random_grasps(rng, NEW_GRASPS - n_re)
        new = GraspSet(
            *(
                np.concatenate([getattr(jitter, f), getattr(fresh, f)])
                for f in ("contacts", "baseline_mu", "kappa", "approach_scores", "widths", "quality")
            )
        )
        buf = copy.deepcopy(base)
        t0, c0 = time.perf_counter(), time.thread_time()
        stats = buf.update(new, 0.1 * (i + 1))
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        proximal.append(stats.proximal)
    p50, p99 = _percentiles_ms(times)
    return {
        "fusion_update_p50_ms": p50,
        "fusion_update_p99_ms": p99,
        "fusion_update_cpu_p99_ms": _percentiles_ms(cpu)[1],
        "fusion_proximal_mean": float(np.mean(proximal)),
    }


def bench_generator() -> dict[str, float]:
    """p50/p99 of the geometric generator on a 640x480 frame."""
    intr = CameraIntrinsics.femto_mega(640, 480)
    frame = render_depth(
        SCENE,
        intr,
        view_on_sphere([0.0, 0.0, 0.03], VIEW_RADIUS_M, INITIAL_ELEVATION_DEG, INITIAL_AZIMUTH_DEG),
    )
    gen = GeometricGraspGenerator()
    gen.generate(frame)
    times, cpu = [], []
    n = 0
    for _ in range(GENERATOR_REPEATS):
        t0, c0 = time.perf_counter(), time.thread_time()
        n = len(gen.generate(frame))
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    p50, p99 = _percentiles_ms(times)
    return {
        "generator_p50_ms": p50,
        "generator_p99_ms": p99,
        "generator_cpu_p50_ms": _percentiles_ms(cpu)[0],
        "generator_grasps": n,
    }


def main() -> None:
    """Run both measurements and print one JSON line."""
    rng = np.random.default_rng(0)
    result: dict[str, float] = {"buffer_size": BUFFER_SIZE, "new_grasps": NEW_GRASPS}
    result.update(bench_fusion(rng))
    result.update(bench_generator())
    print(json.dumps(result))


if __name__ == "__main__":
    main()
