"""``visograsp perceive``: the JSON contract, on a real (small) simulated trial."""

from __future__ import annotations

import json

import pytest

from visograsp_bt.cli import main


def test_perceive_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["perceive", "--scene", "paper-3-pringles", "--views", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scene"] == "paper-3-pringles"
    assert {"label_recall", "mean_center_error_m", "mean_iou"} <= set(report["summary"])
    labels = {o["label"] for o in report["objects"]}
    assert "pringles can" in labels and "cereal box" in labels
    for o in report["objects"]:
        assert isinstance(o["seen"], bool)
        if o["seen"] and o["iou"] is not None:
            assert 0.0 <= o["iou"] <= 1.0 and o["center_error_m"] >= 0.0
    cereal = next(o for o in report["objects"] if o["label"] == "cereal box")
    assert cereal["seen"] and cereal["center_error_m"] < 0.015 and cereal["iou"] > 0.5
    assert report["summary"]["label_recall"] == 1.0


def test_perceive_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["perceive", "--scene", "no-such-scene", "--views", "2"]) == 2
    assert "no-such-scene" in capsys.readouterr().err
    assert main(["perceive", "--scene", "paper-3-pringles", "--views", "0"]) == 2
