"""Cost of the simulated robot cell: rendering, IK, physics per tick, a grasp (prints JSON lines).

Run: ``.venv/bin/python -m benchmarks.sim_robot``. The scene is a table with ``NUM_OBJECTS`` primitive
objects in a pile at its centre, seen from the paper's initial 45 deg view. Reports the median wall time of
``SimCamera.capture`` per renderer and resolution, of ``SimArm.solve_ik`` for views on the hemisphere,
of ``SimWorld.step(0.1)`` while the arm is idle, moving, and following a velocity command, and of one
whole grasp of an isolated box.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from functools import partial

import numpy as np
import pybullet as pb

from benchmarks.timing import median_ms
from drivers.grasp_execution import GraspExecutionParams, execute_blocking
from drivers.pybullet.camera import SimCameraConfig
from drivers.pybullet.rendering import Renderer
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.views import view_on_sphere

NUM_OBJECTS = 12
RESOLUTIONS_PX = ((320, 240), (424, 240), (640, 480))
RENDERERS: tuple[Renderer, ...] = ("tiny", "egl")
RENDER_REPEATS = 15
IK_SAMPLES = 60
TICK_S = 0.1
TICK_REPEATS = 20


def _pile(world: SimWorld, seed: int) -> None:
    c, rng = world.client_id, np.random.default_rng(seed)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], physicsClientId=c)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], rgbaColor=[0.8, 0.7, 0.5, 1], physicsClientId=c
    )
    pb.createMultiBody(0, col, vis, basePosition=[0, 0, -0.02], physicsClientId=c)
    for i in range(NUM_OBJECTS):
        rgba = [*rng.uniform(0.1, 1.0, 3), 1.0]
        if i % 3 == 0:
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.025, 0.03, 0.02], physicsClientId=c)
            vis = pb.createVisualShape(
                pb.GEOM_BOX, halfExtents=[0.025, 0.03, 0.02], rgbaColor=rgba, physicsClientId=c
            )
        elif i % 3 == 1:
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.03, height=0.08, physicsClientId=c)
            vis = pb.createVisualShape(
                pb.GEOM_CYLINDER, radius=0.03, length=0.08, rgbaColor=rgba, physicsClientId=c
            )
        else:
            col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.03, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.03, rgbaColor=rgba, physicsClientId=c)
        pos = [*rng.uniform(-0.1, 0.1, 2), 0.05 + 0.06 * i]
        pb.createMultiBody(0.1, col, vis, basePosition=pos, physicsClientId=c)
    world.step(2.0)


def render_costs() -> list[dict[str, object]]:
    """Median capture time per renderer and resolution."""
    rows = []
    for renderer in RENDERERS:
        for w, h in RESOLUTIONS_PX:
            cam = replace(SimCameraConfig(), width_px=w, height_px=h, renderer=renderer)
            world = SimWorld(replace(SimWorldConfig(), camera=cam), seed=0)
            _pile(world, seed=0)
            world.camera.capture()
            rows.append(
                {
                    "renderer": renderer,
                    "resolution": f"{w}x{h}",
                    "capture_ms": median_ms(world.camera.capture, RENDER_REPEATS),
                }
            )
            world.close()
    return rows


def arm_costs() -> dict[str, object]:
    """IK time, physics time per 0.1 s tick (idle, joint move, velocity command) and one grasp."""
    world = SimWorld(SimWorldConfig(), seed=0)
    _pile(world, seed=0)
    rng = np.random.default_rng(0)
    poses = [
        world.camera_pose_to_tcp(
            view_on_sphere([0, 0, 0.05], rng.uniform(0.3, 0.5), rng.uniform(30, 89), rng.uniform(90, 270))
        )
        for _ in range(IK_SAMPLES)
    ]
    ik_ms = [median_ms(partial(world.arm.solve_ik, T), 1) for T in poses]
    idle = median_ms(lambda: world.step(TICK_S), TICK_REPEATS)
    world.arm.move_to_joints(world.arm.joint_state().positions + 0.5)
    moving = median_ms(lambda: world.step(TICK_S), TICK_REPEATS)
    world.arm.command_velocity(np.array([0.0, 0.05, 0.0]), np.zeros(3))
    velocity = median_ms(lambda: world.step(TICK_S), TICK_REPEATS)
    world.close()
    world = SimWorld(SimWorldConfig(), seed=0)
    c = world.client_id
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], physicsClientId=c)
    pb.createMultiBody(0, col, -1, basePosition=[0, 0, -0.02], physicsClientId=c)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.025] * 3, physicsClientId=c)
    pb.createMultiBody(0.1, col, -1, basePosition=[0, 0, 0.025], physicsClientId=c)
    z, x = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    T_grasp = make_transform(np.column_stack([x, np.cross(z, x), z]), [0, 0, 0.025])
    t0, sim0 = time.perf_counter(), world.now_s()
    outcome = execute_blocking(world, T_grasp, 0.05, params=GraspExecutionParams())
    grasp = {
        "wall_s": round(time.perf_counter() - t0, 2),
        "sim_s": round(world.now_s() - sim0, 2),
        "held": outcome.held,
    }
    world.close()
    return {
        "ik_median_ms": round(float(np.median(ik_ms)), 2),
        "ik_max_ms": round(float(np.max(ik_ms)), 2),
        "tick_idle_ms": idle,
        "tick_joint_move_ms": moving,
        "tick_velocity_ms": velocity,
        "grasp": grasp,
    }


def main() -> None:
    """Print one JSON line per measurement group."""
    for row in render_costs():
        print(json.dumps(row))
    print(json.dumps(arm_costs()))


if __name__ == "__main__":
    main()
