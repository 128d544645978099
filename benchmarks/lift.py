"""Lift success of the grasp primitive on isolated primitive objects across the table (prints JSON lines).

Run: ``.venv/bin/python -m benchmarks.lift``. For each shape class, ``TRIALS`` objects are placed at
random positions within ``PLACEMENT_RADIUS_M`` of the table centre with random yaw; a top-down grasp
through the object's axis (closing across its width, palm kept clear of its top) is executed with
:func:`drivers.grasp_execution.execute_blocking`. A trial succeeds when the gripper reports the object
held and the object rose by at least ``MIN_LIFT_M``. Friction values are the scene loader's defaults.
"""

from __future__ import annotations

import json

import numpy as np
import pybullet as pb

from drivers.grasp_execution import GraspExecutionParams, execute_blocking
from drivers.pybullet.assets.ur10e_2f85 import FINGER_DEPTH_M, FINGER_LENGTH_M
from drivers.pybullet.objects import ContactSettings
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import make_transform

TRIALS = 10
PLACEMENT_RADIUS_M = 0.25
MIN_LIFT_M = 0.1
PALM_CLEARANCE_M = 0.01
TCP_TO_PALM_M = FINGER_LENGTH_M - FINGER_DEPTH_M / 2
SETTLE_S = 0.5
SHAPES = ("box", "cylinder", "lying cylinder", "sphere")
"""box 5 x 6 x 5 cm; upright cylinder r 3 cm, h 10 cm; lying cylinder r 3 cm, l 12 cm; sphere r 3.5 cm."""


def _spawn(world: SimWorld, shape: str, xy: np.ndarray, yaw: float) -> tuple[int, float, float]:
    """Create the object; returns (body, grasp width along the closing axis, grasp height)."""
    c = world.client_id
    orn = pb.getQuaternionFromEuler([0.0, 0.0, yaw])
    if shape == "box":
        col, width, height = (
            pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.025, 0.03, 0.025], physicsClientId=c),
            0.05,
            0.05,
        )
    elif shape == "cylinder":
        col, width, height = (
            pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.03, height=0.1, physicsClientId=c),
            0.06,
            0.1,
        )
    elif shape == "lying cylinder":
        col, width, height = (
            pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.03, height=0.12, physicsClientId=c),
            0.06,
            0.06,
        )
        orn = pb.getQuaternionFromEuler([np.pi / 2, 0.0, yaw])  # axis across the closing direction
    else:
        col, width, height = (
            pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.035, physicsClientId=c),
            0.07,
            0.07,
        )
    body = pb.createMultiBody(
        0.2, col, -1, basePosition=[xy[0], xy[1], height / 2], baseOrientation=orn, physicsClientId=c
    )
    contact = ContactSettings()
    pb.changeDynamics(
        body,
        -1,
        lateralFriction=contact.lateral_friction,
        spinningFriction=contact.spinning_friction,
        rollingFriction=contact.rolling_friction,
        physicsClientId=c,
    )
    return body, width, max(height / 2, height - TCP_TO_PALM_M + PALM_CLEARANCE_M)


def lift_success(shape: str, seed: int) -> dict[str, object]:
    """Success count of ``TRIALS`` grasps of one shape class."""
    rng = np.random.default_rng(seed)
    successes, errors = 0, []
    for _ in range(TRIALS):
        world = SimWorld(SimWorldConfig(), seed=seed)
        c = world.client_id
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], physicsClientId=c)
        table = pb.createMultiBody(0, col, -1, basePosition=[0, 0, -0.02], physicsClientId=c)
        pb.changeDynamics(
            table, -1, lateralFriction=ContactSettings().table_lateral_friction, physicsClientId=c
        )
        r, a, yaw = (
            PLACEMENT_RADIUS_M * np.sqrt(rng.uniform()),
            rng.uniform(0, 2 * np.pi),
            rng.uniform(-np.pi, np.pi),
        )
        xy = r * np.array([np.cos(a), np.sin(a)])
        body, width, grasp_z = _spawn(world, shape, xy, yaw)
        world.step(SETTLE_S)
        z0 = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0][2]
        approach = np.array([0.0, 0.0, -1.0])
        closing = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        T = make_transform(
            np.column_stack([closing, np.cross(approach, closing), approach]), [xy[0], xy[1], grasp_z]
        )
        outcome = execute_blocking(world, T, width, params=GraspExecutionParams())
        lifted = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0][2] - z0
        if outcome.held and lifted > MIN_LIFT_M:
            successes += 1
        else:
            errors.append(f"{outcome.error.name}: {outcome.message} (lifted {lifted:.3f} m)")
        world.close()
    return {"shape": shape, "trials": TRIALS, "lifted": successes, "failures": errors}


def main() -> None:
    """Print one JSON line per shape class."""
    for shape in SHAPES:
        print(json.dumps(lift_success(shape, seed=0)))


if __name__ == "__main__":
    main()
