"""VLM backend for any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama serving Qwen2.5-VL).

Implements :class:`~visograsp_bt.perception.interfaces.VisionLanguageModel` (paper §IV-B): the image goes
as a base64 PNG data URL, the answer is constrained by a JSON schema (``response_format``) and validated
again here. Invalid answers are re-asked with the validation error in the conversation (bounded); when
the server stays unusable the client answers from ``fallback`` (source ``"fallback: <why>"``, and a
warning in the log) or raises a :class:`VLMError` subclass. It never lets a raw transport exception escape.
Each question has a deadline for the whole call (``call_deadline_s``: every HTTP attempt, retry, backoff
and re-ask); a cancelled call (:mod:`visograsp_bt.core.cancel`) raises :class:`VLMCancelledError`.
"""

from __future__ import annotations

import logging
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.interfaces import (
    KnownObject,
    ObjectDescription,
    OccluderAnswer,
    RemovalOrder,
    VisionLanguageModel,
)
from visograsp_bt.perception.vlm_answers import (
    AnswerInvalid,
    DescribeAnswer,
    OccluderExperts,
    RemovalAnswer,
    aggregate_votes,
    check_expert_labels,
    check_removal_order,
    parse_answer,
    response_schema,
    to_descriptions,
)
from visograsp_bt.perception.vlm_prompts import (
    DESCRIBE_SYSTEM,
    REASON_SYSTEM,
    REMOVAL_SYSTEM,
    describe_question,
    image_data_url,
    image_example_messages,
    load_image_examples,
    objects_json,
    occluder_question,
    removal_question,
    split_known_target,
    target_text,
    text_example_messages,
    user_message,
)
from visograsp_bt.perception.vlm_transport import (
    RetryPolicy,
    VLMAnswerError,
    VLMCancelledError,
    VLMError,
    VLMModelNotFoundError,
    VLMRequestError,
    VLMUnavailableError,
    post_chat,
)

__all__ = [
    "HttpVLMConfig",
    "OpenAICompatibleVLM",
    "VLMAnswerError",
    "VLMCall",
    "VLMCancelledError",
    "VLMError",
    "VLMModelNotFoundError",
    "VLMRequestError",
    "VLMUnavailableError",
]

LOG = logging.getLogger(__name__)
T = TypeVar("T")


