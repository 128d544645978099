"""Fakes of ``ur-rtde``'s ``rtde_control`` and ``rtde_receive`` modules at the library boundary.

Same class and method names as the library (``RTDEControlInterface(host)``, ``moveJ(q, speed,
acceleration, asynchronous)``, ``speedL``, ``stopJ``/``stopL``/``speedStop``, ``getSafetyMode()``, ...);
``getAsyncOperationProgress()`` is >= 0 while a move runs and, when none runs, a negative value that
toggles between -1 and -2 from one move's end to the next. A toy robot on a manual clock stands behind
them: its kinematics put the TCP at ``0.1 * q[:3] + offset`` with the axis-angle ``0.1 * q[3:]``, so
poses and joints convert exactly. Setting ``dropped`` makes every call raise ``RuntimeError`` as the
library does after a lost connection, until ``reconnect()``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

START_LATENCY_S = 0.05
"""A move starts (progress 0) this long after it was sent."""

SAFETY_NORMAL = 1


TOY_OFFSET = (0.0, 0.0, 0.5)
"""Default base-frame TCP position at zero joints (m)."""


def fk(q: list[float] | np.ndarray, offset: tuple[float, float, float] = TOY_OFFSET) -> list[float]:
    """Return the toy kinematics' TCP pose for ``q``."""
    q = np.asarray(q, dtype=float)
    return [*(0.1 * q[:3] + np.asarray(offset)), *(0.1 * q[3:])]


def ik(pose: list[float], offset: tuple[float, float, float] = TOY_OFFSET) -> list[float]:
    """Return the joints of a toy pose."""
    p = np.asarray(pose, dtype=float)
    return [*((p[:3] - np.asarray(offset)) / 0.1), *(p[3:] / 0.1)]


class FakeRobot:
    """The toy robot both interfaces talk to; ``advance`` moves its clock."""

    def __init__(self) -> None:
        self.t = 0.0
        self.offset = TOY_OFFSET
        self.q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        self.qd = np.zeros(6)
        self.safety_mode = SAFETY_NORMAL
        self.program_running = True
        self.dropped = False
        self.reject_moves = False
        self.calls: list[tuple[str, tuple[object, ...]]] = []
        self._move: tuple[float, float, np.ndarray, np.ndarray] | None = None  # start, end, q0, q1
        self._twist: np.ndarray | None = None
        self._idle_progress = -1
        self.silently_drop_moves = False

    def advance(self, dt: float) -> None:
        """Move time forward by ``dt`` (s) in small steps."""
        steps = max(1, int(round(dt / 0.01)))
        for _ in range(steps):
            self.t += dt / steps
            if self._twist is not None and self.safety_mode == SAFETY_NORMAL:
                self.q[:3] += self._twist[:3] / 0.1 * (dt / steps)
            if self._move is not None:
                start, end, q0, q1 = self._move
                s = float(np.clip((self.t - start) / (end - start), 0.0, 1.0))
                if self.safety_mode == SAFETY_NORMAL:
                    self.q = q0 + s * (q1 - q0)
                if self.t >= end:
                    self._end()

    def progress(self) -> int:
        """Return the async operation progress."""
        if self._move is None or self.t < self._move[0]:
            return self._idle_progress
        return 0

    def start_move(self, q_target: list[float], speed: float) -> bool:
        """Start a move toward ``q_target`` at ``speed`` (rad/s of the toy joints)."""
        if self.reject_moves or self.safety_mode != SAFETY_NORMAL:
            return False
        q1 = np.asarray(q_target, dtype=float)
        duration = max(float(np.max(np.abs(q1 - self.q))) / speed, 0.05)
        start = self.t + START_LATENCY_S
        self._twist = None
        if not self.silently_drop_moves:
            self._move = (start, start + duration, self.q.copy(), q1)
        return True

    def halt(self) -> None:
        """Stop any motion where it is."""
        if self._move is not None:
            self._end()
        self._twist = None

    def _end(self) -> None:
        self._move = None
        self._idle_progress = -2 if self._idle_progress == -1 else -1

    def record(self, name: str, *args: object) -> None:
        """Log a call; raise as the library does when the connection is gone."""
        if self.dropped:
            raise RuntimeError("RTDE connection lost")
        self.calls.append((name, args))


