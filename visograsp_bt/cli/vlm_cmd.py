"""``visograsp vlm-check``: ask an OpenAI-compatible VLM server once, or measure the client's own overhead.

* ``visograsp vlm-check --base-url http://127.0.0.1:8000/v1 --model Qwen/Qwen2.5-VL-7B-Instruct
  [--image frame.png] [--target "red can"]`` sends one describe question and prints the answer and the
  call log (exit code 1 when the server cannot answer).
* ``visograsp vlm-check --replay N`` starts a local replay server that answers instantly and times N
  calls of each question: what the client itself costs (image encoding, HTTP on loopback, parsing and
  validation), to subtract from a real server's latency.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.interfaces import KnownObject
from visograsp_bt.perception.vlm_http import HttpVLMConfig, OpenAICompatibleVLM, VLMError
from visograsp_bt.perception.vlm_prompts import image_data_url
from visograsp_bt.perception.vlm_replay import ReplayServer, ScriptedReply

SYNTHETIC_IMAGE_HW = (480, 640)
"""Size of the test image when no ``--image`` is given (the simulated camera's resolution)."""

EXIT_SERVER_FAILED = 1
PERCENTILE_95 = 0.95

REPLAY_ANSWERS: dict[str, str] = {
    "describe": json.dumps(
        {
            "objects": [
                {"label": "red can", "color": "red", "pattern": "printed", "relation": "behind the bowl"},
                {"label": "bowl", "color": "white", "pattern": "plain", "relation": "in front of the can"},
                {
                    "label": "cracker box",
                    "color": "red",
                    "pattern": "printed",
                    "relation": "left of the bowl",
                },
            ]
        }
    ),
    "find_occluder": json.dumps(
        {
            e: {"label": "bowl", "reason": "The opaque bowl can cover the can."}
            for e in ("spatial", "material")
        }
        | {"geometric": {"label": "cracker box", "reason": "The box is the tallest object."}}
    ),
    "removal_order": json.dumps({"order": ["cracker box", "bowl"], "reason": "The box blocks the bowl."}),
}
"""Instant answers of the replay server, one per question."""

REPLAY_OBJECTS = (
    KnownObject("bowl", "white", (0.05, 0.0, 0.04), (0.16, 0.16, 0.07), 0.07, 900, is_container=True),
    KnownObject("cracker box", "red", (-0.05, 0.08, 0.1), (0.16, 0.06, 0.21), 0.21, 1500),
)


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``vlm-check``."""
    parser = subparsers.add_parser(
        "vlm-check", help="query an OpenAI-compatible VLM server, or time the client"
    )
    defaults = HttpVLMConfig()
    parser.add_argument("--base-url", default=defaults.base_url, help="API root (default %(default)s)")
    parser.add_argument("--model", default=defaults.model, help="served model name (default %(default)s)")
    parser.add_argument(
        "--api-key-env",
        default=defaults.api_key_env,
        help="env variable holding the key (default %(default)s)",
    )
    parser.add_argument("--timeout-s", type=float, default=defaults.timeout_s, help="per-attempt timeout")
    parser.add_argument(
        "--max-retries", type=int, default=defaults.max_retries, help="retries on connection errors and 5xx"
    )
    parser.add_argument(
        "--image", type=Path, help="RGB image to describe (default: a synthetic 640x480 image)"
    )
    parser.add_argument("--target", default="red can", help="target prompt (default %(default)s)")
    parser.add_argument(
        "--replay", type=int, metavar="N", help="time N calls per question on a local replay server"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_vlm_check)


def run_vlm_check(args: argparse.Namespace) -> int:
    """Run the check; exit 2 on bad input, 1 when the server could not answer."""
    try:
        image = load_image(args.image)
        if args.replay is not None:
            report = replay_benchmark(image, args.target, calls=args.replay)
        else:
            config = HttpVLMConfig(
                base_url=args.base_url,
                model=args.model,
                api_key_env=args.api_key_env,
                max_retries=args.max_retries,
                timeout_s=args.timeout_s,
            )
            report = ask_once(OpenAICompatibleVLM(config), image, args.target)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    except VLMError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return EXIT_SERVER_FAILED
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0


def load_image(path: Path | None) -> NDArray[np.uint8]:
    """The RGB image at ``path``, or a synthetic table scene with three coloured blocks."""
    if path is None:
        image = np.full((*SYNTHETIC_IMAGE_HW, 3), 180, np.uint8)
        for (y, x), color in zip(
            ((200, 150), (260, 330), (180, 470)), ((200, 30, 30), (240, 240, 240), (30, 60, 200)), strict=True
        ):
            image[y : y + 80, x : x + 60] = color
        return image
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserInputError(f"--image {path}: cannot read it as an image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def ask_once(vlm: OpenAICompatibleVLM, image: NDArray[np.uint8], target: str) -> dict[str, Any]:
    """One describe question against a real server."""
    descriptions = vlm.describe(image, target)
    call = vlm.calls[-1]
    return {
        "server": repr(vlm),
        "latency_s": round(call.latency_s, 3),
        "http_attempts": call.http_attempts,
        "reasks": call.reasks,
        "descriptions": [vars(d) for d in descriptions],
    }


def _stats_ms(samples_s: list[float]) -> dict[str, float]:
    ordered = sorted(samples_s)
    p95 = ordered[min(len(ordered) - 1, int(PERCENTILE_95 * len(ordered)))]
    return {
        "median_ms": round(1e3 * statistics.median(ordered), 2),
        "p95_ms": round(1e3 * p95, 2),
        "min_ms": round(1e3 * ordered[0], 2),
    }


def _time(fn: Callable[[], object], calls: int) -> list[float]:
    samples = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return samples


def replay_benchmark(image: NDArray[np.uint8], target: str, *, calls: int) -> dict[str, Any]:
    """Client latency per question against an instantly answering local server.

    Raises:
        UserInputError: ``calls`` < 1.

    """
    if calls < 1:
        raise UserInputError(f"--replay {calls}: must be at least 1")
    max_side_px = HttpVLMConfig().max_image_side_px
    report: dict[str, Any] = {
        "image_hw": list(image.shape[:2]),
        "calls_per_question": calls,
        "png_encode": _stats_ms(_time(lambda: image_data_url(image, max_side_px=max_side_px), calls)),
    }
    questions: dict[str, Callable[[OpenAICompatibleVLM], object]] = {
        "describe": lambda vlm: vlm.describe(image, target),
        "find_occluder": lambda vlm: vlm.find_occluder(image, target, REPLAY_OBJECTS),
        "removal_order": lambda vlm: vlm.removal_order(image, target, REPLAY_OBJECTS),
    }
    with ReplayServer() as server:
        vlm = OpenAICompatibleVLM(HttpVLMConfig(base_url=server.base_url, max_retries=0, max_reasks=0))
        for name, ask in questions.items():
            server.default = ScriptedReply(content=REPLAY_ANSWERS[name])
            report[name] = _stats_ms(_time(partial(ask, vlm), calls))
            report[name]["request_kib"] = round(len(json.dumps(server.requests[-1]["body"])) / 1024, 1)
        if any(call.outcome != "ok" for call in vlm.calls):
            raise VLMError("the replay benchmark got an invalid answer; the canned answers are out of date")
    return report


def format_report(report: dict[str, Any]) -> str:
    """A readable rendering of either report."""
    if "descriptions" in report:
        lines = [
            f"{report['server']}: {report['latency_s']:.3f} s, {report['http_attempts']} HTTP attempt(s), "
            f"{report['reasks']} re-ask(s)"
        ]
        lines += [
            f"  {d['label']} (colour {d['color']}, pattern {d['pattern']}) {d['relation']}"
            for d in report["descriptions"]
        ]
        return "\n".join(lines)
    lines = [
        f"client overhead on a local replay server, image {report['image_hw'][1]}x{report['image_hw'][0]}, "
        f"{report['calls_per_question']} calls per question"
    ]
    for name in ("png_encode", "describe", "find_occluder", "removal_order"):
        row = report[name]
        size = f", request {row['request_kib']} KiB" if "request_kib" in row else ""
        lines.append(f"  {name:<14} median {row['median_ms']:7.2f} ms  p95 {row['p95_ms']:7.2f} ms{size}")
    return "\n".join(lines)
