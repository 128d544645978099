"""A minimal blocking WebSocket client (RFC 6455) speaking Foxglove's WebSocket protocol, for tests.

Only what a viewer needs: the opening handshake with the ``foxglove.sdk.v1`` subprotocol, reading text
(JSON control messages) and binary frames (message data: opcode 1, uint32 subscription id, uint64 log
time, payload), sending masked text frames (subscribe), answering pings.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
from dataclasses import dataclass
from typing import Any

GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG = 0x1, 0x2, 0x8, 0x9, 0xA
MESSAGE_DATA = 0x01
"""First byte of a binary server message carrying a channel's message."""


@dataclass(frozen=True)
class MessageData:
    """One message of a subscribed channel."""

    subscription_id: int
    log_time_ns: int
    payload: bytes


class FoxgloveClient:
    """Connects to ``ws://host:port``; ``recv`` returns JSON dicts (text) or :class:`MessageData`."""

    def __init__(self, host: str, port: int, timeout_s: float = 10.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n"
        )
        self.sock.sendall(request.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                raise ConnectionError("server closed during the handshake")
            head += chunk
        lines = head.decode().split("\r\n")
        if " 101 " not in lines[0]:
            raise ConnectionError(f"handshake refused: {lines[0]}")
        headers = {
            k.strip().lower(): v.strip() for k, _, v in (line.partition(":") for line in lines[1:] if line)
        }
        accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
        if headers.get("sec-websocket-accept") != accept:
            raise ConnectionError("bad Sec-WebSocket-Accept")
        self.subprotocol = headers.get("sec-websocket-protocol", "")

    def _read_exact(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("connection closed")
            data += chunk
        return data

    def _frame(self) -> tuple[int, bytes]:
        opcode, payload = -1, b""
        while True:
            b0, b1 = self._read_exact(2)
            length = b1 & 0x7F
            if length == 126:
                length = struct.unpack(">H", self._read_exact(2))[0]
            elif length == 127:
                length = struct.unpack(">Q", self._read_exact(8))[0]
            mask = self._read_exact(4) if b1 & 0x80 else b""
            data = self._read_exact(length)
            if mask:
                data = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
            op = b0 & 0x0F
            if op == OP_PING:
                self._send(OP_PONG, data)
                continue
            if op != 0:
                opcode = op
            payload += data
            if b0 & 0x80:
                return opcode, payload

    def _send(self, opcode: int, data: bytes) -> None:
        mask = os.urandom(4)
        n = len(data)
        header = bytes([0x80 | opcode])
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack(">Q", n)
        self.sock.sendall(header + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def send_json(self, message: dict[str, Any]) -> None:
        """Send a control message (e.g. subscribe)."""
        self._send(OP_TEXT, json.dumps(message).encode())

    def recv(self) -> dict[str, Any] | MessageData:
        """The next server message."""
        while True:
            opcode, payload = self._frame()
            if opcode == OP_TEXT:
                return dict(json.loads(payload))
            if opcode == OP_BINARY and payload and payload[0] == MESSAGE_DATA:
                sub, t_ns = struct.unpack_from("<IQ", payload, 1)
                return MessageData(sub, t_ns, payload[13:])
            if opcode == OP_CLOSE:
                raise ConnectionError("server closed the connection")

    def close(self) -> None:
        """Close the socket (no closing handshake: the tests do not need one)."""
        self.sock.close()
