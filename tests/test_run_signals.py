"""``visograsp run`` stopped by SIGTERM, SIGKILL and Ctrl-C: what it leaves and how ``logs`` reads it.

Each test starts the real command in a subprocess on a paper scene and signals it once the tick log
shows it is running (a few seconds of start-up on this machine).
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from visograsp_bt import REPO_ROOT
from visograsp_bt.cli import main
from visograsp_bt.cli.interrupt import EXIT_INTERRUPTED, EXIT_TERMINATED, StopSignal, stop_on_signals
from visograsp_bt.executive.runner import EndReason

START_TIMEOUT_S = 180.0
"""Generous: the machine running the tests may be shared."""


def start_run(out: Path) -> subprocess.Popen[str]:
    """``visograsp run`` on a paper scene with a long budget (the test stops it)."""
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    command = "import sys; from visograsp_bt.cli import main; sys.exit(main())"
    argv = ["run", "--scene", "paper-1-red-cup", "--max-sim-time", "120", "--out", str(out), "--quiet"]
    return subprocess.Popen(
        [sys.executable, "-c", command, *argv],
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def wait_for_ticks(process: subprocess.Popen[str], ticks_file: Path, ticks: int) -> None:
    """Block until ``ticks.jsonl`` holds ``ticks`` tick lines (after its header)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            err = process.stderr.read() if process.stderr else ""
            pytest.fail(f"the run ended early ({process.returncode}): {err}")
        if ticks_file.is_file() and len(ticks_file.read_text(errors="replace").splitlines()) > ticks:
            return
        time.sleep(0.1)
    process.kill()
    pytest.fail(f"no {ticks} ticks within {START_TIMEOUT_S} s")


def test_sigkill_leaves_a_recording_that_logs_reads_and_recovers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    process = start_run(out)
    wait_for_ticks(process, out / "ticks.jsonl", 25)  # 2.5 s of run time: two flushes of the recording
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    assert process.returncode == -signal.SIGKILL
    assert not (out / "result.json").exists()

    assert main(["logs", "summary", str(out / "run.mcap")]) == 0
    captured = capsys.readouterr()
    assert "no footer: the recording was not closed" in captured.err
    counts = {line.split()[0]: int(line.split()[1]) for line in captured.out.splitlines()[1:]}
    # Expect: everything up to the last flush (1 s of run time) survived: TF and the tree every tick,
    # colour at 5 Hz, the robot model
    assert counts["/tf"] >= 20 and counts["/tree/state"] >= 20 and counts["/camera/color"] >= 10
    assert counts["/robot/model"] >= 1

    assert main(["logs", "show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "no result.json" in shown and "no footer" in shown and "Tick " in shown

    fixed = tmp_path / "fixed.mcap"
    assert main(["logs", "recover", str(out / "run.mcap"), str(fixed)]) == 0
    capsys.readouterr()
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None and summary.chunk_indexes
    topic_of = {c.id: c.topic for c in summary.channels.values()}
    recovered = {topic_of[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert {t: recovered.get(t, 0) for t in counts} == counts
    assert main(["logs", "recover", str(out / "run.mcap"), str(fixed)]) == 2  # never overwrites unasked
    assert "--overwrite" in capsys.readouterr().err


def test_sigterm_stops_like_ctrl_c_with_result_and_closed_recording(tmp_path: Path) -> None:
    out = tmp_path / "run"
    process = start_run(out)
    wait_for_ticks(process, out / "ticks.jsonl", 5)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == EXIT_TERMINATED, err
    assert "Traceback" not in err and "stopped by SIGTERM" in err
    result = json.loads((out / "result.json").read_text())
    assert result["end_reason"] == EndReason.INTERRUPTED.value and "SIGTERM" in result["abort_reason"]
    with (out / "run.mcap").open("rb") as f:
        assert make_reader(f).get_summary() is not None  # closed: summary and footer written


def test_ctrl_c_during_start_up_gives_a_message_and_its_exit_code(tmp_path: Path) -> None:
    process = start_run(tmp_path / "run")
    time.sleep(1.0)  # still importing or building the scene
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "visograsp: " in err


@pytest.mark.parametrize("stage", ["loading the scene", "running"])
def test_a_signal_at_any_stage_of_start_up_gives_the_message_not_a_traceback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], stage: str
) -> None:
    """The signal is raised where the start-up stage is, in process: before the run folder exists
    (loading the scene: CI once saw ``UnboundLocalError: out``) or once it does (nothing ticked).
    """
    from visograsp_bt.cli import run_cmd

    def interrupted(*_args: object, **_kwargs: object) -> None:
        raise StopSignal(signal.SIGINT)

    stage_function = "resolve_scene" if stage == "loading the scene" else "run_trial"
    monkeypatch.setattr(run_cmd, stage_function, interrupted)
    out = tmp_path / "run"
    code = main(["run", "--scene", "paper-1-red-cup", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "before the run started; nothing ran" in err
    assert not out.exists()  # nothing ticked: the folder this command made is gone again


def test_a_second_signal_while_stopping_is_reported_not_raised() -> None:
    stream = io.StringIO()
    before = signal.getsignal(signal.SIGTERM)  # not SIG_DFL after another test started Ray in-process
    with stop_on_signals(stream) as state:
        with pytest.raises(StopSignal) as first:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler runs at the next bytecode; never reached
        os.kill(os.getpid(), signal.SIGINT)  # during the clean-up: must not interrupt it
        time.sleep(0.05)
    assert str(first.value) == "SIGTERM" and state.exit_code == EXIT_TERMINATED
    assert "SIGINT again: still stopping" in stream.getvalue()
    assert signal.getsignal(signal.SIGTERM) == before  # restored on exit
