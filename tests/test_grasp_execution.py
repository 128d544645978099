"""The grasp primitive lifts isolated objects of each solid shape class and reports failures honestly."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pytest

from drivers.grasp_execution import (
    GraspExecution,
    GraspExecutionParams,
    GraspOutcome,
    GraspPhase,
    execute_blocking,
)
from drivers.protocols import MotionError
from drivers.pybullet.assets.ur10e_2f85 import FINGER_DEPTH_M, FINGER_LENGTH_M
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import make_transform

OBJECT_LATERAL_FRICTION = 0.9
"""Object friction, as the scene loader's defaults (drivers.pybullet.objects.ContactSettings)."""
OBJECT_SPINNING_FRICTION = 0.003
OBJECT_ROLLING_FRICTION = 0.0005
TABLE_LATERAL_FRICTION = 0.8
PALM_CLEARANCE_M = 0.01
"""Gap kept between the palm and the object's top in the test grasps."""
TCP_TO_PALM_M = FINGER_LENGTH_M - FINGER_DEPTH_M / 2
MIN_LIFT_M = 0.1
SETTLE_S = 0.3


@pytest.fixture
def world() -> Iterator[SimWorld]:
    w = SimWorld(SimWorldConfig(), seed=0)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.4, 0.4, 0.02], physicsClientId=w.client_id)
    table = pb.createMultiBody(0, col, -1, basePosition=[0, 0, -0.02], physicsClientId=w.client_id)
    pb.changeDynamics(table, -1, lateralFriction=TABLE_LATERAL_FRICTION, physicsClientId=w.client_id)
    yield w
    w.close()


def _spawn(w: SimWorld, shape: str, mass_kg: float, xy: tuple[float, float]) -> tuple[int, float]:
    """A box (5 cm cube) or an upright cylinder (r 3 cm, h 10 cm) on the table; returns (body, height)."""
    c = w.client_id
    if shape == "box":
        col, height = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.025] * 3, physicsClientId=c), 0.05
    else:
        col, height = (
            pb.createCollisionShape(pb.GEOM_CYLINDER, radius=0.03, height=0.1, physicsClientId=c),
            0.1,
        )
    body = pb.createMultiBody(mass_kg, col, -1, basePosition=[xy[0], xy[1], height / 2], physicsClientId=c)
    pb.changeDynamics(
        body,
        -1,
        lateralFriction=OBJECT_LATERAL_FRICTION,
        spinningFriction=OBJECT_SPINNING_FRICTION,
        rollingFriction=OBJECT_ROLLING_FRICTION,
        physicsClientId=c,
    )
    return body, height


def _top_down(p: list[float], yaw_rad: float = 0.0) -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    x = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    return make_transform(np.column_stack([x, np.cross(z, x), z]), p)


@pytest.mark.parametrize(
    ("shape", "mass_kg", "width_m", "yaw_rad"),
    [
        ("box", 0.1, 0.05, np.pi / 2),
        ("box", 0.5, 0.05, 0.0),
        ("cylinder", 0.2, 0.06, np.pi / 2),
        ("cylinder", 0.5, 0.06, -1.0),
    ],
)
def test_grasp_lifts_an_isolated_object(
    world: SimWorld, shape: str, mass_kg: float, width_m: float, yaw_rad: float
) -> None:
    body, height = _spawn(world, shape, mass_kg, (0.05, 0.05))
    world.step(SETTLE_S)
    z0 = pb.getBasePositionAndOrientation(body, physicsClientId=world.client_id)[0][2]
    grasp_z = max(height / 2, height - TCP_TO_PALM_M + PALM_CLEARANCE_M)
    outcome = execute_blocking(
        world, _top_down([0.05, 0.05, grasp_z], yaw_rad=yaw_rad), width_m, params=GraspExecutionParams()
    )
    assert outcome.error is MotionError.NONE, outcome.message
    assert outcome.held and abs(outcome.width_m - width_m) < 3e-3
    z1 = pb.getBasePositionAndOrientation(body, physicsClientId=world.client_id)[0][2]
    assert z1 - z0 > MIN_LIFT_M


def test_empty_grasp_finishes_without_an_object(world: SimWorld) -> None:
    outcome = execute_blocking(world, _top_down([0.0, 0.1, 0.03]), 0.05, params=GraspExecutionParams())
    assert outcome.error is MotionError.NONE and not outcome.held and outcome.width_m < 3e-3


def test_unreachable_pregrasp_fails_at_once(world: SimWorld) -> None:
    execution = GraspExecution(world.arm, world.gripper, GraspExecutionParams())
    assert execution.start(_top_down([0.65, 0.65, 1.1]), 0.05) is GraspPhase.FAILED
    assert execution.outcome is not None and execution.outcome.error is MotionError.UNREACHABLE
    assert not execution.outcome.held and "unreachable" in execution.outcome.message
    assert execution.outcome.phase is GraspPhase.IDLE and not execution.outcome.stopped_on_the_way


def test_fingers_hitting_an_object_stop_the_approach(world: SimWorld) -> None:
    _spawn(world, "box", 0.1, (0.05, 0.05))
    world.step(SETTLE_S)
    outcome = execute_blocking(
        world, _top_down([0.05, 0.05, 0.025]), 0.01, params=GraspExecutionParams(open_margin_m=0.0)
    )
    assert outcome.error is MotionError.COLLISION and "approach" in outcome.message and not outcome.held
    # the fingers reached the grasp's region: the grasp failed, not the arm's path to it
    assert outcome.phase is GraspPhase.APPROACH and not outcome.stopped_on_the_way
    blocked_path = GraspOutcome(False, 0.08, MotionError.COLLISION, "hover: stop", GraspPhase.HOVER)
    assert blocked_path.stopped_on_the_way


def test_a_low_pregrasp_is_reached_from_a_hover_pose_above_it(world: SimWorld) -> None:
    params = GraspExecutionParams()
    execution = GraspExecution(world.arm, world.gripper, params)
    assert execution.start(_top_down([0.0, 0.1, 0.03]), 0.05) is GraspPhase.HOVER
    phases, hover_z = [], []
    while execution.update() not in (GraspPhase.DONE, GraspPhase.FAILED):
        phases.append(execution.phase)
        if execution.phase is GraspPhase.HOVER:
            hover_z.append(world.arm.tcp_pose()[2, 3])
        world.step(0.1)
    # Expect: hover (joint move up to hover_z_m), straight descent to the pre-grasp, then the approach
    seen = list(dict.fromkeys(phases))
    assert seen[:3] == [GraspPhase.HOVER, GraspPhase.PRE_GRASP, GraspPhase.APPROACH]
    assert max(hover_z) == pytest.approx(params.hover_z_m, abs=0.01)
