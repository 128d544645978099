"""Schemas and validation of the three VLM answers (paper §IV-B), independent of any transport.

The VLM's text is parsed leniently (code fences and prose around the JSON are tolerated), validated
strictly against a pydantic schema, and its labels are matched against the candidates the question
offered. Every rejection is an :class:`AnswerInvalid` whose message is written so it can be sent back to
the model in a re-ask ("your answer ... ; answer again").
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from visograsp_bt.perception.interfaces import ObjectDescription

EXPERTS: tuple[str, ...] = ("spatial", "material", "geometric")
"""The Mixture-of-Reasoning-Experts of §IV-B3, in the order the prompt lists them."""

EXPERT_TIE_PRIORITY: tuple[str, ...] = ("spatial", "geometric", "material")
"""Tie rule: the tied label chosen by the first expert of this list that voted for a tied label."""

_FENCE_RE = re.compile(r"```(?:json|JSON)?\s*(.*?)```", re.DOTALL)
_ARTICLE_RE = re.compile(r"^(the|a|an)\s+")
_NON_WORD_RE = re.compile(r"[^a-z0-9 ]+")


class AnswerInvalid(ValueError):
    """A VLM answer that cannot be used; the message explains why, for a re-ask."""


class _Answer(BaseModel):
    model_config = ConfigDict(extra="ignore")


class DescribedObject(_Answer):
    """One (l_i, A_c, A_p, A_s) entry as the VLM writes it (Eq. 1)."""

    label: str = Field(min_length=1, description="object name, e.g. 'mug'")
    color: str | None = Field(default="unknown", description="dominant colour")
    pattern: str | None = Field(default="plain", description="texture or print, e.g. 'striped'")
    relation: str | None = Field(
        default="", description="spatial relation to a neighbour, e.g. 'left of the bowl'"
    )


class DescribeAnswer(_Answer):
    """Answer to "which objects are visible?" (target first if visible)."""

    objects: list[DescribedObject] = Field(min_length=1)


class ExpertOpinion(_Answer):
    """One reasoning expert's vote: a candidate label (or null when it sees no plausible occluder)."""

    label: str | None = Field(description="one candidate label exactly as given, or null")
    reason: str = Field(default="", description="one short sentence")


class OccluderExperts(_Answer):
    """Answer to "which object hides the target?": one opinion per MoRE expert (no final answer)."""

    spatial: ExpertOpinion
    material: ExpertOpinion
    geometric: ExpertOpinion


class RemovalAnswer(_Answer):
    """Answer to "in which order should these be removed?"."""

    order: list[str] = Field(min_length=1, description="candidate labels, first to remove first")
    reason: str = Field(default="", description="one short sentence")


def response_schema(model: type[BaseModel]) -> dict[str, Any]:
    """JSON schema of ``model`` with every ``$ref`` inlined (guided-decoding backends prefer flat schemas).

    Args:
        model: one of the answer models of this module.

    Returns:
        A JSON-schema dict without ``$defs``.

    """
    schema = model.model_json_schema()
    definitions = schema.pop("$defs", {})

    def inline(node: Any) -> Any:
        if isinstance(node, dict):
            if "$ref" in node:
                return inline(definitions[node["$ref"].rsplit("/", 1)[-1]])
            return {key: inline(value) for key, value in node.items()}
        if isinstance(node, list):
            return [inline(item) for item in node]
        return node

    return inline(schema)


def _usable(value: Any) -> bool:
    if isinstance(value, dict):
        return True
    if isinstance(value, list) and value:
        return all(isinstance(v, dict) for v in value) or all(isinstance(v, str) for v in value)
    return False


def extract_json(text: str) -> dict[str, Any] | list[Any]:
    """The first JSON object (or list of objects / of strings) in a VLM answer, tolerating fences and prose.

    Args:
        text: the assistant message content.

    Returns:
        The decoded JSON value.

    Raises:
        AnswerInvalid: when no complete JSON object can be decoded.

    """
    fenced = _FENCE_RE.findall(text)
    candidates = [*fenced, text] if fenced else [text]
    decoder = json.JSONDecoder()
    for candidate in candidates:
        for start in (i for i, char in enumerate(candidate) if char in "{["):
            try:
                value, _ = decoder.raw_decode(candidate, start)
            except json.JSONDecodeError:
                continue
            if _usable(value):
                return value
    raise AnswerInvalid("the answer contains no complete JSON object")


def parse_answer(text: str, model: type[BaseModel]) -> Any:
    """Extract and validate one answer; a bare JSON list fills the schema's only list field.

    Args:
        text: the assistant message content.
        model: the pydantic schema the answer must satisfy.

    Returns:
        An instance of ``model``.

    Raises:
        AnswerInvalid: on missing/invalid JSON or a schema violation (message lists the violations).

    """
    data = extract_json(text)
    if isinstance(data, list):
        list_fields = [
            name for name, info in model.model_fields.items() if get_origin(info.annotation) is list
        ]
        if len(list_fields) != 1:
            raise AnswerInvalid("the answer is a JSON list, but a JSON object is required")
        data = {list_fields[0]: data}
    try:
        return model.model_validate(data)
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(str(part) for part in item['loc']) or '<root>'}: {item['msg']}"
            for item in error.errors()
        )
        raise AnswerInvalid(f"the JSON does not match the schema: {problems}") from error


