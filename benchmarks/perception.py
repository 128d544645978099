"""Latency of one AMOV3D update on a paper scene with the simulated backends (prints one JSON line).

Run from the repository root: ``.venv/bin/python -m benchmarks.perception [--scene NAME]``. The frames
are rendered once, before timing: the arm is teleported along the ``visograsp perceive`` view path
(``VIEWS`` views around the scene, so the camera moves between frames and O' grows and merges), and
each frame is stored with its segmentation. Then ``PASSES`` fresh pipelines each run over all frames;
every ``Amov3D.update`` is timed. Besides wall-clock percentiles it reports the CPU time of the update
(``*_cpu_*``, meaningful on a shared, loaded machine) and the median seconds per stage.
Single-threaded (``OMP_NUM_THREADS=1`` is set before numpy loads).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from visograsp_bt.core.types import InstanceSegmentation, RGBDFrame  # noqa: E402

DEFAULT_SCENE = "paper-3-pringles"
"""Seven objects, the scene of the perceive figures in docs/amov3d.md."""
VIEWS = 12
"""Views along the perceive path (frames per pass)."""
PASSES = 4
"""Fresh pipelines run over the frames (timed updates = VIEWS * PASSES)."""


def _frames(scene_name: str) -> tuple[str, str, list[tuple[RGBDFrame, InstanceSegmentation]]]:
    """(scene name, target, [(frame, its segmentation)]) along the perceive view path."""
    from drivers.pybullet.scene_builder import INITIAL_VIEW_RADIUS_M, workspace_center
    from drivers.pybullet.trial import SimTrial
    from visograsp_bt.cli.perceive_cmd import view_path
    from visograsp_bt.scenes.schema import load_scene

    scene = load_scene(scene_name)
    trial = SimTrial.create(scene, seed=0)
    world = trial.world
    out = []
    try:
        for T in view_path(workspace_center(scene), VIEWS, INITIAL_VIEW_RADIUS_M):
            q = world.arm.solve_ik(world.camera_pose_to_tcp(T))
            if q is None:
                continue
            world.teleport_to_joints(q)
            frame = world.camera.capture()
            out.append((frame, world.camera.last_segmentation()))
    finally:
        world.close()
    return scene.name, scene.target, out


def main() -> None:
    """Print one JSON line with the update percentiles."""
    from visograsp_bt.perception.config import PerceptionConfig, build_amov3d

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default=DEFAULT_SCENE, help=f"bundled scene (default {DEFAULT_SCENE})")
    args = parser.parse_args()
    name, target, frames = _frames(args.scene)
    current: list[InstanceSegmentation] = [frames[0][1]]
    wall, cpu, objects = [], [], 0
    stages: dict[str, list[float]] = {}
    for _ in range(PASSES):
        amov3d = build_amov3d(PerceptionConfig(), segmentation_source=lambda: current[0])
        for frame, seg in frames:
            current[0] = seg
            t0, c0 = time.perf_counter(), time.thread_time()
            update = amov3d.update(frame, target)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
            for stage, s in update.timings_s.items():
                stages.setdefault(stage, []).append(s)
        objects = len(amov3d.objects)
    ms = 1e3 * np.asarray(wall)
    cpu_ms = 1e3 * np.asarray(cpu)
    print(
        json.dumps(
            {
                "scene": name,
                "frames": len(frames),
                "updates": len(wall),
                "objects": objects,
                "amov3d_update_p50_ms": round(float(np.percentile(ms, 50)), 2),
                "amov3d_update_p90_ms": round(float(np.percentile(ms, 90)), 2),
                "amov3d_update_cpu_p50_ms": round(float(np.percentile(cpu_ms, 50)), 2),
                "amov3d_update_cpu_p90_ms": round(float(np.percentile(cpu_ms, 90)), 2),
                "stage_p50_ms": {k: round(1e3 * float(np.median(v)), 2) for k, v in stages.items()},
            }
        )
    )


if __name__ == "__main__":
    main()