@dataclass(frozen=True)
class HttpVLMConfig:
    """Where and how to reach the VLM server.

    Attributes:
        base_url: the OpenAI-compatible API root (vLLM/SGLang ``http://HOST:8000/v1``, Ollama
            ``http://HOST:11434/v1``); the client posts to ``{base_url}/chat/completions``.
        model: the served model name (vLLM ``--served-model-name``, Ollama tag such as ``qwen2.5vl:7b``).
        api_key_env: name of the environment variable holding the API key (read once at construction,
            sent as ``Authorization: Bearer``, never logged). Unset or empty: no header.
        timeout_s: socket timeout of one HTTP attempt (connect, and each read).
        call_deadline_s: deadline of one whole question (all HTTP attempts, retries, backoff and
            re-asks); past it the question fails (or goes to the fallback), however the server trickles.
        max_retries: retries of one request on connection errors, timeouts, HTTP 408/429/5xx.
        backoff_s: wait before the first retry, doubled before each further one.
        max_reasks: extra turns that send a rejected answer's validation error back to the model.
        temperature: sampling temperature (0 = greedy, reproducible).
        max_tokens: answer length limit; a cut-off answer (``finish_reason == "length"``) is re-asked.
        max_image_side_px: the image is downscaled so its longer side is at most this.
        few_shot_dir: optional folder of VICL image examples (``*.json`` + image, see
            :func:`~visograsp_bt.perception.vlm_prompts.load_image_examples`).
        structured_output: send ``response_format`` with the JSON schema (disable for servers without it).
        max_objects: at most this many descriptions are kept from a describe answer.
        call_log_size: number of recent calls kept in :attr:`OpenAICompatibleVLM.calls`.
        unavailable_cooldown_s: after the server was found unavailable (down, too slow, 5xx after all
            retries), questions go straight to the fallback for this long instead of waiting again.
        target_match: label similarity from which an object of O' is taken to be the (hidden) target: it is
            then described as the target's last known place and is not a candidate.

    """

    base_url: str = "http://127.0.0.1:8000/v1"
    model: str = "Qwen/Qwen2.5-VL-7B-Instruct"
    api_key_env: str = "VISOGRASP_VLM_API_KEY"
    timeout_s: float = 60.0
    call_deadline_s: float = 120.0
    max_retries: int = 2
    backoff_s: float = 1.0
    max_reasks: int = 2
    temperature: float = 0.0
    max_tokens: int = 1024
    max_image_side_px: int = 1024
    few_shot_dir: str | None = None
    structured_output: bool = True
    max_objects: int = 20
    call_log_size: int = 200
    unavailable_cooldown_s: float = 30.0
    target_match: float = 0.75

    def __post_init__(self) -> None:
        _check_field_types(self)
        if not self.base_url.startswith(("http://", "https://")):
            raise UserInputError(
                f"HttpVLMConfig.base_url {self.base_url!r}: must start with http:// or https://"
            )
        if not self.model.strip():
            raise UserInputError("HttpVLMConfig.model: must name the served model")
        positive = {
            "timeout_s": self.timeout_s,
            "call_deadline_s": self.call_deadline_s,
            "max_tokens": self.max_tokens,
            "max_image_side_px": self.max_image_side_px,
            "max_objects": self.max_objects,
            "call_log_size": self.call_log_size,
        }
        if not 0.0 <= self.target_match <= 1.0:
            raise UserInputError(f"HttpVLMConfig.target_match = {self.target_match!r}: must be in [0, 1]")
        non_negative = {
            "max_retries": self.max_retries,
            "backoff_s": self.backoff_s,
            "max_reasks": self.max_reasks,
            "temperature": self.temperature,
            "unavailable_cooldown_s": self.unavailable_cooldown_s,
        }
        for name, value in positive.items():
            if not 0 < value < float("inf"):
                raise UserInputError(f"HttpVLMConfig.{name} = {value!r}: must be a finite number > 0")
        for name, value in non_negative.items():
            if not 0 <= value < float("inf"):
                raise UserInputError(f"HttpVLMConfig.{name} = {value!r}: must be a finite number >= 0")


_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "str": (str,),
    "float": (int, float),
    "int": (int,),
    "bool": (bool,),
    "str | None": (str, type(None)),
}


def _check_field_types(config: HttpVLMConfig) -> None:
    """Refuse a value of the wrong type (e.g. ``timeout_s: abc`` in a perception file) by name."""
    for f in fields(config):
        value = getattr(config, f.name)
        allowed = _FIELD_TYPES[str(f.type)]
        if isinstance(value, bool) and bool not in allowed or not isinstance(value, allowed):
            raise UserInputError(
                f"HttpVLMConfig.{f.name} = {value!r}: must be {f.type}, not {type(value).__name__}"
            )


@dataclass(frozen=True)
class VLMCall:
    """One question to the VLM, for the recorder (never holds the API key or the image).

    Attributes:
        question: "describe", "find_occluder" or "removal_order".
        started_unix_s: wall-clock start time.
        latency_s: total time including retries, re-asks and the fallback.
        outcome: "ok", "fallback", "error" or "cancelled".
        source: "http:<model>", "fallback: <why>", or "none" (raised).
        http_attempts: HTTP requests sent (retries included).
        reasks: answers rejected and re-asked.
        detail: the last rejection or error message ("" when none).

    """

    question: str
    started_unix_s: float
    latency_s: float
    outcome: str
    source: str
    http_attempts: int
    reasks: int
    detail: str


@dataclass
class _Tally:
    http_attempts: int = 0
    reasks: int = 0
    detail: str = ""


