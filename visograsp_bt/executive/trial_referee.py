"""The experimenter of a simulated trial: drives the referee from what it sees the robot do.

The decision logic never talks to the referee. This observer watches the blackboard the way a person
watches the robot: when ``grasp_attempt`` says an attempt started, the referee snapshots the scene;
while it runs, :class:`RefereedWorld` lets the referee watch every physics step for finger contacts;
when it ends, the referee scores it and applies the paper's protocol (§V): keep a cleanly grasped
object out of the scene, or restore the scene once the gripper has opened.
"""

from __future__ import annotations

from typing import Any

from drivers.grasp_execution import GraspOutcome
from drivers.pybullet.realtime import RealtimeSimWorld
from drivers.pybullet.referee import Referee
from drivers.pybullet.world import SimWorld
from visograsp_bt.executive.observers import TickInfo

OPEN_FOR_RESTORE_M = 0.07
"""The gripper counts as open (safe to restore the scene under it) beyond this width (m)..."""

CLEAR_FOR_RESTORE_M = 0.25
"""... and the TCP as clear of the objects above this height (m)."""


class RefereedWorld:
    """A :class:`SimWorld` whose steps are split into physics steps while an attempt is being watched.

    Physics is identical to ``SimWorld.step`` (the same sequence of fixed-size steps); only the referee's
    ``watch`` runs in between. Everything else is delegated to the wrapped world. A world that steps
    itself (:class:`drivers.pybullet.realtime.RealtimeSimWorld`) calls the referee from its physics
    thread after every step instead. The experimenter's view: never handed to a leaf.
    """

    def __init__(self, world: SimWorld | RealtimeSimWorld, referee: Referee) -> None:
        self._world = world
        self._referee = referee
        self.watching = False
        self._self_stepping = isinstance(world, RealtimeSimWorld)
        if isinstance(world, RealtimeSimWorld):
            world.add_substep_hook(self._watch_substep)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._world, name)

    def _watch_substep(self) -> None:
        if self.watching:
            self._referee.watch()

    def step(self, dt_s: float) -> None:
        """Advance the world; let the referee watch every physics step of an attempt."""
        if not self.watching or self._self_stepping:
            self._world.step(dt_s)
            return
        for _ in range(int(round(dt_s / self._world.physics_dt_s))):
            self._world.step(self._world.physics_dt_s)
            self._referee.watch()


class TrialReferee:
    """Observer that scores grasp attempts with the referee and records the trial's events.

    Args:
        world: the refereed world (the observer switches its watching on and off).
        referee: the trial's referee.

    """

    def __init__(self, world: RefereedWorld, referee: Referee) -> None:
        self.world = world
        self.referee = referee
        self.events: list[dict[str, Any]] = []
        self._restore_pending = False

    def on_tick(self, info: TickInfo) -> None:
        """React to attempt starts and ends; restore the scene once the gripper is open."""
        attempt = info.written.get("grasp_attempt")
        if isinstance(attempt, dict):
            if attempt.get("phase") == "started":
                self.referee.begin_attempt()
                self.world.watching = True
            elif attempt.get("phase") == "finished" and self.world.watching:
                outcome = info.written.get("grasp_outcome")
                self._finish(
                    info.sim_time_s,
                    bool(attempt.get("held")),
                    outcome if isinstance(outcome, GraspOutcome) else None,
                )
        if self._restore_pending:
            gripper = self.world.gripper
            clear = self.world.arm.tcp_pose()[2, 3] > CLEAR_FOR_RESTORE_M
            if clear and not gripper.is_moving() and gripper.width_m() > OPEN_FOR_RESTORE_M:
                self.referee.restore()
                self._restore_pending = False
                self.events.append({"t_s": info.sim_time_s, "kind": "scene_restored"})

    def _finish(self, t_s: float, held: bool, outcome: GraspOutcome | None) -> None:
        self.world.watching = False
        record = self.referee.end_attempt(held)
        event: dict[str, Any] = {
            "t_s": t_s,
            "kind": "grasp_attempt",
            "attempt": record.index,
            "held_by_gripper": record.held_by_gripper,
            "lifted": list(record.lifted),
            "affected": list(record.affected),
            "grasped": record.grasped,
            "finger_collisions": list(record.finger_collisions),
            "target_grasped": record.target_grasped,
            "clean_success": record.clean_success,
        }
        if outcome is not None:  # what the robot itself reported, beside the referee's view
            event["robot"] = {
                "phase": outcome.phase.value,
                "error": outcome.error.name.lower(),
                "message": outcome.message,
            }
        if record.target_grasped or record.clean_success:
            event["protocol"] = self.referee.apply_protocol(record)
        else:
            event["protocol"] = "restore when the gripper is open"
            self._restore_pending = True
        self.events.append(event)

    def stop_condition(self) -> str | None:
        """Why the trial is over (target held, or an abort), for the runner's ``stop_when``."""
        if self.referee.target_held:
            return "target held"
        return self.referee.abort_reason

    def close(self) -> None:
        """Nothing to release."""
