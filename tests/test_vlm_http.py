"""OpenAICompatibleVLM against a real HTTP server on 127.0.0.1 replaying recorded Qwen2.5-VL-style answers."""

from __future__ import annotations

import base64
import json
import logging
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.interfaces import KnownObject, ObjectDescription, OccluderAnswer, RemovalOrder
from visograsp_bt.perception.vlm_answers import (
    AnswerInvalid,
    DescribeAnswer,
    OccluderExperts,
    RemovalAnswer,
    aggregate_votes,
    extract_json,
    match_label,
    parse_answer,
    to_descriptions,
)
from visograsp_bt.perception.vlm_http import (
    HttpVLMConfig,
    OpenAICompatibleVLM,
    VLMAnswerError,
    VLMModelNotFoundError,
    VLMRequestError,
    VLMUnavailableError,
)
from visograsp_bt.perception.vlm_replay import ReplayServer, ScriptedReply

MODEL = "Qwen/Qwen2.5-VL-7B-Instruct"
KEY_ENV = "VISOGRASP_TEST_VLM_KEY"
SECRET = "sk-test-0123456789abcdef"
IMAGE = np.zeros((48, 64, 3), np.uint8)
IMAGE[10:30, 20:40] = (200, 30, 30)
OBJECTS = (
    KnownObject("white bowl", "white", (0.05, 0.0, 0.04), (0.16, 0.16, 0.07), 0.07, 900, is_container=True),
    KnownObject("cracker box", "red", (-0.05, 0.08, 0.1), (0.16, 0.06, 0.21), 0.21, 1500),
    KnownObject("mug", "blue", (0.1, -0.1, 0.05), (0.09, 0.09, 0.1), 0.1, 400, is_container=True),
)

# --- recorded answers in the style of Qwen2.5-VL-7B-Instruct served by vLLM -----------------------------
DESCRIBE_GOOD = json.dumps(
    {
        "objects": [
            {
                "label": "white bowl",
                "color": "White",
                "pattern": "plain",
                "relation": "in front of the cracker box",
            },
            {
                "label": "Pringles can",
                "color": "red",
                "pattern": "printed",
                "relation": "behind the white bowl",
            },
            {"label": "cracker box", "color": "red", "pattern": "printed", "relation": "left of the bowl"},
        ]
    }
)
OCCLUDER_FENCED = (
    "```json\n"
    + json.dumps(
        {
            "spatial": {"label": "white bowl", "reason": "The bowl sits where the can was last seen."},
            "material": {"label": "white bowl", "reason": "The opaque bowl is large enough to cover it."},
            "geometric": {"label": "cracker box", "reason": "The box is the tallest object near the target."},
            "final": "cracker box",
        },
        indent=2,
    )
    + "\n```"
)
REMOVAL_PROSE = (
    "To reach the Pringles can, the robot should first clear the objects in front of it.\n"
    '{"order": ["Cracker box", "the white bowl"], "reason": "The box blocks the approach, then the bowl."}\n'
    "This order minimises disturbance."
)
OCCLUDER_TRUNCATED = '{"spatial": {"label": "white bowl", "reason": "The bowl sits where the can was'
DESCRIBE_INVALID = "{'objects': [{'label': 'white bowl', 'color': 'white'}]}"
OCCLUDER_MISSING_EXPERT = json.dumps(
    {
        "spatial": {"label": "mug", "reason": "next to the last position"},
        "geometric": {"label": "mug", "reason": "tall enough"},
    }
)
OCCLUDER_UNKNOWN = json.dumps(
    {
        "spatial": {"label": "cereal box", "reason": "it is in front"},
        "material": {"label": "white bowl", "reason": "opaque"},
        "geometric": {"label": "white bowl", "reason": "large"},
    }
)
OCCLUDER_TIE = json.dumps(
    {
        "spatial": {"label": "mug", "reason": "adjacent to the last position"},
        "material": {"label": "white bowl", "reason": "opaque container"},
        "geometric": {"label": "cracker box", "reason": "the tallest"},
    }
)
REMOVAL_EMPTY = json.dumps({"order": [], "reason": "nothing needs to be removed"})


