"""``RobotiqGripper``: the Robotiq 2F-85 behind :class:`drivers.protocols.Gripper`, over the URCap socket.

Registers (Robotiq 2F-85 manual; the ``GET``/``SET`` names of the URCap socket):

* ``ACT`` activation request; ``STA`` gripper status: 0 reset, 1 activating, 3 activated.
* ``POS`` requested position on ``SET`` / actual position on ``GET`` (0 = open .. 255 = closed);
  ``PRE`` echoes the request once the gripper took it; ``SPE``/``FOR`` speed and force (0..255);
  ``GTO`` 1 = go to the requested position.
* ``OBJ`` object detection: 0 fingers moving, 1 stopped by an object while opening, 2 stopped by an
  object while closing, 3 at the requested position (no object).
* ``FLT`` fault code (0 = none; 0x05/0x07 priority, 0x08/0x09 minor, 0x0A.. major).

Every method is non-blocking (one or two request/answer pairs, each bounded by the client's timeout):
:meth:`RobotiqGripper.start_activation` starts the activation, :meth:`RobotiqGripper.poll_activation`
advances it.
A timeout, a dropped connection or an e-stop answer is latched as a :class:`~drivers.protocols.DeviceFault`
that :meth:`RobotiqGripper.fault` reports; the protocol's queries then return the last known values.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.protocols import DeviceFault, FaultKind
from drivers.robotiq.urcap import UrcapClient, UrcapError

STA_ACTIVATED = 3
"""``GET STA`` once the activation finished."""

OBJ_MOVING, OBJ_STOPPED_OPENING, OBJ_STOPPED_CLOSING, OBJ_AT_POSITION = 0, 1, 2, 3
"""Values of ``GET OBJ``."""

POS_CLOSED_REQUEST = 255
"""``POS`` requested by :meth:`RobotiqGripper.close`: the end of the stroke, so the fingers squeeze."""

FAULT_NAMES: dict[int, str] = {
    0x05: "action delayed: the activation must finish first",
    0x07: "the activation bit must be set before a motion",
    0x08: "maximum operating temperature exceeded",
    0x09: "no communication for at least 1 s",
    0x0A: "under minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal fault",
    0x0D: "activation fault (interference during the activation)",
    0x0E: "overcurrent",
    0x0F: "automatic release completed",
}
"""Meaning of the 2F-85's ``FLT`` codes (Robotiq 2F-85 manual, fault status)."""


class Activation(enum.Enum):
    """Where the activation of the gripper stands."""

    INACTIVE = "inactive"
    RESETTING = "resetting"
    """``ACT 0`` sent; waiting for ``STA 0`` before the rising edge of ``ACT``."""
    ACTIVATING = "activating"
    """``ACT 1`` sent; waiting for ``STA 3`` (the fingers travel their stroke once)."""
    ACTIVE = "active"
    FAILED = "failed"
    """The activation did not finish within ``RobotiqConfig.activation_timeout_s`` or the gripper faulted."""


@dataclass(frozen=True)
class WidthCalibration:
    """Map between the ``POS`` register and the opening between the fingertips, linear in between.

    Measure it on the cell: open fully and read ``POS`` (``visograsp gripper --host H status``) and the
    opening; close on nothing and read ``POS`` again (the fingertips touch: width 0).

    Attributes:
        open_position: ``POS`` reading when fully open.
        closed_position: ``POS`` reading when closed on nothing.
        open_width_m: opening at ``open_position`` (m).
        closed_width_m: opening at ``closed_position`` (m).

    """

    open_position: int = 0
    closed_position: int = 227
    open_width_m: float = 0.085
    closed_width_m: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.open_position < self.closed_position <= 255:
            raise ValueError(
                f"open_position {self.open_position} must be below closed_position "
                f"{self.closed_position} (0..255)"
            )
        if not self.open_width_m > self.closed_width_m >= 0.0:
            raise ValueError("open_width_m must exceed closed_width_m >= 0")

    def width_m(self, position: int) -> float:
        """Fingertip opening (m) at a ``POS`` reading, clipped to the calibrated range."""
        f = (position - self.open_position) / (self.closed_position - self.open_position)
        f = float(np.clip(f, 0.0, 1.0))
        return self.open_width_m + f * (self.closed_width_m - self.open_width_m)

    def position_for(self, width_m: float) -> int:
        """``POS`` request that opens the fingertips to ``width_m``, clipped to the calibrated range."""
        f = (self.open_width_m - width_m) / (self.open_width_m - self.closed_width_m)
        f = float(np.clip(f, 0.0, 1.0))
        return int(round(self.open_position + f * (self.closed_position - self.open_position)))


