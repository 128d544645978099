"""How fast the real-time simulator runs here: real-time factor and CPU per sim second (prints JSON).

Run: ``.venv/bin/python -m benchmarks.realtime [--scene S] [--seconds T] [--rate F]``. Starts
:class:`drivers.pybullet.realtime.RealtimeSimWorld` on a paper scene with the arm following a slow
vertical line back and forth (so the arm's set-point updates and contact checks run), takes a frame
every 0.1 s of the run's clock as the tree would, and prints the world's statistics: ``real_time_factor``
(sim seconds per run-clock second), ``lag_s``, and ``capacity_factor`` = sim seconds per CPU second of the
physics thread, the factor it would reach with a core to itself. On a shared machine the first depends
on the load, the second much less.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from drivers.pybullet.realtime import RealtimeSimWorld
from drivers.pybullet.trial import SimTrial
from visograsp_bt.executive.clock import WallClock
from visograsp_bt.scenes.schema import load_scene

LINE_M = 0.05
"""Length of the vertical line the arm follows back and forth (m)."""


def measure(scene: str, seconds: float, rate: float) -> dict[str, object]:
    """Run the world for ``seconds`` of the run's clock and return its statistics."""
    trial = SimTrial.create(load_scene(scene), seed=0)
    clock = WallClock(rate=rate)
    world = RealtimeSimWorld(trial.world, clock.now_s)
    world.start()
    try:
        T_start = world.arm.tcp_pose()
        up = True
        seqs = set()
        next_tick_s = clock.now_s()
        while clock.now_s() < seconds:
            if not world.arm.motion_state().active:
                T = T_start.copy()
                T[2, 3] += LINE_M if up else 0.0
                world.arm.move_to_pose(T, linear=True)
                up = not up
            seqs.add(world.camera.capture().seq)
            next_tick_s += 0.1
            clock.sleep_until(next_tick_s)
        stats = world.stats()
    finally:
        world.close()
    return {
        "scene": scene,
        "rate": rate,
        **stats.to_dict(),
        "distinct_frames_taken": len(seqs),
        "capacity_factor": round(stats.sim_s / stats.physics_cpu_s, 3) if stats.physics_cpu_s else None,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def main() -> None:
    """Parse the options and print one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--scene", default="paper-3-pringles")
    parser.add_argument("--seconds", type=float, default=10.0, help="run-clock seconds to measure")
    parser.add_argument("--rate", type=float, default=1.0, help="WallClock rate (run s per wall s)")
    args = parser.parse_args()
    print(json.dumps(measure(args.scene, args.seconds, args.rate)))


if __name__ == "__main__":
    main()