@pytest.fixture
def server() -> Iterator[ReplayServer]:
    with ReplayServer() as replay:
        yield replay


class HeuristicStub:
    """Stands in for the heuristic reasoner as the fallback."""

    def describe(self, image: np.ndarray, target: str) -> list[ObjectDescription]:
        return [ObjectDescription("stub object")]

    def find_occluder(self, image: np.ndarray, target: str, objects: Any) -> OccluderAnswer:
        return OccluderAnswer("mug", votes={"mug": 1}, source="heuristic")

    def removal_order(self, image: np.ndarray, target: str, objects: Any) -> RemovalOrder:
        return RemovalOrder(("mug",), source="heuristic")


def make_vlm(port: int, fallback: Any = None, **overrides: Any) -> OpenAICompatibleVLM:
    settings: dict[str, Any] = dict(
        base_url=f"http://127.0.0.1:{port}/v1",
        model=MODEL,
        api_key_env=KEY_ENV,
        timeout_s=2.0,
        max_retries=2,
        backoff_s=0.01,
        max_reasks=2,
    )
    settings.update(overrides)
    return OpenAICompatibleVLM(HttpVLMConfig(**settings), fallback=fallback)


def last_user_text(request: dict[str, Any]) -> str:
    content = request["body"]["messages"][-1]["content"]
    return content if isinstance(content, str) else content[0]["text"]


def test_describe_request_format_and_target_first(
    server: ReplayServer, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv(KEY_ENV, SECRET)
    caplog.set_level(logging.DEBUG)
    server.script = [ScriptedReply(content=DESCRIBE_GOOD)]
    vlm = make_vlm(server.port)
    descriptions = vlm.describe(IMAGE, "Pringles can")
    assert [d.label for d in descriptions] == ["Pringles can", "white bowl", "cracker box"]
    assert descriptions[1].color == "white"
    (request,) = server.requests
    assert request["path"] == "/v1/chat/completions"
    assert request["headers"]["Authorization"] == f"Bearer {SECRET}"
    body = request["body"]
    assert body["model"] == MODEL and body["temperature"] == 0.0
    assert body["response_format"]["type"] == "json_schema"
    assert "objects" in body["response_format"]["json_schema"]["schema"]["properties"]
    image_part = body["messages"][-1]["content"][1]
    assert image_part["type"] == "image_url"
    prefix = "data:image/png;base64,"
    assert image_part["image_url"]["url"].startswith(prefix)
    png = np.frombuffer(base64.b64decode(image_part["image_url"]["url"][len(prefix) :]), np.uint8)
    decoded = cv2.imdecode(png, cv2.IMREAD_COLOR)[:, :, ::-1]
    np.testing.assert_array_equal(decoded, IMAGE)
    assert vlm.calls[-1].outcome == "ok" and vlm.calls[-1].source == f"http:{MODEL}"
    visible = repr(vlm) + repr(vlm.calls) + repr(vlm.config) + caplog.text
    assert SECRET not in visible


def test_no_authorization_header_without_key(server: ReplayServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(KEY_ENV, raising=False)
    server.script = [ScriptedReply(content=DESCRIBE_GOOD)]
    make_vlm(server.port).describe(IMAGE, "mug")
    assert "Authorization" not in server.requests[0]["headers"]


def test_structured_output_can_be_switched_off(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=DESCRIBE_GOOD)]
    make_vlm(server.port, structured_output=False).describe(IMAGE, "mug")
    assert "response_format" not in server.requests[0]["body"]


def test_image_is_downscaled_to_max_side(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=DESCRIBE_GOOD)]
    make_vlm(server.port, max_image_side_px=32).describe(IMAGE, "mug")
    url = server.requests[0]["body"]["messages"][-1]["content"][1]["image_url"]["url"]
    decoded = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape[:2] == (24, 32)


