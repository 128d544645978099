"""The perception-and-grasp loop's speed on whole trials: frame-tick percentiles and real-time factor.

Run from the repository root: ``.venv/bin/python -m benchmarks.loop [--sim-time S] [--scenes A,B]``.
Each scene runs ``trees/viso_grasp.yaml`` for ``--sim-time`` seconds of sim time (no recording, no tick
log), exactly as ``visograsp run`` would. Prints one JSON line per scene on stderr (progress), then one
summary line on stdout with:

- ``frame_tick_p50_ms`` / ``frame_tick_p99_ms``: percentiles over all scenes of the wall time of the ticks
  that captured and processed a frame (render, AMOV3D, grasp generation, fusion, decisions);
  ``frame_tick_cpu_p50_ms`` / ``frame_tick_cpu_p99_ms``: the same ticks' process CPU time;
- ``render_ms``: the median bare render (``SimCamera.capture``) of each scene at the same resolution, in
  the same process, so the figures can be read with and without the simulated camera's cost;
- ``rtf_paper`` / ``rtf_20``: real-time factor (sim seconds per wall second of the whole loop: tree,
  observers and physics), the minimum over the paper scenes and over the 20-object scenes
  (``random-pile:SEED:20``, ``random-packed:SEED:20``); ``rtf_cpu_paper`` / ``rtf_cpu_20``: the same with
  the process's CPU time instead of wall time, what a machine with a core to itself would reach (the
  wall figures depend on the machine's other load);
- ``parts_cpu_ms``: median process CPU time of each part of a frame tick (render, AMOV3D, grasp
  generation, RT-UMGF fusion) on ``PART_VIEWS`` views of ``PART_SCENE`` around its initial view. CPU
  time hardly depends on what else the machine runs, so these compare across runs on a shared machine
  where the wall-time figures do not.

``--growth`` instead runs ``random-pile:SEED:N`` and ``random-packed:SEED:N`` for each N of ``--counts``
(default 5, 10, 20, 30, 40) and prints one line ``{"growth": [...]}``: per scene its object count,
frame-tick percentiles (wall and CPU) and real-time factors.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import py_trees
from threadpoolctl import threadpool_limits

from benchmarks.timing import median_ms
from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.executive.observers import TickInfo
from visograsp_bt.executive.runner import BLAS_THREADS
from visograsp_bt.executive.sim_trial_run import TrialOptions, build_services, run_trial
from visograsp_bt.scenes.resolve import resolve_scene

PAPER_SCENES = (
    "paper-1-red-cup",
    "paper-2-jello-box",
    "paper-3-pringles",
    "paper-4-baseball",
    "paper-5-green-pear",
    "paper-6-purple-cup",
    "paper-7-peach-in-cup",
    "paper-8-ball-in-cup",
)
SCENES_20 = ("random-pile:0:20", "random-packed:0:20")
GROWTH_COUNTS = (5, 10, 20, 30, 40)
RENDER_REPEATS = 10
PART_SCENE = "paper-3-pringles"
PART_VIEWS = 8
PART_REPEATS = 3


@dataclass
class _LoopTimer:
    """Observer: wall and CPU time of every frame tick, and the loop's time from the first tick to the last.

    The tree's tick CPU time comes from :func:`_tick_cpu_time`, which the observer reads after the tick.
    """

    frame_wall_ms: list[float] = field(default_factory=list)
    frame_cpu_ms: list[float] = field(default_factory=list)
    first_s: float | None = None
    first_cpu_s: float = 0.0
    first_sim_s: float = 0.0
    last_s: float = 0.0
    last_cpu_s: float = 0.0
    last_sim_s: float = 0.0

    def on_tick(self, info: TickInfo) -> None:
        """Record the tick."""
        now, cpu = time.perf_counter(), time.process_time()
        if self.first_s is None:
            self.first_s, self.first_cpu_s, self.first_sim_s = now, cpu, info.sim_time_s
        if "frame" in info.written:
            self.frame_wall_ms.append(info.wall_ms)
            self.frame_cpu_ms.append(1e3 * _LAST_TICK_CPU_S[0])
        self.last_s, self.last_cpu_s, self.last_sim_s = now, cpu, info.sim_time_s

    def close(self) -> None:
        """Nothing to release."""

    def real_time_factor(self, *, cpu: bool = False) -> float:
        """Sim seconds per wall (or process CPU) second from the first tick to the last."""
        spent = self.last_cpu_s - self.first_cpu_s if cpu else self.last_s - (self.first_s or self.last_s)
        return (self.last_sim_s - self.first_sim_s) / spent if spent > 0 else 0.0


_LAST_TICK_CPU_S = [0.0]
"""Process CPU time of the latest ``BehaviourTree.tick`` while :func:`_tick_cpu_time` is active (s)."""


@contextmanager
def _tick_cpu_time() -> Iterator[None]:
    """Measure the process CPU time of every tree tick (the runner times ticks on the wall clock only)."""
    tick = py_trees.trees.BehaviourTree.tick

    def timed(tree: py_trees.trees.BehaviourTree, *args: object, **kwargs: object) -> None:
        t0 = time.process_time()
        tick(tree, *args, **kwargs)  # type: ignore[arg-type]
        _LAST_TICK_CPU_S[0] = time.process_time() - t0

    py_trees.trees.BehaviourTree.tick = timed  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        py_trees.trees.BehaviourTree.tick = tick  # type: ignore[method-assign]


def _percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 1) if values else None


def bare_render_ms(scene_name: str) -> float:
    """Median wall time of one wrist-camera capture of the settled scene at the initial view."""
    scene, hidden = resolve_scene(scene_name)
    trial = SimTrial.create(scene, seed=0, hidden_target=hidden)
    try:
        return median_ms(trial.world.camera.capture, RENDER_REPEATS)
    finally:
        trial.world.close()


def parts_cpu_ms(scene_name: str = PART_SCENE) -> dict[str, float]:
    """Median CPU ms of render, AMOV3D, generation and fusion per frame, on views around the initial one."""
    scene, hidden = resolve_scene(scene_name)
    trial = SimTrial.create(scene, seed=0, hidden_target=hidden)
    try:
        services = build_services(trial, TrialOptions())
        world = trial.world
        T0 = trial.T_world_camera_initial
        center = T0[:3, 3] + 0.5 * T0[:3, 2]
        cpu: dict[str, list[float]] = {"render": [], "amov3d": [], "generate": [], "fuse": []}
        frames = []
        limit = threadpool_limits(limits=BLAS_THREADS, user_api="blas")  # as run_tree does
        for azimuth in np.linspace(150.0, 210.0, PART_VIEWS):
            T_world_camera = view_on_sphere(center, 0.45, 50.0, float(azimuth))
            q = world.arm.solve_ik(world.camera_pose_to_tcp(T_world_camera))
            if q is None:
                continue
            world.teleport_to_joints(q)
            t0 = time.process_time()
            frames.append(world.camera.capture())
            cpu["render"].append(time.process_time() - t0)
        for frame in frames * PART_REPEATS:
            t0 = time.process_time()
            services["amov3d"].update(frame, scene.target)
            t1 = time.process_time()
            grasps = services["grasp_generator"].generate(frame)
            t2 = time.process_time()
            services["grasp_buffer"].update(grasps, frame.stamp_s)
            t3 = time.process_time()
            cpu["amov3d"].append(t1 - t0)
            cpu["generate"].append(t2 - t1)
            cpu["fuse"].append(t3 - t2)
        limit.restore_original_limits()
        return {part: round(1e3 * float(np.median(v)), 1) for part, v in cpu.items()}
    finally:
        trial.world.close()


def run_scene(scene_name: str, sim_time_s: float) -> tuple[dict[str, object], _LoopTimer]:
    """One trial of viso_grasp on ``scene_name`` for ``sim_time_s``; its figures and the raw timer."""
    scene, hidden = resolve_scene(scene_name)
    timer = _LoopTimer()
    options = TrialOptions(max_sim_time_s=sim_time_s, progress=False, record=False)
    with _tick_cpu_time():
        result = run_trial(scene, options, None, hidden_target=hidden, observers=[timer])
    row: dict[str, object] = {
        "scene": scene_name,
        "objects": len(scene.objects),
        "frame_ticks": len(timer.frame_wall_ms),
        "frame_tick_p50_ms": _percentile(timer.frame_wall_ms, 50),
        "frame_tick_p99_ms": _percentile(timer.frame_wall_ms, 99),
        "frame_tick_cpu_p50_ms": _percentile(timer.frame_cpu_ms, 50),
        "frame_tick_cpu_p99_ms": _percentile(timer.frame_cpu_ms, 99),
        "render_ms": bare_render_ms(scene_name),
        "rtf": round(timer.real_time_factor(), 2),
        "rtf_cpu": round(timer.real_time_factor(cpu=True), 2),
        "sim_time_s": result.sim_time_s,
        "held": result.final_success,
    }
    return row, timer


def growth(counts: list[int], seed: int, sim_time_s: float) -> dict[str, object]:
    """Frame ticks and real-time factor of random piles and packs of each object count."""
    rows = []
    for n in counts:
        for kind in ("random-pile", "random-packed"):
            row, _ = run_scene(f"{kind}:{seed}:{n}", sim_time_s)
            print(json.dumps(row), file=sys.stderr, flush=True)
            rows.append({k: row[k] for k in GROWTH_KEYS})
    return {"growth": rows, "sim_time_s": sim_time_s}


GROWTH_KEYS = (
    "scene",
    "objects",
    "frame_ticks",
    "frame_tick_p50_ms",
    "frame_tick_p99_ms",
    "frame_tick_cpu_p50_ms",
    "rtf",
    "rtf_cpu",
)


def summary(names: list[str], sim_time_s: float) -> dict[str, object]:
    """Run the scenes (a JSON line each on stderr); the summary figures over all of them."""
    rows: list[dict[str, object]] = []
    wall: list[float] = []
    cpu: list[float] = []
    for name in names:
        row, timer = run_scene(name, sim_time_s)
        print(json.dumps(row), file=sys.stderr, flush=True)
        rows.append(row)
        wall += timer.frame_wall_ms
        cpu += timer.frame_cpu_ms

    def min_rtf(group: tuple[str, ...], key: str = "rtf") -> float | None:
        values = [float(r[key]) for r in rows if r["scene"] in group]  # type: ignore[arg-type]
        return min(values) if values else None

    return {
        "frame_tick_p50_ms": _percentile(wall, 50),
        "frame_tick_p99_ms": _percentile(wall, 99),
        "frame_tick_cpu_p50_ms": _percentile(cpu, 50),
        "frame_tick_cpu_p99_ms": _percentile(cpu, 99),
        "render_ms": round(float(np.median([float(r["render_ms"]) for r in rows])), 1),  # type: ignore[arg-type]
        "rtf_paper": min_rtf(PAPER_SCENES),
        "rtf_20": min_rtf(tuple(n for n in names if n.endswith(":20"))),
        "rtf_cpu_paper": min_rtf(PAPER_SCENES, "rtf_cpu"),
        "rtf_cpu_20": min_rtf(tuple(n for n in names if n.endswith(":20")), "rtf_cpu"),
        "parts_cpu_ms": parts_cpu_ms(),
        "scenes": names,
        "sim_time_s": sim_time_s,
    }


def main() -> None:
    """Run the scenes (or the growth series) and print the summary line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=15.0, help="sim seconds per scene (default 15)")
    parser.add_argument("--scenes", default=",".join(PAPER_SCENES + SCENES_20), help="comma-separated scenes")
    parser.add_argument("--growth", action="store_true", help="random piles and packs of --counts objects")
    parser.add_argument(
        "--counts",
        default=",".join(map(str, GROWTH_COUNTS)),
        help="object counts of --growth (5,10,20,30,40)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the --growth scenes (default 0)")
    args = parser.parse_args()
    if args.growth:
        counts = [int(n) for n in args.counts.split(",") if n]
        print(json.dumps(growth(counts, args.seed, args.sim_time)), flush=True)
    else:
        names = [n for n in args.scenes.split(",") if n]
        print(json.dumps(summary(names, args.sim_time)), flush=True)


if __name__ == "__main__":
    main()