class FakeControl:
    """``rtde_control.RTDEControlInterface`` over a :class:`FakeRobot`."""

    def __init__(self, robot: FakeRobot, host: str) -> None:
        self.robot, self.host = robot, host

    def setTcp(self, pose: list[float]) -> bool:  # noqa: N802 - the library's names
        self.robot.record("setTcp", pose)
        return True

    def setPayload(self, mass: float, cog: list[float]) -> bool:  # noqa: N802
        self.robot.record("setPayload", mass, cog)
        return True

    def setWatchdog(self, min_frequency: float) -> bool:  # noqa: N802
        self.robot.record("setWatchdog", min_frequency)
        return True

    def kickWatchdog(self) -> bool:  # noqa: N802
        self.robot.record("kickWatchdog")
        return True

    def moveJ(self, q: list[float], speed: float, acceleration: float, asynchronous: bool) -> bool:  # noqa: N802
        self.robot.record("moveJ", q, speed, acceleration, asynchronous)
        return self.robot.start_move(q, speed)

    def moveL(self, pose: list[float], speed: float, acceleration: float, asynchronous: bool) -> bool:  # noqa: N802
        self.robot.record("moveL", pose, speed, acceleration, asynchronous)
        return self.robot.start_move(ik(pose, self.robot.offset), speed / 0.1)

    def speedL(self, xd: list[float], acceleration: float, time: float) -> bool:  # noqa: N802
        self.robot.record("speedL", xd, acceleration, time)
        if self.robot.safety_mode != SAFETY_NORMAL:
            return False
        self.robot._move, self.robot._twist = None, np.asarray(xd, dtype=float)
        return True

    def stopJ(self, a: float) -> None:  # noqa: N802
        self.robot.record("stopJ", a)
        self.robot.halt()

    def stopL(self, a: float) -> None:  # noqa: N802
        self.robot.record("stopL", a)
        self.robot.halt()

    def speedStop(self, a: float) -> None:  # noqa: N802
        self.robot.record("speedStop", a)
        self.robot.halt()

    def getAsyncOperationProgress(self) -> int:  # noqa: N802
        self.robot.record("getAsyncOperationProgress")
        return self.robot.progress()

    def getInverseKinematics(self, pose: list[float], qnear: list[float]) -> list[float]:  # noqa: N802
        self.robot.record("getInverseKinematics", pose, qnear)
        return ik(pose, self.robot.offset)

    def getForwardKinematics(self, q: list[float]) -> list[float]:  # noqa: N802
        self.robot.record("getForwardKinematics", q)
        return fk(q, self.robot.offset)

    def isConnected(self) -> bool:  # noqa: N802
        return not self.robot.dropped

    def isProgramRunning(self) -> bool:  # noqa: N802
        self.robot.record("isProgramRunning")
        return self.robot.program_running

    def reconnect(self) -> bool:
        self.robot.dropped = False
        return True

    def disconnect(self) -> None:
        self.robot.record("disconnect")


class FakeReceive:
    """``rtde_receive.RTDEReceiveInterface`` over a :class:`FakeRobot`."""

    def __init__(self, robot: FakeRobot, host: str) -> None:
        self.robot, self.host = robot, host

    def getActualQ(self) -> list[float]:  # noqa: N802
        self.robot.record("getActualQ")
        return [float(v) for v in self.robot.q]

    def getActualQd(self) -> list[float]:  # noqa: N802
        self.robot.record("getActualQd")
        return [float(v) for v in self.robot.qd]

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        self.robot.record("getActualTCPPose")
        return fk(self.robot.q, self.robot.offset)

    def getSafetyMode(self) -> int:  # noqa: N802
        self.robot.record("getSafetyMode")
        return self.robot.safety_mode

    def isConnected(self) -> bool:  # noqa: N802
        return not self.robot.dropped

    def reconnect(self) -> bool:
        self.robot.dropped = False
        return True

    def disconnect(self) -> None:
        self.robot.record("disconnect")


def fake_modules(robot: FakeRobot) -> tuple[SimpleNamespace, SimpleNamespace]:
    """Return stand-ins for the ``rtde_control`` and ``rtde_receive`` modules bound to ``robot``."""
    control = SimpleNamespace(RTDEControlInterface=lambda host: FakeControl(robot, host))
    receive = SimpleNamespace(RTDEReceiveInterface=lambda host: FakeReceive(robot, host))
    return control, receive
