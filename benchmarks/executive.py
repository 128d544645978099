"""Per-tick overhead of the runner, the tick logger and the MCAP recorder (prints one JSON line).

Run from the repository root: ``.venv/bin/python -m benchmarks.executive``. A one-leaf tree runs for
100 ticks against the fake world; every tick the leaf writes what a full perception tick writes: a
640x480 RGB-D frame, 10 objects, 2,000 fused grasps (19 bins), 100 field samples and the camera path.
Each configuration (no observer, TickLogger, McapRecorder, both) runs in a fresh folder. Figures:
median/p90 wall ms of the tree tick and of the observers per tick, CPU ms per tick of the whole loop
(tree, observers, world step; compare with ``none`` for the observers' CPU cost), bytes written per tick.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from py_trees.common import Status

from behaviours.base import Leaf, Port
from drivers.fake import FakeWorld
from drivers.protocols import World
from visograsp_bt.core.types import GraspSet, OrientedBox, SceneObject
from visograsp_bt.executive.observers import TickLogger
from visograsp_bt.executive.recorder import McapRecorder
from visograsp_bt.executive.runner import run_tree

TICKS = 100
IMAGE_SIZE = (640, 480)
NUM_OBJECTS = 10
NUM_GRASPS = 2000
NUM_BINS = 19
NUM_FIELD_SAMPLES = 100
PERIOD_S = 0.1


class PublishFakePerception(Leaf):
    """Writes a frame and perception outputs every tick, RUNNING forever (benchmark load)."""

    WRITES = {
        "frame": Port("RGBDFrame", "latest frame"),
        "objects": Port(list, "object list"),
        "fused_grasps": Port(GraspSet, "fused grasps"),
        "field_samples": Port(np.ndarray, "field samples (N, 6)"),
        "camera_path": Port(np.ndarray, "camera positions (N, 3)"),
        "best_q": Port(float, "best quality"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of PublishFakePerception."""

        seed: int = 0
        """Random seed of the fake data."""

    def setup(self, **kwargs: Any) -> None:
        """Keep the world's camera."""
        super().setup(**kwargs)
        self.rng = np.random.default_rng(self.params.seed)
        self.path: list[np.ndarray] = []

    def update(self) -> Status:
        """Write the fake outputs."""
        world: World = self.world  # type: ignore[assignment]
        rng = self.rng
        frame = world.camera.capture()
        box = OrientedBox(np.zeros(3), np.eye(3), np.full(3, 0.05))
        self.path.append(frame.T_world_camera[:3, 3])
        self.write("frame", frame)
        self.write(
            "objects",
            [
                SceneObject(i, f"object {i}", "red", "plain", "", box, np.zeros((0, 3)))
                for i in range(NUM_OBJECTS)
            ],
        )
        self.write(
            "fused_grasps",
            GraspSet(
                rng.normal(size=(NUM_GRASPS, 3)),
                np.tile([1.0, 0, 0], (NUM_GRASPS, 1)),
                rng.uniform(1, 50, NUM_GRASPS),
                rng.uniform(0, 1, (NUM_GRASPS, NUM_BINS)),
                np.full(NUM_GRASPS, 0.04),
                rng.uniform(0, 1, NUM_GRASPS),
            ),
        )
        self.write("field_samples", rng.normal(size=(NUM_FIELD_SAMPLES, 6)))
        self.write("camera_path", np.array(self.path))
        self.write("best_q", float(rng.uniform()))
        return self.running("publishing")


def measure(name: str, make: Any) -> dict[str, float]:
    """Run the benchmark tree with the observers ``make(folder)`` returns; figures prefixed by ``name``."""
    with tempfile.TemporaryDirectory() as tmp:
        observers = make(Path(tmp))
        leaf = PublishFakePerception("Publish")
        cpu0 = time.process_time()
        outcome = run_tree(
            leaf,
            cast(World, FakeWorld(image_size=IMAGE_SIZE)),
            period_s=PERIOD_S,
            max_sim_time_s=TICKS * PERIOD_S,
            observers=observers,
        )
        cpu_ms = 1e3 * (time.process_time() - cpu0) / outcome.ticks
        size = sum(f.stat().st_size for f in Path(tmp).iterdir())
    obs = np.array(outcome.observer_wall_ms)
    return {
        f"{name}_tick_ms_median": round(float(np.median(outcome.tick_wall_ms)), 3),
        f"{name}_observer_ms_median": round(float(np.median(obs)), 3),
        f"{name}_observer_ms_p90": round(float(np.percentile(obs, 90)), 3),
        f"{name}_run_cpu_ms_per_tick": round(cpu_ms, 3),
        f"{name}_bytes_per_tick": int(size / outcome.ticks),
    }


def main() -> None:
    """Print the figures as one JSON line."""
    figures: dict[str, Any] = {"ticks": TICKS, "image": list(IMAGE_SIZE), "grasps": NUM_GRASPS}
    figures |= measure("none", lambda d: [])
    figures |= measure("ticklog", lambda d: [TickLogger(d)])
    figures |= measure("mcap", lambda d: [McapRecorder(d)])
    figures |= measure("both", lambda d: [TickLogger(d), McapRecorder(d)])
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
