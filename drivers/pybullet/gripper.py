"""``SimGripper``: a Robotiq 2F-85-like parallel-jaw gripper behind :class:`drivers.protocols.Gripper`.

Both prismatic fingers are position-controlled to the same half-opening with the force limit as their
motor force (the 2F-85's linkage keeps its fingers symmetric; commanding both alike does the same here).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from drivers.protocols import DeviceFault
from drivers.pybullet.assets.ur10e_2f85 import FINGER_MAX_FORCE_N, FINGER_MAX_VELOCITY_MPS, MAX_OPENING_M


@dataclass(frozen=True)
class SimGripperConfig:
    """Settings of the simulated gripper.

    Attributes:
        open_force_n: motor force per finger while opening (N).
        max_velocity_mps: finger speed (m/s per finger).
        still_travel_m: the fingers count as stopped while the opening varied by less than this over
            the last ``still_substeps`` physics steps (m): like the 2F-85's stall detection, it ignores
            the jitter of pads pressing a light object, which a velocity threshold would not.
        still_substeps: physics steps over which the opening must stay within ``still_travel_m``.
        held_min_width_m: closed fingers stopped wider than this report an object held (m); the
            pads touch at 0. Like the 2F-85's status, the detection latches once the fingers stopped on
            something and clears when they close below this width (the object slipped out).
        pad_lateral_friction: Coulomb friction coefficient of the finger pads.
        pad_spinning_friction: torsional friction of the pads (keeps cylinders from spinning out, m).
        pad_rolling_friction: rolling friction of the pads (m).

    """

    open_force_n: float = 40.0
    max_velocity_mps: float = FINGER_MAX_VELOCITY_MPS
    still_travel_m: float = 0.001
    still_substeps: int = 24
    held_min_width_m: float = 0.003
    pad_lateral_friction: float = 1.2
    pad_spinning_friction: float = 0.02
    pad_rolling_friction: float = 0.0005


class SimGripper:
    """The simulated gripper; satisfies :class:`drivers.protocols.Gripper`."""

    def __init__(
        self, client_id: int, body_id: int, finger_joint_ids: tuple[int, int], *, config: SimGripperConfig
    ) -> None:
        """Wrap the finger joints of a loaded robot and give the pads their friction.

        Args:
            client_id: PyBullet client.
            body_id: the robot body.
            finger_joint_ids: joint (= child link) indices of the two fingers.
            config: gripper settings.

        """
        self._client, self._body, self._fingers, self._config = client_id, body_id, finger_joint_ids, config
        for j in finger_joint_ids:
            pb.changeDynamics(
                body_id,
                j,
                lateralFriction=config.pad_lateral_friction,
                spinningFriction=config.pad_spinning_friction,
                rollingFriction=config.pad_rolling_friction,
                frictionAnchor=True,
                physicsClientId=client_id,
            )
        self._closing = False
        self._contact = False
        self._widths: deque[float] = deque(maxlen=config.still_substeps)
        self._still = True
        self._command(MAX_OPENING_M / 2, config.open_force_n)

    @property
    def max_width_m(self) -> float:
        """Largest opening (m)."""
        return MAX_OPENING_M

    @property
    def closing(self) -> bool:
        """Whether the last command was a close (the pads may then press on an object)."""
        return self._closing

    def open(self, width_m: float | None = None) -> None:
        """Start opening to ``width_m`` (fully when None), clipped to the stroke."""
        width = MAX_OPENING_M if width_m is None else float(np.clip(width_m, 0.0, MAX_OPENING_M))
        self._closing = False
        self._command(width / 2, self._config.open_force_n)

    def close(self, force_n: float) -> None:
        """Start closing with ``force_n`` per finger, clipped to the 2F-85's maximum."""
        self._closing = True
        self._command(0.0, float(np.clip(force_n, 0.0, FINGER_MAX_FORCE_N)))

    def width_m(self) -> float:
        """Current distance between the finger pads (m)."""
        return float(
            sum(s[0] for s in pb.getJointStates(self._body, self._fingers, physicsClientId=self._client))
        )

    def is_moving(self) -> bool:
        """Whether the opening changed by ``still_travel_m`` or more within the last ``still_substeps``
        steps.
        """
        return not self._still

    def force_n(self) -> float:
        """Mean force of the two finger motors now (N): the 2F-85 reports its motor current instead."""
        states = pb.getJointStates(self._body, self._fingers, physicsClientId=self._client)
        return float(np.mean([abs(s[3]) for s in states]))

    def object_held(self) -> bool:
        """Closed fingers stopped before meeting: the 2F-85's object-detection status."""
        return self._closing and self._contact

    def fault(self) -> DeviceFault | None:
        """Return None: the simulated gripper never faults."""
        return None

    def teleport(self, width_m: float) -> None:
        """Set the opening without simulating the motion and hold it open (trial setup only)."""
        half = float(np.clip(width_m, 0.0, MAX_OPENING_M)) / 2
        for j in self._fingers:
            pb.resetJointState(self._body, j, half, 0.0, physicsClientId=self._client)
        self.open(2 * half)
        self._widths.clear()
        self._still = True

    def after_substep(self) -> None:
        """Update the motion and object detectors (called by the world after every physics step)."""
        states = pb.getJointStates(self._body, self._fingers, physicsClientId=self._client)
        width = sum(s[0] for s in states)
        self._widths.append(width)
        full = len(self._widths) == self._widths.maxlen
        self._still = full and max(self._widths) - min(self._widths) < self._config.still_travel_m
        wide = width > self._config.held_min_width_m
        if not wide:
            self._contact = False
        elif self._closing and not self.is_moving():
            self._contact = True

    def _command(self, half_opening_m: float, force_n: float) -> None:
        self._widths.clear()
        self._still = False
        self._contact = False
        for j in self._fingers:
            pb.setJointMotorControl2(
                self._body,
                j,
                pb.POSITION_CONTROL,
                targetPosition=half_opening_m,
                force=force_n,
                maxVelocity=self._config.max_velocity_mps,
                physicsClientId=self._client,
            )
