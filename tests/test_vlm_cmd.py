"""``visograsp vlm-check``: replay benchmark and error exits (no real server needed)."""

from __future__ import annotations

import argparse
import json
import socket

import pytest

from visograsp_bt.cli import vlm_cmd


def parse(*argv: str) -> argparse.Namespace:
    """Parse ``vlm-check`` arguments with only this command registered."""
    parser = argparse.ArgumentParser()
    vlm_cmd.register(parser.add_subparsers())
    return parser.parse_args(["vlm-check", *argv])


def test_replay_benchmark_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    args = parse("--replay", "2", "--json")
    assert args.func(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["calls_per_question"] == 2 and report["image_hw"] == [480, 640]
    for question in ("describe", "find_occluder", "removal_order"):
        assert 0.0 < report[question]["min_ms"] <= report[question]["median_ms"] <= report[question]["p95_ms"]
        assert report[question]["request_kib"] > 0.0


def test_server_down_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    args = parse("--base-url", f"http://127.0.0.1:{port}/v1", "--timeout-s", "0.5", "--max-retries", "0")
    assert args.func(args) == vlm_cmd.EXIT_SERVER_FAILED
    assert "cannot connect" in capsys.readouterr().err


def test_bad_input_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    args = parse("--replay", "0")
    assert args.func(args) == 2
    assert "--replay 0" in capsys.readouterr().err