@dataclass(frozen=True)
class RobotiqConfig:
    """Settings of the 2F-85 driver.

    Attributes:
        calibration: ``POS`` to width map.
        speed: ``SPE`` of every move (0..255: about 20..150 mm/s).
        min_force_n: grip force at ``FOR 0`` (the 2F-85's range is about 20..235 N).
        max_force_n: grip force at ``FOR 255`` (N).
        open_force: ``FOR`` of opening moves (0..255).
        activation_timeout_s: the activation must finish within this (s); the 2F-85 needs a few seconds.
        request_timeout_s: a request must reach ``PRE`` (the gripper took it) within this (s).

    """

    calibration: WidthCalibration = WidthCalibration()
    speed: int = 128
    min_force_n: float = 20.0
    max_force_n: float = 235.0
    open_force: int = 64
    activation_timeout_s: float = 10.0
    request_timeout_s: float = 1.0

    def force_register(self, force_n: float) -> int:
        """``FOR`` value for a grip force (N), linear over the 2F-85's range, clipped to 0..255."""
        f = (force_n - self.min_force_n) / (self.max_force_n - self.min_force_n)
        return int(round(255 * float(np.clip(f, 0.0, 1.0))))


@dataclass(frozen=True)
class GripperStatus:
    """One reading of the gripper's registers (``visograsp gripper status``)."""

    activated: bool
    status: int
    position: int
    requested_position: int
    object_status: int
    fault: int
    width_m: float

    @property
    def object_detected(self) -> bool:
        """Whether the fingers stopped on an object (``OBJ`` 1 or 2)."""
        return self.object_status in (OBJ_STOPPED_OPENING, OBJ_STOPPED_CLOSING)

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "activated": self.activated,
            "status": self.status,
            "position": self.position,
            "requested_position": self.requested_position,
            "object_detected": self.object_detected,
            "object_status": self.object_status,
            "fault": self.fault,
            "width_m": round(self.width_m, 4),
        }