def test_fenced_occluder_votes_are_counted_by_the_client(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=OCCLUDER_FENCED)]
    answer = make_vlm(server.port).find_occluder(IMAGE, "Pringles can", OBJECTS)
    # Expect: 2 votes bowl, 1 box; the model's own "final" (cracker box) is ignored
    assert answer.occluder_label == "white bowl"
    assert answer.votes == {"white bowl": 2, "cracker box": 1}
    assert set(answer.rationale) == {"spatial", "material", "geometric"}
    messages = server.requests[0]["body"]["messages"]
    assert messages[0]["role"] == "system" and "geometric" in messages[0]["content"]
    assert sum(m["role"] == "assistant" for m in messages) == 2  # bundled VICL text examples


def test_known_target_is_not_a_candidate(server: ReplayServer) -> None:
    hidden_target = KnownObject("Pringles can", "red", (0.06, 0.0, 0.06), (0.07, 0.07, 0.12), 0.12, 0)
    pick_target = json.dumps(
        {e: {"label": "Pringles can", "reason": "it is there"} for e in ("spatial", "material")}
        | {"geometric": {"label": "white bowl", "reason": "large"}}
    )
    server.script = [ScriptedReply(content=pick_target), ScriptedReply(content=OCCLUDER_FENCED)]
    answer = make_vlm(server.port).find_occluder(IMAGE, "Pringles can", (*OBJECTS, hidden_target))
    assert answer.occluder_label == "white bowl"
    question = last_user_text(server.requests[0])
    assert "seen earlier" in question and question.count("Pringles can") == 2  # target line + its last box
    assert "'Pringles can'" in last_user_text(server.requests[1])  # rejected: not a candidate


def test_tie_goes_to_the_spatial_expert(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=OCCLUDER_TIE)]
    answer = make_vlm(server.port).find_occluder(IMAGE, "Pringles can", OBJECTS)
    assert answer.occluder_label == "mug"
    assert answer.votes == {"mug": 1, "white bowl": 1, "cracker box": 1}


def test_removal_order_inside_prose(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=REMOVAL_PROSE)]
    order = make_vlm(server.port).removal_order(IMAGE, "Pringles can", OBJECTS)
    assert order.labels == ("cracker box", "white bowl")
    assert order.source == f"http:{MODEL}"


def test_truncated_answer_is_reasked(server: ReplayServer) -> None:
    server.script = [
        ScriptedReply(content=OCCLUDER_TRUNCATED, finish_reason="length"),
        ScriptedReply(content=OCCLUDER_FENCED),
    ]
    vlm = make_vlm(server.port)
    assert vlm.find_occluder(IMAGE, "Pringles can", OBJECTS).occluder_label == "white bowl"
    assert len(server.requests) == 2
    assert "cut off" in last_user_text(server.requests[1])
    assert server.requests[1]["body"]["messages"][-2] == {"role": "assistant", "content": OCCLUDER_TRUNCATED}
    assert vlm.calls[-1].reasks == 1


def test_invalid_json_then_good_reask(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=DESCRIBE_INVALID), ScriptedReply(content=DESCRIBE_GOOD)]
    descriptions = make_vlm(server.port).describe(IMAGE, "white bowl")
    assert descriptions[0].label == "white bowl"
    assert "no complete JSON object" in last_user_text(server.requests[1])


def test_schema_violation_is_reasked_with_the_error(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=OCCLUDER_MISSING_EXPERT), ScriptedReply(content=OCCLUDER_FENCED)]
    make_vlm(server.port).find_occluder(IMAGE, "Pringles can", OBJECTS)
    feedback = last_user_text(server.requests[1])
    assert "material" in feedback and "schema" in feedback


