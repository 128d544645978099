r"""The Robotiq gripper URCap's ASCII socket: one request, one answer, never a hang.

The URCap on the UR controller listens on TCP port 63352 (``URCAP_PORT``) and speaks a line protocol:

* ``SET VAR n [VAR n ...]\\n`` sets registers (ACT, GTO, POS, SPE, FOR, ATR, ARD); the answer is ``ack``.
* ``GET VAR\\n`` reads one register; the answer is ``VAR n`` (STA, OBJ, FLT, PRE, POS, ...). While the
  robot is in an emergency stop the URCap answers ``VAR ?``.

The vendor's own clients treat each answer as one packet; ``ack`` comes without a newline, register
answers may end in one. :class:`UrcapClient` accepts both and bounds every call by a timeout, so a silent
or dropped controller becomes a :class:`UrcapError` (with a :class:`~drivers.protocols.FaultKind`).
"""

from __future__ import annotations

import re
import socket
import threading
import time

from drivers.protocols import FaultKind

URCAP_PORT = 63352
"""TCP port of the Robotiq gripper URCap's socket server on the UR controller."""

ENCODING = "ascii"

_REGISTER_ANSWER = re.compile(r"^([A-Z]{3}) (\?|-?\d+)$")
_WRITABLE = frozenset({"ACT", "GTO", "ATR", "ARD", "POS", "SPE", "FOR"})
_READABLE = _WRITABLE | frozenset({"STA", "OBJ", "FLT", "PRE"})


class UrcapError(Exception):
    """A request to the URCap failed; ``kind`` says how (timeout, dropped connection, e-stop, bad answer)."""

    def __init__(self, kind: FaultKind, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class UrcapClient:
    """A thread-safe client of the URCap socket with a deadline on every call.

    Args:
        host: the UR controller's address.
        port: the URCap's port.
        timeout_s: the longest a connect or a request/answer may take (s).

    """

    def __init__(self, host: str, port: int = URCAP_PORT, *, timeout_s: float = 1.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._sock: socket.socket | None = None
        self._buffer = b""
        self._lock = threading.Lock()

    @property
    def connected(self) -> bool:
        """Whether a connection is open (it may still turn out dropped on the next request)."""
        return self._sock is not None

    def connect(self) -> None:
        """Open the connection (closing any previous one).

        Raises:
            UrcapError: ``CONNECTION_LOST`` when the controller refuses or does not answer in time.

        """
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as exc:
            raise UrcapError(
                FaultKind.CONNECTION_LOST,
                f"cannot connect to the gripper URCap at {self.host}:{self.port}: {exc}",
            ) from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            self._sock, self._buffer = sock, b""

    def close(self) -> None:
        """Close the connection (no-op when closed)."""
        with self._lock:
            if self._sock is not None:
                self._sock.close()
            self._sock, self._buffer = None, b""

    def set_vars(self, values: dict[str, int]) -> None:
        """Set registers in one ``SET`` line, in the given order, and wait for the ``ack``.

        Raises:
            UrcapError: the controller did not acknowledge in time, dropped the connection or answered
                something else than ``ack``.

        """
        for name, value in values.items():
            if name not in _WRITABLE or not 0 <= int(value) <= 255:
                raise ValueError(f"cannot set gripper register {name}={value}")
        line = "SET " + " ".join(f"{name} {int(value)}" for name, value in values.items())
        answer = self._request(line)
        if answer != "ack":
            raise UrcapError(FaultKind.DEVICE_ERROR, f"gripper URCap answered {answer!r} to {line!r}")

    def get_var(self, name: str) -> int:
        """Read one register.

        Raises:
            UrcapError: ``EMERGENCY_STOP`` when the URCap answers ``?``; ``TIMEOUT`` or
                ``CONNECTION_LOST`` when no answer comes; ``DEVICE_ERROR`` for an answer that is not
                ``NAME n``.

        """
        if name not in _READABLE:
            raise ValueError(f"unknown gripper register {name}")
        answer = self._request(f"GET {name}")
        match = _REGISTER_ANSWER.match(answer)
        if match is None or match.group(1) != name:
            raise UrcapError(FaultKind.DEVICE_ERROR, f"gripper URCap answered {answer!r} to 'GET {name}'")
        if match.group(2) == "?":
            raise UrcapError(
                FaultKind.EMERGENCY_STOP, f"gripper URCap answers '?' for {name}: the robot is in an e-stop"
            )
        return int(match.group(2))

    def _request(self, line: str) -> str:
        with self._lock:
            sock = self._sock
            if sock is None:
                raise UrcapError(FaultKind.CONNECTION_LOST, "not connected to the gripper URCap")
            deadline = time.monotonic() + self.timeout_s
            try:
                sock.settimeout(self.timeout_s)
                sock.sendall((line + "\n").encode(ENCODING))
                return self._read_answer(sock, deadline, line)
            except UrcapError:
                self._drop()
                raise
            except OSError as exc:
                self._drop()
                raise UrcapError(FaultKind.CONNECTION_LOST, f"gripper URCap connection lost: {exc}") from None

    def _read_answer(self, sock: socket.socket, deadline: float, line: str) -> str:
        while True:
            self._buffer = self._buffer.lstrip(b"\r\n ")
            answer = self._complete_answer()
            if answer is not None:
                return answer
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise UrcapError(
                    FaultKind.TIMEOUT, f"gripper URCap did not answer {line!r} within {self.timeout_s} s"
                )
            sock.settimeout(remaining)
            try:
                chunk = sock.recv(1024)
            except TimeoutError:
                continue
            if not chunk:
                raise UrcapError(FaultKind.CONNECTION_LOST, "gripper URCap closed the connection")
            self._buffer += chunk

    def _complete_answer(self) -> str | None:
        """Take one answer off the buffer: up to a newline, or a whole ``ack`` / ``NAME n`` packet."""
        if b"\n" in self._buffer:
            head, _, self._buffer = self._buffer.partition(b"\n")
            return head.decode(ENCODING, errors="replace").strip()
        text = self._buffer.decode(ENCODING, errors="replace").strip()
        if text == "ack" or _REGISTER_ANSWER.match(text):
            self._buffer = b""
            return text
        return None

    def _drop(self) -> None:
        # After a timeout or error the stream may hold a late answer; a fresh connection is the only
        # way to keep requests and answers paired.
        if self._sock is not None:
            self._sock.close()
        self._sock, self._buffer = None, b""
