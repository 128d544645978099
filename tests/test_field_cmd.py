"""``visograsp field``: the figure, argument errors, and the eval JSON contract on a short sim run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from visograsp_bt.cli import main
from visograsp_bt.cli.field_figure import START_VIEWS_DEG, FieldPanel, draw_field_figure
from visograsp_bt.core.types import OrientedBox
from visograsp_bt.planning.velocity_field import Hemisphere, VelocityField

TARGET = np.array([0.0, 0.0, 0.03])


def test_figure_is_written_and_every_start_stagnates(tmp_path) -> None:
    a = OrientedBox(np.array([-0.08, 0.05, 0.1]), np.eye(3), np.array([0.04, 0.06, 0.2]))
    b = OrientedBox(np.array([-0.05, -0.08, 0.09]), np.eye(3), np.array([0.05, 0.05, 0.18]))
    sphere = Hemisphere(TARGET)
    panels = [
        FieldPanel("single", VelocityField.from_boxes(TARGET, [a], sphere), (a,)),
        FieldPanel("multi", VelocityField.from_boxes(TARGET, [a, b], sphere), (a, b)),
    ]
    out = tmp_path / "field.png"
    paths = draw_field_figure(panels, target_box=None, suptitle="test", out_path=str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [len(row) for row in paths] == [len(START_VIEWS_DEG)] * 2
    assert all(p.reached_stagnation for row in paths for p in row)


def test_bad_radius_is_a_user_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["field", "eval", "--scene", "paper-3-pringles", "--radius-m", "-1"]) == 2
    assert "--radius-m must be positive" in capsys.readouterr().err
    assert main(["field", "plot", "--scene", "no-such-scene", "--out", "x.png"]) == 2


def test_eval_prints_the_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        [
            "field",
            "eval",
            "--scene",
            "paper-3-pringles",
            "--boxes",
            "ground_truth",
            "--max-ticks",
            "4",
            "--json",
        ]
    )
    assert rc == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("initial_visible_px", "nbv_visible_px", "path_m", "steps", "reached_stagnation"):
        assert key in result
    assert result["boxes_source"] == "ground_truth"
    assert result["high_occluders"] == ["cereal box"]
    assert result["steps"] == 4 and result["outcome"] == "max_ticks"
    assert 0.0 < result["path_m"] < 0.12  # 4 ticks of at most 15 mm, plus the stop from 0.15 m/s
