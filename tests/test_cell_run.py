"""``visograsp run --cell FILE --target L``: the tree on a cell of fakes (URCap server, rtde, camera SDK)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fake_camera_sdks import FakeDevice
from fake_rtde import FakeRobot
from test_robot_cmd import _activate, _cell, device, robot, server  # noqa: F401 - fixtures
from urcap_server import FakeUrcapServer

from visograsp_bt.cell.schema import load_cell
from visograsp_bt.cli import main
from visograsp_bt.executive import runner


def _perception(tmp_path: Path) -> Path:
    path = tmp_path / "perception.yaml"
    path.write_text("vlm: geometric\ndetector: geometric\nsegmenter: geometric\n")
    return path


def test_dry_run_on_the_cell_ticks_the_tree_and_sends_no_motion(
    tmp_path: Path,
    server: FakeUrcapServer,  # noqa: F811
    robot: FakeRobot,  # noqa: F811
    device: FakeDevice,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    cell = _cell(tmp_path, server.port)
    _activate(server)
    robot.q = np.radians(load_cell(cell).cell.joints.home_deg)
    polls: list[int] = []
    real_run_tree = runner.run_tree

    def counting_run_tree(*args: object, **kwargs: object) -> runner.RunOutcome:
        poll = kwargs["before_tick"]

        def counted() -> object:
            polls.append(1)
            return poll()  # type: ignore[operator]

        kwargs["before_tick"] = counted
        return real_run_tree(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr("visograsp_bt.executive.cell_run.run_tree", counting_run_tree)
    sets_before = [r for r in server.requests if r.startswith("SET")]
    out = tmp_path / "run"
    args = ["run", "--cell", str(cell), "--target", "red cup", "--dry-run"]
    args += ["--perception", str(_perception(tmp_path)), "--max-sim-time", "1.0"]
    code = main([*args, "--out", str(out), "--quiet", "--no-record"])
    assert code == 1  # nothing held in a dry run
    data = json.loads((out / "result.json").read_text())
    assert data["clock"] == "wall" and data["scene"].startswith("cell:") and data["target"] == "red cup"
    # The tree ran on the wall clock until the 1 s budget or its own end (a flat fake image shows nothing)
    assert 1 <= data["ticks"] <= 11 and data["end_reason"] in ("max sim time reached", "root failed")
    assert len(polls) == data["ticks"]  # the safety layer polled the devices before every tick
    assert not any(name in ("moveJ", "moveL", "speedL") for name, _ in robot.calls)
    assert [r for r in server.requests if r.startswith("SET")] == sets_before
    assert (out / "ticks.jsonl").exists()
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["final_success"] is False


def test_cell_run_refuses_simulated_perception_and_bad_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    example = Path(__file__).resolve().parents[1] / "cells" / "example.yaml"
    assert main(["run", "--cell", str(example)]) == 2
    assert "--target LABEL" in capsys.readouterr().err
    assert main(["run", "--cell", str(example), "--target", "cup", "--clock", "sim"]) == 2
    assert "wall clock" in capsys.readouterr().err
    assert main(["run", "--scene", "paper-8-ball-in-cup", "--target", "cup"]) == 2
    assert "--cell only" in capsys.readouterr().err
    assert main(["run", "--scene", "paper-8-ball-in-cup", "--cell", str(example), "--target", "cup"]) == 2
    assert "either --scene" in capsys.readouterr().err
    code = main(["run", "--cell", str(example), "--target", "cup", "--out", str(tmp_path / "r")])
    assert code == 2  # the default (simulated) perception reads a segmentation buffer a robot lacks
    err = capsys.readouterr().err
    assert "simulated" in err and "Traceback" not in err and not (tmp_path / "r").exists()