def test_unknown_label_is_reasked_then_falls_back(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=OCCLUDER_UNKNOWN)] * 3
    vlm = make_vlm(server.port, fallback=HeuristicStub())
    answer = vlm.find_occluder(IMAGE, "Pringles can", OBJECTS)
    # Expect: 1 ask + 2 re-asks, all naming "cereal box"; then the heuristic answers
    assert len(server.requests) == 3
    assert "'cereal box'" in last_user_text(server.requests[1])
    assert answer.occluder_label == "mug"
    assert answer.source.startswith("fallback: ") and "cereal box" in answer.source
    assert vlm.calls[-1].outcome == "fallback" and vlm.calls[-1].reasks == 2


def test_empty_removal_order_is_reasked(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=REMOVAL_EMPTY), ScriptedReply(content=REMOVAL_PROSE)]
    order = make_vlm(server.port).removal_order(IMAGE, "Pringles can", OBJECTS)
    assert order.labels == ("cracker box", "white bowl")
    assert "order" in last_user_text(server.requests[1])


def test_wrong_model_name_is_not_retried(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=404)]
    with pytest.raises(VLMModelNotFoundError, match="qwen-typo"):
        make_vlm(server.port, model="qwen-typo").describe(IMAGE, "mug")
    assert len(server.requests) == 1


def test_wrong_model_name_with_fallback(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=404)]
    vlm = make_vlm(server.port, fallback=HeuristicStub(), model="qwen-typo")
    order = vlm.removal_order(IMAGE, "Pringles can", OBJECTS)
    assert order.labels == ("mug",) and "qwen-typo" in order.source and "404" in order.source


def test_unsupported_structured_output_is_explained(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=400)]
    with pytest.raises(VLMRequestError, match="set structured_output to false"):
        make_vlm(server.port).describe(IMAGE, "mug")
    assert len(server.requests) == 1


def test_server_error_then_success(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=500), ScriptedReply(content=REMOVAL_PROSE)]
    vlm = make_vlm(server.port)
    assert vlm.removal_order(IMAGE, "Pringles can", OBJECTS).labels == ("cracker box", "white bowl")
    assert len(server.requests) == 2 and vlm.calls[-1].http_attempts == 2


def test_persistent_server_error_raises_unavailable(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=503)] * 3
    with pytest.raises(VLMUnavailableError, match="HTTP 503.*3 attempts"):
        make_vlm(server.port).describe(IMAGE, "mug")
    assert len(server.requests) == 3


def test_slow_answer_times_out(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content=DESCRIBE_GOOD, delay_s=0.6)] * 2
    vlm = make_vlm(server.port, timeout_s=0.2, max_retries=1)
    with pytest.raises(VLMUnavailableError, match="no answer within 0.2 s"):
        vlm.describe(IMAGE, "mug")
    assert vlm.calls[-1].outcome == "error" and vlm.calls[-1].http_attempts == 2


def test_server_down_uses_the_fallback() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed_port = probe.getsockname()[1]
    vlm = make_vlm(closed_port, fallback=HeuristicStub(), max_retries=1)
    answer = vlm.find_occluder(IMAGE, "Pringles can", OBJECTS)
    assert answer.occluder_label == "mug" and answer.source.startswith("fallback: ")
    assert "cannot connect" in answer.source
    assert vlm.describe(IMAGE, "mug") == [ObjectDescription("stub object")]


def test_unavailable_server_is_not_asked_again_during_the_cooldown(server: ReplayServer) -> None:
    server.script = [ScriptedReply(status=503)] * 3 + [ScriptedReply(content=REMOVAL_PROSE)]
    vlm = make_vlm(server.port, fallback=HeuristicStub(), max_retries=1, unavailable_cooldown_s=60.0)
    assert "HTTP 503" in vlm.removal_order(IMAGE, "Pringles can", OBJECTS).source
    second = vlm.removal_order(IMAGE, "Pringles can", OBJECTS)
    # Expect: the second question went straight to the fallback, without a request
    assert len(server.requests) == 2
    assert second.source.startswith("fallback: not asked") and vlm.calls[-1].http_attempts == 0
    no_cooldown = make_vlm(server.port, max_retries=1, unavailable_cooldown_s=0.0)
    assert no_cooldown.removal_order(IMAGE, "Pringles can", OBJECTS).labels == ("cracker box", "white bowl")
    assert len(server.requests) == 4