def _normalise(label: str) -> str:
    words = _NON_WORD_RE.sub(" ", label.strip().lower())
    return _ARTICLE_RE.sub("", " ".join(words.split()))


def match_label(answer: str, candidates: Sequence[str]) -> str | None:
    """The candidate label an answer names: exact, then normalised, then unique containment.

    Args:
        answer: a label written by the VLM.
        candidates: the labels the question offered.

    Returns:
        The matching candidate (as spelled in ``candidates``), or None when none or several match.

    """
    if answer in candidates:
        return answer
    wanted = _normalise(answer)
    if not wanted:
        return None
    normalised = {candidate: _normalise(candidate) for candidate in candidates}
    exact = [c for c, n in normalised.items() if n == wanted]
    if len(exact) == 1:
        return exact[0]
    contained = [c for c, n in normalised.items() if n and (n in wanted or wanted in n)]
    return contained[0] if len(contained) == 1 else None


def to_descriptions(answer: DescribeAnswer, target: str, *, max_objects: int) -> list[ObjectDescription]:
    """Descriptions of Eq. 1, deduplicated, the target moved first (the client enforces the order).

    Args:
        answer: a validated describe answer.
        target: the prompt-specified target O*.
        max_objects: keep at most this many entries.

    Returns:
        The description list L.

    """
    seen: set[tuple[str, str, str]] = set()
    descriptions: list[ObjectDescription] = []
    for item in answer.objects:
        description = ObjectDescription(
            label=item.label.strip(),
            color=(item.color or "").strip().lower() or "unknown",
            pattern=(item.pattern or "").strip().lower() or "plain",
            relation=(item.relation or "").strip(),
        )
        key = (_normalise(description.label), description.color, description.pattern)
        if key not in seen:
            seen.add(key)
            descriptions.append(description)
    first = next((i for i, d in enumerate(descriptions) if match_label(d.label, [target]) is not None), 0)
    ordered = [descriptions[first], *descriptions[:first], *descriptions[first + 1 :]]
    return ordered[:max_objects]


def check_expert_labels(answer: OccluderExperts, candidates: Sequence[str]) -> dict[str, str | None]:
    """Each expert's label mapped onto a candidate.

    Args:
        answer: a validated MoRE answer.
        candidates: the labels the question offered.

    Returns:
        Expert name -> matched candidate label, or None for an explicit null vote.

    Raises:
        AnswerInvalid: when an expert names a label that is not a candidate, or all experts vote null.

    """
    matched: dict[str, str | None] = {}
    unknown: list[str] = []
    for expert in EXPERTS:
        label = getattr(answer, expert).label
        if label is None or _normalise(label) in ("", "none", "null"):
            matched[expert] = None
            continue
        match = match_label(label, candidates)
        if match is None:
            unknown.append(f"{expert} expert named {label!r}")
        matched[expert] = match
    if unknown:
        raise AnswerInvalid(
            f"{', '.join(unknown)}, which is not one of the candidates {list(candidates)}; "
            "use a candidate label exactly as given"
        )
    if all(label is None for label in matched.values()):
        raise AnswerInvalid(f"every expert answered null; choose the most likely of {list(candidates)}")
    return matched


def aggregate_votes(expert_labels: dict[str, str | None]) -> tuple[str | None, dict[str, int]]:
    """MoRE vote aggregation done by the client (a model-written "final" is never trusted).

    Args:
        expert_labels: expert name -> voted candidate label or None.

    Returns:
        (winning label or None, label -> number of votes). Ties go to the label chosen by the first
        expert of :data:`EXPERT_TIE_PRIORITY` whose vote is among the tied labels.

    """
    votes: dict[str, int] = {}
    for label in expert_labels.values():
        if label is not None:
            votes[label] = votes.get(label, 0) + 1
    if not votes:
        return None, votes
    best = max(votes.values())
    tied = {label for label, count in votes.items() if count == best}
    for expert in EXPERT_TIE_PRIORITY:
        if expert_labels.get(expert) in tied:
            return expert_labels[expert], votes
    return sorted(tied)[0], votes


def check_removal_order(answer: RemovalAnswer, candidates: Sequence[str]) -> tuple[str, ...]:
    """The removal order mapped onto candidate labels, duplicates dropped.

    Args:
        answer: a validated removal-order answer.
        candidates: the labels the question offered.

    Returns:
        Candidate labels in removal order (non-empty).

    Raises:
        AnswerInvalid: when a label is not a candidate.

    """
    order: list[str] = []
    unknown = []
    for label in answer.order:
        match = match_label(label, candidates)
        if match is None:
            unknown.append(label)
        elif match not in order:
            order.append(match)
    if unknown:
        raise AnswerInvalid(
            f"the labels {unknown} are not among the candidates {list(candidates)}; use them exactly as given"
        )
    return tuple(order)
