"""A local OpenAI-compatible chat-completions server that replays scripted answers (no model).

Used by the tests of the HTTP VLM client and by ``visograsp vlm-check --replay`` to measure the client's
own latency (image encoding, HTTP on loopback, parsing, validation) against a server that answers at once.
It records every request so its format can be checked.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import TracebackType
from typing import Any

POLL_INTERVAL_S = 0.01
"""How often the serving thread checks for shutdown (keeps stop() fast)."""


@dataclass(frozen=True)
class ScriptedReply:
    """One scripted HTTP response.

    Attributes:
        status: HTTP status; 200 sends a chat completion, 404 a vLLM-style "model does not exist" error,
            400 a "response_format not supported" error, anything else a server error body.
        content: the assistant message text of a 200 reply.
        finish_reason: "stop", or "length" for a truncated answer.
        delay_s: wait before answering (a slow server).

    """

    status: int = 200
    content: str = ""
    finish_reason: str = "stop"
    delay_s: float = 0.0


def chat_completion(content: str, model: str, finish_reason: str = "stop") -> dict[str, Any]:
    """An OpenAI chat-completions response body as vLLM writes it."""
    return {
        "id": "chatcmpl-replay",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [
            {"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish_reason}
        ],
        "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0},
    }


def _error_body(status: int, model: str) -> dict[str, Any]:
    if status == 404:
        return {
            "error": {"message": f"The model `{model}` does not exist.", "type": "NotFoundError", "code": 404}
        }
    if status == 400:
        return {
            "error": {"message": "response_format json_schema is not supported", "type": "BadRequestError"}
        }
    return {"error": {"message": "replayed server error", "type": "InternalServerError", "code": status}}


@dataclass
class ReplayServer:
    """Serves ``script`` in order on ``127.0.0.1`` (a free port), then ``default`` forever.

    Attributes:
        script: replies still to send, first first (the server pops them).
        default: reply once the script is exhausted (None: HTTP 500).
        requests: every request received: {"path", "headers", "body"}.

    """

    script: list[ScriptedReply] = field(default_factory=list)
    default: ScriptedReply | None = None
    requests: list[dict[str, Any]] = field(default_factory=list)
    _httpd: ThreadingHTTPServer | None = field(default=None, repr=False)

    @property
    def port(self) -> int:
        """The port the server listens on (after :meth:`start`)."""
        if self._httpd is None:
            raise RuntimeError("ReplayServer is not started")
        return int(self._httpd.server_address[1])

    @property
    def base_url(self) -> str:
        """The OpenAI API root to configure the client with."""
        return f"http://127.0.0.1:{self.port}/v1"

    def next_reply(self) -> ScriptedReply:
        """The reply to the next request."""
        if self.script:
            return self.script.pop(0)
        return self.default or ScriptedReply(status=500)

    def start(self) -> ReplayServer:
        """Bind a free port and serve in a daemon thread."""
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(self))
        self._httpd.daemon_threads = True
        threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": POLL_INTERVAL_S}, daemon=True
        ).start()
        return self

    def stop(self) -> None:
        """Stop serving and release the port."""
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

    def __enter__(self) -> ReplayServer:
        return self.start()

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.stop()


def _handler(server: ReplayServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 - http.server API
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            server.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
            reply = server.next_reply()
            time.sleep(reply.delay_s)
            model = str(body.get("model", ""))
            payload = (
                chat_completion(reply.content, model, reply.finish_reason)
                if reply.status == 200
                else _error_body(reply.status, model)
            )
            data = json.dumps(payload).encode()
            try:
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                return  # the client gave up waiting (slow-server case)

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - http.server API
            """Silence the per-request log lines."""

    return Handler
