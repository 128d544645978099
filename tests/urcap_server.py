"""A protocol-faithful stand-in for the Robotiq gripper URCap's socket server (port 63352), on 127.0.0.1.

It keeps the 2F-85's registers and moves simulated fingers in real time: ``SET`` answers ``ack``
(no newline, as the URCap does), ``GET VAR`` answers ``VAR n``; activation is a rising edge of ``ACT``
that takes ``activation_s`` (STA 0 -> 1 -> 3); a move request is taken after ``take_delay_s`` (``PRE``
echoes it), then the fingers travel at a speed set by ``SPE``; an object at ``object_position`` stops
closing fingers there (OBJ 2; removing it lets them close on, as a slip does), the mechanical end of
the stroke stops them at ``closed_stop`` (OBJ 3).
Faults: ``inject_fault`` sets ``FLT``; ``estop`` makes ``GET`` answer ``?``; ``silent`` swallows requests;
``drop`` closes every connection.
"""

from __future__ import annotations

import socket
import threading
import time
from types import TracebackType

REGISTERS = ("ACT", "GTO", "ATR", "ARD", "POS", "SPE", "FOR", "STA", "OBJ", "FLT", "PRE")


class FakeUrcapServer:
    """Threaded fake URCap; use as a context manager; ``port`` is the bound port."""

    def __init__(
        self,
        *,
        activation_s: float = 0.15,
        take_delay_s: float = 0.02,
        closed_stop: int = 227,
        get_line_end: str = "\n",
    ) -> None:
        self.activation_s, self.take_delay_s, self.closed_stop = activation_s, take_delay_s, closed_stop
        self.get_line_end = get_line_end
        self.object_position: int | None = None
        self.estop = False
        self.silent = False
        self.requests: list[str] = []
        self._lock = threading.Lock()
        self._reg = {"ACT": 0, "GTO": 0, "ATR": 0, "ARD": 0, "POS": 0, "SPE": 0, "FOR": 0, "FLT": 0}
        self._sta, self._obj, self._pre, self._position = 0, 3, 0, 0.0
        self._activation_end: float | None = None
        self._request_taken_at: float | None = None
        self._last_t = time.monotonic()
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.05)
        self.port = int(self._listener.getsockname()[1])
        self._conns: list[socket.socket] = []
        self._running = True
        self._thread = threading.Thread(target=self._accept_loop, daemon=True)
        self._thread.start()

    def __enter__(self) -> FakeUrcapServer:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.shutdown()

    # --- test controls -------------------------------------------------------------------------
    def inject_fault(self, code: int) -> None:
        """Set ``FLT`` (a major fault also stops the fingers)."""
        with self._lock:
            self._reg["FLT"] = code

    def drop(self) -> None:
        """Close every client connection (the controller went away); new connections still work."""
        with self._lock:
            for conn in self._conns:
                try:
                    conn.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                conn.close()
            self._conns.clear()

    def finger_position(self) -> int:
        """Return the simulated fingers' ``POS`` now."""
        with self._lock:
            self._advance(time.monotonic())
            return int(round(self._position))

    def shutdown(self) -> None:
        """Stop accepting and close everything."""
        self._running = False
        self.drop()
        self._listener.close()
        self._thread.join(timeout=2.0)

    # --- protocol ------------------------------------------------------------------------------
    def _accept_loop(self) -> None:
        while self._running:
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                self._conns.append(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        buffer = b""
        while self._running:
            try:
                chunk = conn.recv(1024)
            except OSError:
                return
            if not chunk:
                return
            buffer += chunk
            while b"\n" in buffer:
                line, _, buffer = buffer.partition(b"\n")
                answer = self._handle(line.decode("ascii").strip())
                if answer is None:
                    continue
                try:
                    conn.sendall(answer.encode("ascii"))
                except OSError:
                    return

    def _handle(self, line: str) -> str | None:
        with self._lock:
            self.requests.append(line)
            if self.silent:
                return None
            now = time.monotonic()
            self._advance(now)
            words = line.split()
            if len(words) >= 3 and words[0] == "SET" and len(words) % 2 == 1:
                for name, value in zip(words[1::2], words[2::2], strict=True):
                    self._set(name, int(value), now)
                return "ack"
            if len(words) == 2 and words[0] == "GET" and words[1] in REGISTERS:
                value = "?" if self.estop else str(self._get(words[1]))
                return f"{words[1]} {value}{self.get_line_end}"
            return None

    def _set(self, name: str, value: int, now: float) -> None:
        if name == "ACT":
            if value == 0:
                self._sta, self._activation_end, self._reg["GTO"], self._reg["FLT"] = 0, None, 0, 0
            elif self._reg["ACT"] == 0:
                self._sta, self._activation_end = 1, now + self.activation_s
        elif name == "GTO" and value == 1 and self._sta != 3:
            self._reg["FLT"] = 0x07
        if name in ("POS", "GTO"):
            self._request_taken_at = now + self.take_delay_s
        self._reg[name] = value

    def _get(self, name: str) -> int:
        if name == "STA":
            return self._sta
        if name == "OBJ":
            return self._obj
        if name == "PRE":
            return self._pre
        if name == "POS":
            return int(round(self._position))
        return self._reg[name]

    def _advance(self, now: float) -> None:
        dt, self._last_t = now - self._last_t, now
        if self._activation_end is not None and now >= self._activation_end:
            self._sta, self._activation_end, self._position = 3, None, 0.0
        moving_allowed = self._sta == 3 and self._reg["GTO"] == 1 and self._reg["FLT"] < 0x0A
        if not moving_allowed:
            return
        if self._request_taken_at is not None and now >= self._request_taken_at:
            self._pre, self._request_taken_at, self._obj = self._reg["POS"], None, 0
        if self._obj == 2 and self.object_position is None:
            self._obj = 0  # the object slipped out: the fingers close on
        if self._obj != 0:
            return
        target = min(self._pre, self.closed_stop)
        speed_counts_s = 200.0 + 4.0 * self._reg["SPE"]
        step = speed_counts_s * dt
        closing = target > self._position
        if closing and self.object_position is not None and self._position < self.object_position <= target:
            if self._position + step >= self.object_position:
                self._position, self._obj = float(self.object_position), 2
                return
        if abs(target - self._position) <= step:
            self._position, self._obj = float(target), 3
        else:
            self._position += step if closing else -step
