"""HTTP transport for an OpenAI-compatible ``/chat/completions`` endpoint (stdlib only).

Retries what can heal by itself (connection refused, timeouts, HTTP 408/429/5xx) with bounded
exponential backoff; fails at once, with a message naming the cause, on what cannot (HTTP 404 for an
unknown model, 401/403, other 4xx). The API key travels only in the ``Authorization`` header and is
never part of an error message.

A request has a deadline for the whole exchange (connect, headers, body, retries and backoff), not only
per socket read: a watchdog shuts the socket down when it passes, so a server that trickles its answer
a byte at a time cannot hold the caller longer. The same abort runs when the caller's
:class:`~visograsp_bt.core.cancel.CancelScope` is cancelled (shutdown, a pre-empted leaf).
"""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time
import urllib.parse
from dataclasses import dataclass
from typing import Any

from visograsp_bt.core.cancel import CancelScope, current_scope

RETRYABLE_HTTP_STATUS: frozenset[int] = frozenset({408, 429, 500, 502, 503, 504})
"""HTTP statuses worth retrying: the server is overloaded, restarting or momentarily failing."""

MAX_ERROR_BODY_CHARS = 300
"""How much of a server's error body an error message quotes."""


class VLMError(RuntimeError):
    """The VLM could not answer; the tree can act on it (fall back, re-perceive, abort).

    Attributes:
        attempts: HTTP requests the failing step sent (0 when no request failed).

    """

    def __init__(self, message: str, attempts: int = 0) -> None:
        super().__init__(message)
        self.attempts = attempts


class VLMUnavailableError(VLMError):
    """Server down, unreachable, too slow or failing with 5xx after all retries."""


class VLMModelNotFoundError(VLMError):
    """HTTP 404: the server does not serve the configured model (or the base URL is wrong)."""


class VLMRequestError(VLMError):
    """The server rejected the request (401/403 authentication, other 4xx): retrying will not help."""


class VLMAnswerError(VLMError):
    """The model answered, but never with a valid answer within the allowed re-asks."""


class VLMCancelledError(VLMError):
    """The call was cancelled (shutdown, or the asking leaf was pre-empted); nobody waits for an answer."""


@dataclass(frozen=True)
class ChatReply:
    """The first choice of a chat-completions response.

    Attributes:
        content: the assistant message text ("" when the server sent none).
        finish_reason: "stop", "length" (truncated), ... as the server reported it.
        attempts: HTTP attempts this reply took (1 = no retry).

    """

    content: str
    finish_reason: str
    attempts: int


@dataclass(frozen=True)
class RetryPolicy:
    """Timeout and retry budget of one request.

    Attributes:
        timeout_s: socket timeout of each attempt (connect and each read).
        max_retries: retries after the first attempt, for retryable failures only.
        backoff_s: wait before the first retry; doubled before each further one.

    """

    timeout_s: float
    max_retries: int
    backoff_s: float


def _error_text(raw: bytes) -> str:
    text = raw.decode("utf-8", errors="replace")
    try:
        message = json.loads(text).get("error", {})
        text = message.get("message", text) if isinstance(message, dict) else str(message)
    except (json.JSONDecodeError, AttributeError):
        pass
    return " ".join(str(text).split())[:MAX_ERROR_BODY_CHARS]


def _final_http_error(status: int, reason: str, url: str, model: str, body: str) -> VLMError:
    if status == 404:
        return VLMModelNotFoundError(
            f"HTTP 404 from {url}: model {model!r} is not served there (server said: {body or 'nothing'}); "
            "check the configured model name and base_url"
        )
    if status in (401, 403):
        return VLMRequestError(
            f"HTTP {status} from {url}: authentication refused; check the API key environment variable"
        )
    hint = ""
    if "response_format" in body or "json_schema" in body:
        hint = "; if the server cannot do JSON-schema output, set structured_output to false"
    return VLMRequestError(f"HTTP {status} from {url}: {body or reason}{hint}")


def _parse_reply(raw: bytes, url: str, attempts: int) -> ChatReply:
    try:
        choice = json.loads(raw.decode("utf-8"))["choices"][0]
        content = choice.get("message", {}).get("content") or ""
        finish_reason = choice.get("finish_reason") or "stop"
    except (
        json.JSONDecodeError,
        UnicodeDecodeError,
        KeyError,
        IndexError,
        TypeError,
        AttributeError,
    ) as error:
        raise VLMRequestError(
            f"{url} answered without an OpenAI chat-completions body ({error!r})", attempts
        ) from error
    return ChatReply(content=str(content), finish_reason=str(finish_reason), attempts=attempts)


def _abort(connection: http.client.HTTPConnection) -> None:
    """Unblock whatever the connection's socket is waiting on (called from another thread)."""
    sock = connection.sock
    if sock is not None:
        sock.shutdown(socket.SHUT_RDWR)


