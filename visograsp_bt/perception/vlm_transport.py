"""HTTP transport for an OpenAI-compatible ``/chat/completions`` endpoint (stdlib only).

Retries what can heal by itself (connection refused, timeouts, HTTP 408/429/5xx) with bounded
exponential backoff; fails at once, with a message naming the cause, on what cannot (HTTP 404 for an
unknown model, 401/403, other 4xx). The API key travels only in the ``Authorization`` header and is
never part of an error message.
"""

from __future__ import annotations

import http.client
import json
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from typing import Any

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


def _error_body(error: urllib.error.HTTPError) -> str:
    try:
        raw = error.read().decode("utf-8", errors="replace")
    except OSError:
        return ""
    try:
        message = json.loads(raw).get("error", {})
        text = message.get("message", raw) if isinstance(message, dict) else str(message)
    except (json.JSONDecodeError, AttributeError):
        text = raw
    return " ".join(str(text).split())[:MAX_ERROR_BODY_CHARS]


def _final_http_error(error: urllib.error.HTTPError, url: str, model: str, body: str) -> VLMError:
    if error.code == 404:
        return VLMModelNotFoundError(
            f"HTTP 404 from {url}: model {model!r} is not served there (server said: {body or 'nothing'}); "
            "check the configured model name and base_url"
        )
    if error.code in (401, 403):
        return VLMRequestError(
            f"HTTP {error.code} from {url}: authentication refused; check the API key environment variable"
        )
    hint = ""
    if "response_format" in body or "json_schema" in body:
        hint = "; if the server cannot do JSON-schema output, set structured_output to false"
    return VLMRequestError(f"HTTP {error.code} from {url}: {body or error.reason}{hint}")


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


def post_chat(
    url: str, payload: dict[str, Any], headers: dict[str, str], *, model: str, policy: RetryPolicy
) -> ChatReply:
    """POST one chat-completions request, retrying transient failures.

    Args:
        url: the full endpoint URL (``.../v1/chat/completions``).
        payload: the JSON request body.
        headers: extra headers (``Authorization`` included when a key is configured).
        model: the model name, for error messages.
        policy: timeout and retry budget.

    Returns:
        The first choice of the response.

    Raises:
        VLMUnavailableError: still down / slow / 5xx after ``policy.max_retries`` retries.
        VLMModelNotFoundError: HTTP 404 (not retried).
        VLMRequestError: other non-retryable HTTP errors or a malformed response body.

    """
    body = json.dumps(payload).encode("utf-8")
    last_problem = ""
    for attempt in range(policy.max_retries + 1):
        if attempt:
            time.sleep(policy.backoff_s * 2 ** (attempt - 1))
        request = urllib.request.Request(
            url, data=body, method="POST", headers={"Content-Type": "application/json", **headers}
        )
        try:
            with urllib.request.urlopen(request, timeout=policy.timeout_s) as response:
                raw = response.read()
        except urllib.error.HTTPError as error:
            detail = _error_body(error)
            if error.code not in RETRYABLE_HTTP_STATUS:
                final = _final_http_error(error, url, model, detail)
                final.attempts = attempt + 1
                raise final from None
            last_problem = f"HTTP {error.code} ({detail or error.reason})"
        except TimeoutError:
            last_problem = f"no answer within {policy.timeout_s:g} s"
        except urllib.error.URLError as error:
            if isinstance(error.reason, TimeoutError):
                last_problem = f"no answer within {policy.timeout_s:g} s"
            else:
                last_problem = f"cannot connect ({error.reason})"
        except (ConnectionError, http.client.HTTPException) as error:
            last_problem = f"connection failed ({error!r})"
        else:
            return _parse_reply(raw, url, attempt + 1)
    attempts = policy.max_retries + 1
    raise VLMUnavailableError(f"{url}: {last_problem} after {attempts} attempts", attempts)