class OpenAICompatibleVLM:
    """VisionLanguageModel over HTTP, with re-asks, retries and an optional fallback reasoner."""

    def __init__(self, config: HttpVLMConfig, fallback: VisionLanguageModel | None = None) -> None:
        """Read the API key and the VICL image examples; nothing is sent yet.

        Args:
            config: server, model and fault-handling settings.
            fallback: answers when the server cannot (e.g. the heuristic occlusion reasoner); None raises.

        Raises:
            UserInputError: a bad ``few_shot_dir`` (names the file and field).

        """
        self.config = config
        self._fallback = fallback
        self._url = config.base_url.rstrip("/") + "/chat/completions"
        self._api_key = os.environ.get(config.api_key_env, "").strip()
        examples = load_image_examples(config.few_shot_dir) if config.few_shot_dir else ()
        self._example_messages = [
            *text_example_messages(),
            *image_example_messages(examples, max_side_px=config.max_image_side_px),
        ]
        self._policy = RetryPolicy(config.timeout_s, config.max_retries, config.backoff_s)
        self._calls: deque[VLMCall] = deque(maxlen=config.call_log_size)
        self._unavailable_until_s = -float("inf")
        self._unavailable_why = ""

    def __repr__(self) -> str:
        key = "set" if self._api_key else "unset"
        return f"OpenAICompatibleVLM(url={self._url!r}, model={self.config.model!r}, api_key={key})"

    @property
    def _fallback_name(self) -> str:
        return type(self._fallback).__name__

    @property
    def calls(self) -> tuple[VLMCall, ...]:
        """The most recent calls, oldest first."""
        return tuple(self._calls)

    @property
    def source(self) -> str:
        """The ``source`` string of answers this server gave."""
        return f"http:{self.config.model}"

    def describe(self, image: NDArray[np.uint8], target: str) -> list[ObjectDescription]:
        """The visible objects as (label, colour, pattern, relation), target first if visible (Eq. 1)."""
        messages = [
            {"role": "system", "content": DESCRIBE_SYSTEM},
            user_message(describe_question(target), self._data_url(image)),
        ]
        return self._ask(
            "describe",
            messages,
            DescribeAnswer,
            lambda answer: to_descriptions(answer, target, max_objects=self.config.max_objects),
            lambda fallback, _why: fallback.describe(image, target),
        )

    def find_occluder(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> OccluderAnswer:
        """Most likely occluder by VICL + MoRE: three expert votes, aggregated here (§IV-B3)."""
        known, others = split_known_target(target, objects, target_match=self.config.target_match)
        candidates = [o.label for o in others]
        if not candidates:
            return OccluderAnswer(None, rationale={"client": "no candidate objects"}, source=self.source)
        question = occluder_question(target_text(target, known), objects_json(others))
        messages = [
            {"role": "system", "content": REASON_SYSTEM},
            *self._example_messages,
            user_message(question, self._data_url(image)),
        ]

        def convert(answer: OccluderExperts) -> OccluderAnswer:
            expert_labels = check_expert_labels(answer, candidates)
            label, votes = aggregate_votes(expert_labels)
            rationale = {name: getattr(answer, name).reason for name in expert_labels}
            return OccluderAnswer(label, votes=votes, rationale=rationale, source=self.source)

        return self._ask(
            "find_occluder",
            messages,
            OccluderExperts,
            convert,
            lambda fallback, why: replace(
                fallback.find_occluder(image, target, objects), source=f"fallback: {why}"
            ),
        )

    def removal_order(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> RemovalOrder:
        """Order in which to remove candidates to reach the target."""
        known, others = split_known_target(target, objects, target_match=self.config.target_match)
        candidates = [o.label for o in others]
        if not candidates:
            return RemovalOrder((), rationale="no candidate objects", source=self.source)
        question = removal_question(target_text(target, known), objects_json(others))
        messages = [
            {"role": "system", "content": REMOVAL_SYSTEM},
            user_message(question, self._data_url(image)),
        ]
        return self._ask(
            "removal_order",
            messages,
            RemovalAnswer,
            lambda answer: RemovalOrder(
                check_removal_order(answer, candidates), rationale=answer.reason, source=self.source
            ),
            lambda fallback, why: replace(
                fallback.removal_order(image, target, objects), source=f"fallback: {why}"
            ),
        )

    def _data_url(self, image: NDArray[np.uint8]) -> str:
        return image_data_url(image, max_side_px=self.config.max_image_side_px)

    def _ask(
        self,
        question: str,
        messages: list[dict[str, Any]],
        schema: type[BaseModel],
        convert: Callable[[Any], T],
        on_fallback: Callable[[VisionLanguageModel, str], T],
    ) -> T:
        started_unix_s, start = time.time(), time.perf_counter()
        tally = _Tally()
        try:
            self._check_cooldown()
            deadline_s = time.monotonic() + self.config.call_deadline_s
            result = self._converse(messages, schema, convert, tally, deadline_s)
        except VLMCancelledError as error:
            tally.http_attempts += error.attempts
            tally.detail = str(error)
            self._record(question, started_unix_s, start, "cancelled", "none", tally)
            raise
        except VLMError as error:
            if isinstance(error, VLMUnavailableError) and error.attempts:
                self._unavailable_until_s = time.monotonic() + self.config.unavailable_cooldown_s
                self._unavailable_why = str(error)
            tally.http_attempts += error.attempts
            tally.detail = str(error)
            if self._fallback is None:
                self._record(question, started_unix_s, start, "error", "none", tally)
                raise
            LOG.warning(
                "VLM %s failed, answered by the fallback %s: %s", question, self._fallback_name, error
            )
            result = on_fallback(self._fallback, str(error))
            self._record(question, started_unix_s, start, "fallback", f"fallback: {error}", tally)
            return result
        self._record(question, started_unix_s, start, "ok", self.source, tally)
        return result

    def _check_cooldown(self) -> None:
        remaining_s = self._unavailable_until_s - time.monotonic()
        if remaining_s > 0.0:
            raise VLMUnavailableError(
                f"not asked: the server was unavailable {self.config.unavailable_cooldown_s:g} s ago "
                f"(retrying in {remaining_s:.0f} s): {self._unavailable_why}"
            )

    def _converse(
        self,
        messages: list[dict[str, Any]],
        schema: type[BaseModel],
        convert: Callable[[Any], T],
        tally: _Tally,
        deadline_s: float,
    ) -> T:
        headers = {"Authorization": f"Bearer {self._api_key}"} if self._api_key else {}
        payload: dict[str, Any] = {
            "model": self.config.model,
            "temperature": self.config.temperature,
            "max_tokens": self.config.max_tokens,
        }
        if self.config.structured_output:
            payload["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": schema.__name__, "schema": response_schema(schema)},
            }
        for turn in range(self.config.max_reasks + 1):
            reply = post_chat(
                self._url,
                {**payload, "messages": messages},
                headers,
                model=self.config.model,
                policy=self._policy,
                deadline_s=deadline_s,
            )
            tally.http_attempts += reply.attempts
            try:
                return convert(parse_answer(reply.content, schema))
            except AnswerInvalid as problem:
                reason = str(problem)
                if reply.finish_reason == "length":
                    reason = f"the answer was cut off at {self.config.max_tokens} tokens ({reason}); be brief"
                tally.detail = reason
                if turn == self.config.max_reasks:
                    break
                tally.reasks += 1
                LOG.info("re-asking the VLM: %s", reason)
                messages = [
                    *messages,
                    {"role": "assistant", "content": reply.content},
                    {
                        "role": "user",
                        "content": f"Your answer was rejected: {reason}. "
                        "Answer again with one JSON object that matches the schema, nothing else.",
                    },
                ]
        raise VLMAnswerError(
            f"no valid answer from model {self.config.model!r} after {self.config.max_reasks + 1} tries: "
            f"{tally.detail}"
        )

    def _record(
        self, question: str, started_unix_s: float, start: float, outcome: str, source: str, tally: _Tally
    ) -> None:
        self._calls.append(
            VLMCall(
                question=question,
                started_unix_s=started_unix_s,
                latency_s=time.perf_counter() - start,
                outcome=outcome,
                source=source,
                http_attempts=tally.http_attempts,
                reasks=tally.reasks,
                detail=tally.detail,
            )
        )