def _exchange(
    url: str,
    body: bytes,
    headers: dict[str, str],
    *,
    read_timeout_s: float,
    remaining_s: float,
    scope: CancelScope | None,
) -> tuple[int, str, bytes]:
    """One POST; returns (status, reason, body). A watchdog aborts it after ``remaining_s``.

    The connection is opened first (bounded by its timeout, at most ``remaining_s``) so that the watchdog
    and a cancellation always find a socket to shut down.
    """
    ends_s = time.monotonic() + remaining_s
    parts = urllib.parse.urlsplit(url)
    kind = http.client.HTTPSConnection if parts.scheme == "https" else http.client.HTTPConnection
    connection = kind(parts.hostname or "", parts.port, timeout=min(read_timeout_s, remaining_s))
    path = parts.path + (f"?{parts.query}" if parts.query else "")
    try:
        connection.connect()
        watchdog = threading.Timer(max(0.0, ends_s - time.monotonic()), _abort, (connection,))
        watchdog.daemon = True
        watchdog.start()
        unregister = scope.on_cancel(lambda: _abort(connection)) if scope is not None else (lambda: None)
        try:
            connection.request(
                "POST", path, body=body, headers={"Content-Type": "application/json", **headers}
            )
            response = connection.getresponse()
            return response.status, response.reason, response.read()
        finally:
            watchdog.cancel()
            unregister()
    finally:
        connection.close()


def post_chat(
    url: str,
    payload: dict[str, Any],
    headers: dict[str, str],
    *,
    model: str,
    policy: RetryPolicy,
    deadline_s: float,
) -> ChatReply:
    """POST one chat-completions request, retrying transient failures, within a deadline.

    Args:
        url: the full endpoint URL (``.../v1/chat/completions``).
        payload: the JSON request body.
        headers: extra headers (``Authorization`` included when a key is configured).
        model: the model name, for error messages.
        policy: per-read timeout and retry budget.
        deadline_s: ``time.monotonic()`` by which the whole exchange, retries included, must be done.

    Returns:
        The first choice of the response.

    Raises:
        VLMUnavailableError: still down / slow / 5xx after ``policy.max_retries`` retries, or the deadline
            passed.
        VLMModelNotFoundError: HTTP 404 (not retried).
        VLMRequestError: other non-retryable HTTP errors or a malformed response body.
        VLMCancelledError: the current :class:`~visograsp_bt.core.cancel.CancelScope` was cancelled.

    """
    body = json.dumps(payload).encode("utf-8")
    scope = current_scope()
    last_problem = ""
    sent = 0
    while sent <= policy.max_retries:
        if sent and _pause(policy.backoff_s * 2 ** (sent - 1), deadline_s, scope):
            break
        remaining_s = deadline_s - time.monotonic()
        if remaining_s <= 0.0 or (scope is not None and scope.cancelled):
            break
        sent += 1
        outcome = _attempt(url, body, headers, model, policy, remaining_s, scope, sent)
        if isinstance(outcome, ChatReply):
            return outcome
        last_problem = outcome
    if scope is not None and scope.cancelled:
        raise VLMCancelledError(f"{url}: call cancelled", sent)
    if sent > policy.max_retries:
        raise VLMUnavailableError(f"{url}: {last_problem} after {sent} attempts", sent)
    raise VLMUnavailableError(
        f"{url}: no complete answer before the call's deadline"
        + (f" (last problem: {last_problem})" if last_problem else ""),
        sent,
    )


def _pause(seconds: float, deadline_s: float, scope: CancelScope | None) -> bool:
    """Back off before a retry (never past the deadline); True when cancelled meanwhile."""
    seconds = min(seconds, max(0.0, deadline_s - time.monotonic()))
    if scope is not None:
        return scope.wait(seconds)
    time.sleep(seconds)
    return False


def _attempt(
    url: str,
    body: bytes,
    headers: dict[str, str],
    model: str,
    policy: RetryPolicy,
    remaining_s: float,
    scope: CancelScope | None,
    attempts: int,
) -> ChatReply | str:
    """One HTTP attempt: the reply, or what went wrong when it is worth retrying."""
    deadline_s = time.monotonic() + remaining_s
    try:
        status, reason, raw = _exchange(
            url, body, headers, read_timeout_s=policy.timeout_s, remaining_s=remaining_s, scope=scope
        )
    except TimeoutError:
        problem = f"no answer within {policy.timeout_s:g} s"
    except (ConnectionRefusedError, socket.gaierror) as error:
        problem = f"cannot connect ({error})"
    except (OSError, http.client.HTTPException) as error:
        problem = f"connection failed ({error!r})"
    else:
        problem = ""
    if scope is not None and scope.cancelled:
        raise VLMCancelledError(f"{url}: call cancelled", attempts)
    if problem:
        return problem
    if time.monotonic() >= deadline_s:
        return "the answer was cut short at the deadline"
    if status == 200:
        return _parse_reply(raw, url, attempts)
    detail = _error_text(raw)
    if status not in RETRYABLE_HTTP_STATUS:
        final = _final_http_error(status, reason, url, model, detail)
        final.attempts = attempts
        raise final
    return f"HTTP {status} ({detail or reason})"
