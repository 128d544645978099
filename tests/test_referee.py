"""The trial referee: lifted objects, disturbances, finger collisions, restore, the paper's abort rule."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pytest

from drivers.pybullet.referee import TABLE_NAME, Referee
from drivers.pybullet.trial import SimTrial
from visograsp_bt.scenes.schema import parse_scene

SCENE = """\
name: referee-test
target: red cup
objects:
  - {label: red cup, shape: cup, size: [0.08, 0.08, 0.10], color: red, position: [0.05, 0.0, 0.051]}
  - {label: blue box, shape: box, size: [0.05, 0.05, 0.05], color: blue, position: [0.05, 0.12, 0.026]}
  - {label: green can, shape: cylinder, size: [0.06, 0.06, 0.1], color: green, position: [0.05, -0.12, 0.051]}
"""

RESTORE_TOLERANCE_M = 1e-3
LIFT_M = 0.12
"""Lift used by the tests, above the referee's default ``lift_height_m``."""


@pytest.fixture
def trial() -> Iterator[SimTrial]:
    t = SimTrial.create(parse_scene(SCENE, "referee-test.yaml"), seed=0)
    yield t
    t.world.close()


def _pos(trial: SimTrial, label: str) -> np.ndarray:
    body = trial.spawned.body_ids[label]
    return np.array(pb.getBasePositionAndOrientation(body, physicsClientId=trial.world.client_id)[0])


def _move(trial: SimTrial, label: str, offset: tuple[float, float, float]) -> None:
    body = trial.spawned.body_ids[label]
    pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=trial.world.client_id)
    pb.resetBasePositionAndOrientation(body, np.add(pos, offset), quat, physicsClientId=trial.world.client_id)


def test_multi_object_disturbance_is_detected_and_restored(trial: SimTrial) -> None:
    ref = trial.referee
    before = {label: _pos(trial, label) for label in ref.present_labels}
    ref.begin_attempt()
    _move(trial, "blue box", (0.05, 0.0, 0.0))
    _move(trial, "green can", (0.0, -0.04, 0.0))
    trial.world.step(0.2)
    record = ref.end_attempt(held_by_gripper=False)
    assert record.multi_object_disturbance and record.grasp_failed
    assert set(record.affected) == {"blue box", "green can"}
    assert ref.multi_object_disturbances == 1 and ref.failed_grasps == 1
    assert ref.apply_protocol(record) == "restored"
    trial.world.step(0.2)
    for label, p in before.items():
        assert np.linalg.norm(_pos(trial, label) - p) < RESTORE_TOLERANCE_M, label


def test_clean_grasp_of_an_occluder_removes_it_and_target_grasp_ends_the_trial(trial: SimTrial) -> None:
    ref = trial.referee
    ref.begin_attempt()
    _move(trial, "blue box", (0.0, 0.0, LIFT_M))
    record = ref.end_attempt(held_by_gripper=True)
    assert record.grasped == "blue box" and record.clean_success and not record.target_grasped
    assert ref.apply_protocol(record) == "removed blue box"
    assert "blue box" not in ref.present_labels and not ref.trial_over()
    ref.begin_attempt()
    _move(trial, "red cup", (0.0, 0.0, LIFT_M))
    record = ref.end_attempt(held_by_gripper=True)
    assert record.target_grasped
    assert ref.trial_over() and ref.abort_reason is None
    assert ref.attempts == 2 and ref.successful_grasps == 2


def test_lifting_without_the_held_signal_is_a_failed_grasp(trial: SimTrial) -> None:
    ref = trial.referee
    ref.begin_attempt()
    _move(trial, "green can", (0.0, 0.0, LIFT_M))
    record = ref.end_attempt(held_by_gripper=False)
    assert record.lifted == ("green can",) and record.grasp_failed


def test_four_failed_grasps_abort_the_trial(trial: SimTrial) -> None:
    ref = trial.referee
    for i in range(4):
        assert not ref.trial_over()
        ref.begin_attempt()
        record = ref.end_attempt(held_by_gripper=False)
        assert record.index == i + 1 and record.grasp_failed and not record.multi_object_disturbance
        ref.apply_protocol(record)
    assert ref.trial_over()
    assert ref.abort_reason is not None and "4 failed grasps" in ref.abort_reason


def test_finger_pushing_an_unpinched_object_is_a_collision(trial: SimTrial) -> None:
    ref: Referee = trial.referee
    client = trial.world.client_id
    tips = [
        np.array(pb.getLinkState(trial.world.robot_body_id, f, physicsClientId=client)[0])
        for f in trial.world.finger_link_ids
    ]
    outward = (tips[0] - tips[1]) / np.linalg.norm(tips[0] - tips[1])
    ref.begin_attempt()
    # the 50 mm box overlaps the outside of one finger by about 1 cm: a push, not a pinch
    body = trial.spawned.body_ids["blue box"]
    pb.resetBasePositionAndOrientation(
        body, (tips[0] + 0.02 * outward).tolist(), (0, 0, 0, 1), physicsClientId=client
    )
    pb.stepSimulation(physicsClientId=client)
    ref.watch()
    record = ref.end_attempt(held_by_gripper=False)
    assert record.finger_collisions == ("blue box",) and ref.finger_collisions == 1
    assert TABLE_NAME not in record.finger_collisions


def test_object_between_both_fingers_is_pinched_not_collided(trial: SimTrial) -> None:
    ref = trial.referee
    client = trial.world.client_id
    tips = [
        np.array(pb.getLinkState(trial.world.robot_body_id, f, physicsClientId=client)[0])
        for f in trial.world.finger_link_ids
    ]
    ref.begin_attempt()
    body = trial.spawned.body_ids["green can"]
    pb.resetBasePositionAndOrientation(
        body, ((tips[0] + tips[1]) / 2).tolist(), (0, 0, 0, 1), physicsClientId=client
    )
    pb.stepSimulation(physicsClientId=client)
    ref.watch()
    record = ref.end_attempt(held_by_gripper=False)
    assert not record.finger_collision