class RobotiqGripper:
    """The 2F-85 on a UR controller; satisfies :class:`drivers.protocols.Gripper`.

    Args:
        client: a connected (or connectable) URCap client.
        config: calibration, speed, force map, timeouts.
        clock: monotonic time (s) for the activation and request deadlines.

    """

    def __init__(
        self, client: UrcapClient, config: RobotiqConfig, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._client, self._config, self._clock = client, config, clock
        self._activation = Activation.INACTIVE
        self._activation_deadline = 0.0
        self._requested: int | None = None
        self._request_deadline = 0.0
        self._closing = False
        self._fault: DeviceFault | None = None
        self._position = config.calibration.open_position
        self._object_status = OBJ_AT_POSITION

    @property
    def max_width_m(self) -> float:
        """Largest opening (m): the calibrated open width."""
        return self._config.calibration.open_width_m

    @property
    def activation(self) -> Activation:
        """The activation state as of the last :meth:`poll_activation`."""
        return self._activation

    def start_activation(self) -> Activation:
        """Start activating: reset (``ACT 0``) unless ``STA`` already says activated; returns at once."""
        status = self._get("STA")
        if status is None:
            return self._fail_activation()
        if status == STA_ACTIVATED:
            self._activation = Activation.ACTIVE
            return self._activation
        if self._set({"ACT": 0, "ATR": 0}):
            self._activation = Activation.RESETTING
            self._activation_deadline = self._clock() + self._config.activation_timeout_s
            return self._activation
        return self._fail_activation()

    def poll_activation(self) -> Activation:
        """Advance the activation by one non-blocking step and return where it stands."""
        if self._activation in (Activation.INACTIVE, Activation.ACTIVE, Activation.FAILED):
            return self._activation
        status = self._get("STA")
        if status is None:
            return self._fail_activation()
        if self._activation is Activation.RESETTING and status == 0:
            if not self._set({"ACT": 1}):
                return self._fail_activation()
            self._activation = Activation.ACTIVATING
        elif self._activation is Activation.ACTIVATING and status == STA_ACTIVATED:
            if not self._set({"GTO": 1}):
                return self._fail_activation()
            self._activation = Activation.ACTIVE
            return self._activation
        if self._clock() > self._activation_deadline:
            self._latch(
                FaultKind.TIMEOUT,
                f"activation did not finish within {self._config.activation_timeout_s} s (STA {status})",
            )
            return self._fail_activation()
        return self._activation

    def open(self, width_m: float | None = None) -> None:
        """Start opening to ``width_m`` (fully when None), with the configured speed and opening force."""
        calibration = self._config.calibration
        position = calibration.open_position if width_m is None else calibration.position_for(width_m)
        self._move(position, self._config.open_force, closing=False)

    def close(self, force_n: float) -> None:
        """Start closing to the end of the stroke with a grip force limit (N)."""
        self._move(POS_CLOSED_REQUEST, self._config.force_register(force_n), closing=True)

    def width_m(self) -> float:
        """Return the opening from ``POS`` through the calibration (the last reading when faulted)."""
        position = self._get("POS")
        if position is not None:
            self._position = position
        return self._config.calibration.width_m(self._position)

    def is_moving(self) -> bool:
        """Whether the last move is still running: not yet taken (``PRE``) or ``OBJ`` 0."""
        if self._requested is None or self._fault is not None:
            return False
        requested = self._get("PRE")
        if requested is None:
            return False
        if requested != self._requested:
            if self._clock() > self._request_deadline:
                self._latch(
                    FaultKind.DEVICE_ERROR,
                    f"the gripper did not take POS {self._requested} within "
                    f"{self._config.request_timeout_s} s (PRE {requested}; is it activated?)",
                )
                return False
            return True
        obj = self._get("OBJ")
        if obj is None:
            return False
        self._object_status = obj
        return obj == OBJ_MOVING

    def object_held(self) -> bool:
        """Whether the closing fingers stopped on an object (``OBJ`` 2)."""
        if not self._closing or self._fault is not None:
            return False
        obj = self._get("OBJ")
        if obj is not None:
            self._object_status = obj
        return self._object_status == OBJ_STOPPED_CLOSING

    def fault(self) -> DeviceFault | None:
        """Return the latched connection/timeout fault, else the ``FLT`` register's fault when non-zero."""
        if self._fault is not None:
            return self._fault
        code = self._get("FLT")
        if code is None or code == 0:
            return self._fault
        name = FAULT_NAMES.get(code, "unknown fault")
        return DeviceFault("gripper", FaultKind.DEVICE_ERROR, f"2F-85 fault 0x{code:02X}: {name}")

    def status(self) -> GripperStatus:
        """Read every register the bring-up command prints.

        Raises:
            UrcapError: the URCap did not answer (the fault is latched too).

        """
        try:
            values = {name: self._client.get_var(name) for name in ("STA", "POS", "PRE", "OBJ", "FLT")}
        except UrcapError as exc:
            self._latch(exc.kind, str(exc))
            raise
        return GripperStatus(
            activated=values["STA"] == STA_ACTIVATED,
            status=values["STA"],
            position=values["POS"],
            requested_position=values["PRE"],
            object_status=values["OBJ"],
            fault=values["FLT"],
            width_m=self._config.calibration.width_m(values["POS"]),
        )

    def reconnect(self) -> bool:
        """Open a fresh connection and clear the latched fault; True when the URCap answers again."""
        self._fault = None
        try:
            self._client.connect()
        except UrcapError as exc:
            self._latch(exc.kind, str(exc))
            return False
        return self._get("STA") is not None

    def close_connection(self) -> None:
        """Close the URCap connection (the gripper keeps its state)."""
        self._client.close()

    def _move(self, position: int, force: int, *, closing: bool) -> None:
        if self._fault is not None:
            return
        speed = int(np.clip(self._config.speed, 0, 255))
        if self._set({"POS": position, "SPE": speed, "FOR": force, "GTO": 1}):
            self._requested, self._closing = position, closing
            self._request_deadline = self._clock() + self._config.request_timeout_s
            self._object_status = OBJ_MOVING

    def _get(self, name: str) -> int | None:
        try:
            return self._client.get_var(name)
        except UrcapError as exc:
            self._latch(exc.kind, str(exc))
            return None

    def _set(self, values: dict[str, int]) -> bool:
        try:
            self._client.set_vars(values)
        except UrcapError as exc:
            self._latch(exc.kind, str(exc))
            return False
        return True

    def _latch(self, kind: FaultKind, message: str) -> None:
        if self._fault is None:
            self._fault = DeviceFault("gripper", kind, message)

    def _fail_activation(self) -> Activation:
        self._activation = Activation.FAILED
        return self._activation
