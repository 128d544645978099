"""The trial referee: scores grasp attempts from simulator ground truth, as the experimenter does (paper §V).

The referee is the only decision-free component that reads ground truth. Nothing in the decision
logic may hold a reference to it; the trial runner calls it around each grasp attempt:

    referee.begin_attempt()            # before the approach starts: snapshot every object's pose
    ... each tick (or physics step) of the attempt: referee.watch()
    record = referee.end_attempt(held_by_gripper=gripper.object_held())   # after the lift
    ... open the gripper / retreat as the robot does, then:
    referee.apply_protocol(record)     # remove the grasped object, or restore the snapshot

Reading of §V. "A trial is aborted if any of the following conditions occur four times after the scene
is reset to its previous state: i) grasp failure; ii) more than one object is affected after grasp
execution; iii) a collision of the gripper fingers triggers an emergency stop." We keep one counter per
condition and end the trial as soon as any counter reaches :attr:`RefereeConfig.max_events` (4), or when
the target has been grasped cleanly. After every attempt with one of these events the scene is put
back to its state before the attempt; after a clean grasp of a non-target object, that object is taken
out of the scene (the experimenter takes it from the gripper). A grasp that lifts the target while it
disturbs another object, or with a finger collision, does not count as the target held: the scene is
restored and the trial goes on (the paper resets on every such event).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from drivers.pybullet.scene_builder import SpawnedScene
from visograsp_bt.core.transforms import from_pos_quat, rotation_angle_rad
from visograsp_bt.core.types import OrientedBox


@dataclass(frozen=True)
class RefereeConfig:
    """Thresholds of the referee.

    Attributes:
        lift_height_m: an object counts as lifted when its centre rose this much over the attempt (m).
        disturb_position_m: an object counts as affected when its centre moved more than this (m) ...
        disturb_angle_deg: ... or it turned more than this (deg).
        table_contact_force_n: a gripper link pressing on the table with more normal force than this
            (summed over its contact points) collided (N).
        object_contact_force_n: a gripper link pressing with more than this on an object the fingers never
            pinched (touched both at once) collided (N); pinched objects are what the gripper closed on.
            Lower than the arm's protective stop (``SimArmConfig.protective_stop_force_n``): the referee
            also counts pushes into neighbours that do not stop the robot.
        max_events: a trial ends when failed grasps, multi-object disturbances or finger collisions reach
            this count (paper §V: four).

    """

    lift_height_m: float = 0.05
    disturb_position_m: float = 0.02
    disturb_angle_deg: float = 15.0
    table_contact_force_n: float = 1.0
    object_contact_force_n: float = 5.0
    max_events: int = 4


@dataclass(frozen=True)
class AttemptRecord:
    """What happened in one grasp attempt.

    Attributes:
        index: attempt number in the trial, from 1.
        held_by_gripper: the robot's own object-held signal at the end of the attempt.
        lifted: labels of objects that rose by at least ``lift_height_m``.
        affected: labels of objects moved or turned beyond the disturbance thresholds (lifted included).
        grasped: the object picked up (held, exactly one object lifted), or None.
        finger_collisions: labels (or "table") the fingers collided with during the attempt.
        target_grasped: the target was picked up cleanly (no other object affected, no collision).

    """

    index: int
    held_by_gripper: bool
    lifted: tuple[str, ...]
    affected: tuple[str, ...]
    grasped: str | None
    finger_collisions: tuple[str, ...]
    target_grasped: bool

    @property
    def grasp_failed(self) -> bool:
        """Condition i): nothing (or more than one object) ended up in the gripper."""
        return self.grasped is None

    @property
    def multi_object_disturbance(self) -> bool:
        """Condition ii): more than one object was affected."""
        return len(self.affected) > 1

    @property
    def finger_collision(self) -> bool:
        """Condition iii): a finger collided with the table or an object it did not grasp."""
        return bool(self.finger_collisions)

    @property
    def clean_success(self) -> bool:
        """One object picked up, nothing else affected, no collision (counts for the GSR)."""
        return not (self.grasp_failed or self.multi_object_disturbance or self.finger_collision)


TABLE_NAME = "table"
"""Name of the table in :attr:`AttemptRecord.finger_collisions`."""


class Referee:
    """Counts grasp attempts and their events, restores or clears the scene, decides when a trial ends."""

    def __init__(
        self,
        client_id: int,
        spawned: SpawnedScene,
        *,
        robot_body_id: int,
        finger_link_ids: tuple[int, ...],
        gripper_link_ids: tuple[int, ...] = (),
        config: RefereeConfig | None = None,
    ) -> None:
        """Referee a spawned (settled) scene.

        Args:
            client_id: PyBullet physics client.
            spawned: the scene's bodies.
            robot_body_id: body id of the robot.
            finger_link_ids: link ids of the two fingers (an object touched by both is pinched).
            gripper_link_ids: further gripper links (palm, finger bodies) whose contacts count as
                collisions too; the fingers are always watched.
            config: thresholds.

        """
        self._client = client_id
        self._spawned = spawned
        self._robot = robot_body_id
        self._fingers = tuple(finger_link_ids)
        self._watched = frozenset(self._fingers) | frozenset(gripper_link_ids)
        self.config = config or RefereeConfig()
        self._present: dict[str, int] = dict(spawned.body_ids)
        self._snapshot: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self._contact_force: dict[int, float] = {}
        self._pinched: set[int] = set()
        self.records: list[AttemptRecord] = []
        self.failed_grasps = 0
        self.multi_object_disturbances = 0
        self.finger_collisions = 0
        self.removed: list[str] = []
        self.target_held = False

    @property
    def target(self) -> str:
        """The scene's target label."""
        return self._spawned.scene.target

    @property
    def present_labels(self) -> list[str]:
        """Labels of the objects still in the scene."""
        return list(self._present)

    def _pose(self, body: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=self._client)
        return tuple(pos), tuple(quat)

    def begin_attempt(self) -> None:
        """Snapshot every object's pose and start watching the fingers (call before the approach)."""
        self._snapshot = {label: self._pose(body) for label, body in self._present.items()}
        self._contact_force = {}
        self._pinched = set()

    def watch(self) -> None:
        """Accumulate gripper contacts; call every tick (better: every physics step) of an attempt.

        Normal forces are summed per (link, body) over the contact points of one call, and the largest
        sum over the attempt is kept per body; a body touched by both fingers in one call is pinched.
        """
        per_finger: dict[int, set[int]] = {link: set() for link in self._fingers}
        sums: dict[tuple[int, int], float] = {}
        for c in pb.getContactPoints(bodyA=self._robot, physicsClientId=self._client):
            other, link, force = int(c[2]), int(c[3]), float(c[9])
            if other == self._robot or link not in self._watched:
                continue
            sums[(link, other)] = sums.get((link, other), 0.0) + force
            if link in per_finger:
                per_finger[link].add(other)
        for (_, other), force in sums.items():
            self._contact_force[other] = max(self._contact_force.get(other, 0.0), force)
        if len(per_finger) >= 2:
            self._pinched |= set.intersection(*per_finger.values()) - {self._spawned.table_id}

    def _collisions(self) -> tuple[str, ...]:
        out = []
        for body, force in sorted(self._contact_force.items()):
            if body == self._spawned.table_id and force > self.config.table_contact_force_n:
                out.append(TABLE_NAME)
            elif body not in self._pinched and force > self.config.object_contact_force_n:
                label = self._spawned.label_of(body)
                if label is not None:
                    out.append(label)
        return tuple(out)

    def end_attempt(self, held_by_gripper: bool) -> AttemptRecord:
        """Score the attempt against the snapshot of :meth:`begin_attempt` (call after the lift).

        Args:
            held_by_gripper: the gripper's own object-held signal.

        Returns:
            The record, also appended to :attr:`records`; the counters are updated.

        """
        lifted, affected = [], []
        for label, (pos0, quat0) in self._snapshot.items():
            if label not in self._present:
                continue
            pos, quat = self._pose(self._present[label])
            T0, T1 = from_pos_quat(pos0, quat0), from_pos_quat(pos, quat)
            if pos[2] - pos0[2] >= self.config.lift_height_m:
                lifted.append(label)
            moved = np.linalg.norm(np.subtract(pos, pos0)) > self.config.disturb_position_m
            turned = np.degrees(rotation_angle_rad(T0[:3, :3], T1[:3, :3])) > self.config.disturb_angle_deg
            if moved or turned or label in lifted:
                affected.append(label)
        grasped = lifted[0] if held_by_gripper and len(lifted) == 1 else None
        collisions = self._collisions()
        record = AttemptRecord(
            index=len(self.records) + 1,
            held_by_gripper=held_by_gripper,
            lifted=tuple(lifted),
            affected=tuple(affected),
            grasped=grasped,
            finger_collisions=collisions,
            target_grasped=grasped == self.target and len(affected) == 1 and not collisions,
        )
        self.records.append(record)
        self.failed_grasps += int(record.grasp_failed)
        self.multi_object_disturbances += int(record.multi_object_disturbance)
        self.finger_collisions += int(record.finger_collision)
        self.target_held = self.target_held or record.target_grasped
        return record

    def restore(self) -> None:
        """Put every object still in the scene back to its pose at :meth:`begin_attempt`, at rest.

        Open the gripper and move it clear first: a restored object must not land inside a finger.
        """
        for label, (pos, quat) in self._snapshot.items():
            if label in self._present:
                body = self._present[label]
                pb.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self._client)
                pb.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self._client)

    def remove_lifted(self, record: AttemptRecord) -> str | None:
        """Take the object a successful attempt picked up out of the scene (the experimenter's hand).

        Returns:
            The removed label, or None when the attempt picked nothing up.

        """
        if record.grasped is None or record.grasped not in self._present:
            return None
        body = self._present.pop(record.grasped)
        pb.removeBody(body, physicsClientId=self._client)
        self.removed.append(record.grasped)
        return record.grasped

    def apply_protocol(self, record: AttemptRecord) -> str:
        """What the experimenter does after an attempt: keep, clear or reset the scene.

        A clean grasp of the target ends the trial with the target held (the scene is left as it is); a
        clean grasp of another object removes it; any event (failure, disturbance, collision) restores.

        Returns:
            "target held", "removed <label>" or "restored".

        """
        if record.target_grasped:
            return "target held"
        if record.clean_success:
            return f"removed {self.remove_lifted(record)}"
        self.restore()
        return "restored"

    @property
    def attempts(self) -> int:
        """Grasp attempts so far."""
        return len(self.records)

    @property
    def successful_grasps(self) -> int:
        """Clean successful grasps of any object (numerator of the paper's GSR)."""
        return sum(r.clean_success for r in self.records)

    @property
    def abort_reason(self) -> str | None:
        """Why the trial ended without the target, or None while it goes on (or after success)."""
        limit = self.config.max_events
        if self.target_held:
            return None
        for count, what in (
            (self.failed_grasps, "failed grasps"),
            (self.multi_object_disturbances, "grasps that disturbed more than one object"),
            (self.finger_collisions, "finger collisions"),
        ):
            if count >= limit:
                return f"{count} {what} (limit {limit})"
        return None

    def trial_over(self) -> bool:
        """The target is held, or one of the abort conditions reached its limit."""
        return self.target_held or self.abort_reason is not None

    def visible_pixels(self, body_ids_image: NDArray[np.int32]) -> dict[str, int]:
        """Pixel count of every object still in the scene in a body-id image (e.g. a segmentation)."""
        return {label: int(np.count_nonzero(body_ids_image == body)) for label, body in self._present.items()}

    def ground_truth_boxes(self) -> dict[str, OrientedBox]:
        """The true oriented box of every object still in the scene (for evaluation commands only)."""
        out = {}
        for label, body in self._present.items():
            pos, quat = self._pose(body)
            T = from_pos_quat(pos, quat)
            size = np.asarray(self._spawned.scene.object(label).size, dtype=float)
            out[label] = OrientedBox(center_world=T[:3, 3], R_world_box=T[:3, :3], extent_m=size)
        return out
