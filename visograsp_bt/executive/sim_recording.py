"""The recording of a simulated trial: the robot feed of the simulated cell, and the referee's truth.

:func:`sim_robot_feed` gives the recorder what a real robot's driver gives it (joint state, gripper,
hand-eye calibration, the camera's latest frame, the URDF) and nothing of the simulator's state.
:class:`SimTruthRecorder` puts the referee's ground truth on topics of their own under ``/sim/`` (the
true object boxes, the scored grasp attempts), so that nobody mistakes it for perception.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from foxglove.messages import SceneUpdate

from drivers.pybullet.assets.ur10e_2f85 import (
    ARM_JOINT_NAMES,
    CAMERA_LINK,
    FINGER_JOINTS,
    TCP_LINK,
    urdf_text,
)
from drivers.pybullet.referee import Referee
from drivers.pybullet.world import SimWorld
from visograsp_bt.executive import foxglove_convert as fc
from visograsp_bt.executive.observers import Observer, TickInfo
from visograsp_bt.executive.recorder import SIM_PREFIX, LiveOptions, McapRecorder, RecorderParams, RobotFeed
from visograsp_bt.executive.robot_model import RobotModel
from visograsp_bt.executive.trial_referee import TrialReferee

SIM_OBJECTS_TOPIC = SIM_PREFIX + "objects"
SIM_EVENTS_TOPIC = SIM_PREFIX + "events"

TRUTH_PERIOD_S = 0.5
"""The true boxes are logged this often (s of run time)."""


def sim_robot_feed(world: SimWorld) -> RobotFeed:
    """The simulated UR10e + 2F-85 as the recorder reads it: devices, URDF, base pose, peeked frames."""
    return RobotFeed(
        model=RobotModel.from_urdf(urdf_text()),
        T_world_base=world.T_world_base,
        arm=world.arm,
        gripper=world.gripper,
        arm_joint_names=ARM_JOINT_NAMES,
        finger_joint_names=FINGER_JOINTS,
        tcp_link=TCP_LINK,
        camera_link=CAMERA_LINK,
        latest_frame=world.camera.peek,
        gripper_force_n=world.gripper.force_n,
    )


class SimTruthRecorder:
    """Observer logging the referee's ground truth on ``/sim/objects`` and ``/sim/events``.

    Args:
        recorder: the trial's recorder (its channels, its file and live server).
        referee: the trial's referee (true poses).
        supervisor: the experimenter, whose events (scored attempts, scene restores) are logged.
        period_s: how often the true boxes are logged (s of run time).

    """

    def __init__(
        self,
        recorder: McapRecorder,
        referee: Referee,
        supervisor: TrialReferee,
        period_s: float = TRUTH_PERIOD_S,
    ) -> None:
        self._referee, self._supervisor, self._period_s = referee, supervisor, period_s
        self._objects = recorder.scene_channel(SIM_OBJECTS_TOPIC)
        self._events = recorder.json_channel(SIM_EVENTS_TOPIC, "visograsp.SimEvent")
        self._last_s: float | None = None
        self._events_logged = 0
        self._recorder = recorder

    def on_tick(self, info: TickInfo) -> None:
        """Log the true boxes (every ``period_s``) and the supervisor's new events."""
        t_s, t_ns = info.sim_time_s, int(round(info.sim_time_s * 1e9))
        if self._last_s is None or t_s - self._last_s >= self._period_s - 1e-9:
            self._last_s = t_s
            entities = fc.truth_entities(self._referee.ground_truth_boxes(), self._referee.target, t_s)
            self._objects.log(SceneUpdate(entities=entities), log_time=t_ns)
        for event in self._supervisor.events[self._events_logged :]:
            self._events.log(_plain(event), log_time=t_ns)
            if event.get("kind") == "grasp_attempt":
                verdict = "clean success" if event.get("clean_success") else f"grasped {event.get('grasped')}"
                self._recorder.log_text(
                    t_s, "info", "sim.referee", f"attempt {event.get('attempt')} scored: {verdict}"
                )
        self._events_logged = len(self._supervisor.events)

    def close(self) -> None:
        """Nothing to release (the recorder closes the file)."""


THRESHOLD_PARAMETERS = ("q_max", "kappa_max")
"""Tree parameters drawn beside q* and kappa* (the execution criteria i and ii)."""


def execution_thresholds(parameters: Mapping[str, Any]) -> dict[str, float]:
    """The execution thresholds among a tree's parameters (those that are numbers)."""
    return {
        name: float(parameters[name])
        for name in THRESHOLD_PARAMETERS
        if isinstance(parameters.get(name), int | float) and not isinstance(parameters.get(name), bool)
    }


def trial_recorders(
    world: SimWorld,
    referee: Referee,
    supervisor: TrialReferee,
    out_dir: Any,
    *,
    thresholds: Mapping[str, float],
    live: LiveOptions | None = None,
    params: RecorderParams | None = None,
) -> list[Observer]:
    """The recorder of a simulated trial (``out_dir`` None: live view only) and its ground-truth companion.

    The recorder comes last so that it closes after its companion has logged its final tick.
    """
    recorder = McapRecorder(out_dir, params, robot=sim_robot_feed(world), thresholds=thresholds, live=live)
    if live is not None:
        print(
            f"live view: ws://{live.host}:{recorder.live_port} (Foxglove: open a WebSocket connection)",
            file=sys.stderr,
        )
    return [SimTruthRecorder(recorder, referee, supervisor), recorder]


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, str | bool | int | float):
        return value
    return str(value)
