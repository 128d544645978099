"""``visograsp logs show`` / ``logs summary`` on a short run of a test tree against the fake world."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from drivers.fake import FakeWorld
from visograsp_bt.cli import logs_cmd
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.observers import TickLogger
from visograsp_bt.executive.recorder import McapRecorder
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.runner import EndReason, run_tree

TREE = """\
# Wait 0.3 s, then a scripted failure is recovered by a fallback.
root:
  Sequence:
    name: Root
    memory: true
    children:
      - WaitSimTime: {name: Wait, duration_s: 0.3}
      - Selector:
          name: Fallback
          memory: true
          children:
            - StatusQueue: {name: Attempt, eventually: FAILURE}
            - SetBlackboard: {name: Recover, key: recovered, value: true}
"""


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    tree_path = tmp_path / "t.yaml"
    tree_path.write_text(TREE, encoding="utf-8")
    out = tmp_path / "run"
    tree = load_tree(tree_path)
    outcome = run_tree(tree, FakeWorld(), observers=[TickLogger(out, tree.name), McapRecorder(out)])
    assert outcome.reason is EndReason.SUCCESS
    RunResult.from_outcome(
        outcome,
        scene="fake",
        tree=str(tree_path),
        seed=1,
        target="cup",
        events=[{"t_s": 0.3, "kind": "recovered"}],
    ).write(out)
    return out


def cli(*argv: str) -> tuple[int, argparse.Namespace]:
    parser = argparse.ArgumentParser()
    logs_cmd.register(parser.add_subparsers())
    args = parser.parse_args(list(argv))
    return args.func(args), args


def test_result_json_has_the_contract_keys(run_dir: Path) -> None:
    data = json.loads((run_dir / "result.json").read_text())
    contract = {
        "scene",
        "tree",
        "seed",
        "target",
        "final_success",
        "grasp_attempts",
        "grasp_successes",
        "aborted",
        "abort_reason",
        "events",
        "views",
        "camera_path_m",
        "sim_time_s",
        "wall_time_s",
        "ticks",
        "vlm_calls",
    }
    assert contract <= set(data)
    assert (
        data["ticks"] == 4
        and data["sim_time_s"] == pytest.approx(0.4)
        and data["end_reason"] == "root succeeded"
    )


def test_logs_show_replays_statuses_at_a_tick(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _ = cli("logs", "show", str(run_dir), "--tick", "2")
    out = capsys.readouterr().out
    assert code == 0
    assert "scene fake" in out and "4 ticks" in out
    # Expect at tick 2: Wait still running, the fallback not yet reached
    assert (
        "Tick 2 of 4" in out
        and "[*] Wait (WaitSimTime) -- waiting" in out
        and "[-] Fallback (Selector)" in out
    )
    code, _ = cli("logs", "show", str(run_dir))
    out = capsys.readouterr().out
    # Expect at the last tick: Attempt failed, Recover succeeded, the root succeeded
    assert (
        "[✕] Attempt (StatusQueue) -- scripted failure" in out
        and "[✔] Recover" in out
        and "root SUCCESS" in out
    )
    assert "recovered: True" in out


def test_logs_show_rejects_bad_input(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli("logs", "show", str(run_dir), "--tick", "9")[0] == 2
    assert "tick 9 is outside the run (ticks 1..4)" in capsys.readouterr().err
    assert cli("logs", "show", str(run_dir / "nothing"))[0] == 2
    (run_dir / "result.json").write_text("{not json")
    assert cli("logs", "show", str(run_dir))[0] == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_logs_summary_lists_topics_counts_and_sim_time_range(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _ = cli("logs", "summary", str(run_dir / "run.mcap"))
    out = capsys.readouterr().out
    assert code == 0
    assert "t = 0.000 .. 0.300 s" in out
    lines = {line.split()[0]: line.split()[1] for line in out.splitlines()[1:]}
    assert lines["/tree/state"] == "4" and lines["/bt/scalars"] == "4"
    (run_dir / "junk.mcap").write_bytes(b"not an mcap file")
    assert cli("logs", "summary", str(run_dir / "junk.mcap"))[0] == 2
    assert "not a readable MCAP file" in capsys.readouterr().err


def test_logs_read_a_killed_runs_files(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A killed run: no result.json, a half-written last tick line, a recording cut inside its last chunk
    (run_dir / "result.json").unlink()
    with (run_dir / "ticks.jsonl").open("a") as f:
        f.write('{"tick": 5, "t_s": 0.')
    data = (run_dir / "run.mcap").read_bytes()
    (run_dir / "run.mcap").write_bytes(data[: len(data) - 200])  # the summary and footer gone
    assert cli("logs", "show", str(run_dir))[0] == 0
    out = capsys.readouterr().out
    assert "no result.json" in out and "last line was cut short" in out and "Tick 4 of 4" in out
    assert "no footer" in out
    assert cli("logs", "summary", str(run_dir / "run.mcap"))[0] == 0
    captured = capsys.readouterr()
    assert "no footer" in captured.err and "/tree/state" in captured.out
    fixed = run_dir / "fixed.mcap"
    assert cli("logs", "recover", str(run_dir / "run.mcap"), str(fixed))[0] == 0
    assert "had no footer" in capsys.readouterr().out
    assert cli("logs", "summary", str(fixed))[0] == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "/tree/state" in captured.out
    assert cli("logs", "recover", str(fixed), str(fixed), "--overwrite")[0] == 2  # never onto itself
    assert cli("logs", "recover", str(run_dir / "junk"), str(run_dir / "x.mcap"))[0] == 2
    assert not (run_dir / "x.mcap").exists()  # no half-written output