def test_answer_error_without_fallback(server: ReplayServer) -> None:
    server.script = [ScriptedReply(content="I cannot see the table clearly.")] * 2
    with pytest.raises(VLMAnswerError, match="2 tries"):
        make_vlm(server.port, max_reasks=1).describe(IMAGE, "mug")


def test_few_shot_image_examples_are_sent(server: ReplayServer, tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "ex1.png"), np.full((16, 16, 3), 90, np.uint8))
    (tmp_path / "ex1.json").write_text(
        json.dumps(
            {
                "image": "ex1.png",
                "target": "tennis ball",
                "objects": [{"label": "bowl"}],
                "answer": {
                    e: {"label": "bowl", "reason": "covers it"} for e in ("spatial", "material", "geometric")
                },
            }
        )
    )
    server.script = [ScriptedReply(content=OCCLUDER_FENCED)]
    make_vlm(server.port, few_shot_dir=str(tmp_path)).find_occluder(IMAGE, "Pringles can", OBJECTS)
    messages = server.requests[0]["body"]["messages"]
    images = [
        part
        for m in messages
        if isinstance(m["content"], list)
        for part in m["content"]
        if part["type"] == "image_url"
    ]
    assert len(images) == 2


def test_bad_few_shot_dir_names_the_problem(tmp_path: Path) -> None:
    with pytest.raises(UserInputError, match="no such directory"):
        make_vlm(1, few_shot_dir=str(tmp_path / "missing"))
    (tmp_path / "ex.json").write_text(
        json.dumps({"image": "nope.png", "target": "x", "objects": [], "answer": {}})
    )
    with pytest.raises(UserInputError, match=r"ex\.json: field 'image'"):
        make_vlm(1, few_shot_dir=str(tmp_path))


def test_config_rejects_bad_values() -> None:
    with pytest.raises(UserInputError, match="base_url"):
        HttpVLMConfig(base_url="127.0.0.1:8000/v1")
    with pytest.raises(UserInputError, match="timeout_s"):
        HttpVLMConfig(timeout_s=0)


def test_json_extraction_and_label_matching() -> None:
    assert extract_json('noise {"a": 1} {"b": 2}') == {"a": 1}
    assert extract_json('```json\n{"a": {"b": [1, 2]}}\n```') == {"a": {"b": [1, 2]}}
    with pytest.raises(AnswerInvalid):
        extract_json('{"a": [1, 2')
    assert extract_json('I count [3] objects: {"a": 1}') == {"a": 1}
    bare_list = '```json\n[{"label": "mug", "color": "blue", "pattern": null}]\n```'
    descriptions = to_descriptions(parse_answer(bare_list, DescribeAnswer), "mug", max_objects=5)
    assert descriptions == [ObjectDescription("mug", "blue", "plain", "")]
    assert parse_answer('["cracker box", "mug"]', RemovalAnswer).order == ["cracker box", "mug"]
    with pytest.raises(AnswerInvalid, match="JSON list"):
        parse_answer('["mug"]', OccluderExperts)
    candidates = ["white bowl", "red can", "blue can"]
    assert match_label("The White Bowl.", candidates) == "white bowl"
    assert match_label("bowl", candidates) == "white bowl"
    assert match_label("can", candidates) is None  # ambiguous
    assert match_label("cereal box", candidates) is None
    assert (
        aggregate_votes({"spatial": None, "material": "red can", "geometric": "white bowl"})[0]
        == "white bowl"
    )
