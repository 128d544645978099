"""``visograsp bench``: a tiny bench end to end, resume, settings checks, failed trials, the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from visograsp_bt.cli import main
from visograsp_bt.cli.bench_cmd import TREES_DIR, expand_scenes, tree_files
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench import expand_jobs, run_bench
from visograsp_bt.executive.bench_folder import (
    BENCH_FILE,
    TRIALS_FILE,
    BenchSettings,
    drop_cut_line,
    load_bench_file,
    prepare_folder,
    read_trials,
    scene_key,
    tree_digests,
    trial_seed,
)
from visograsp_bt.executive.bench_report import SUMMARY_FILE, TABLE_FILE, bench_tables, write_report
from visograsp_bt.executive.sim_trial_run import TrialOptions

TINY_TREE = """\
# Succeeds after two ticks and grasps nothing (bench test tree).
root:
  StatusQueue: {name: Idle, queue: [RUNNING, RUNNING], eventually: SUCCESS}
"""
SCENE = "paper-1-red-cup"


@pytest.fixture
def tiny_tree(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY_TREE, encoding="utf-8")
    return path


def bench(*argv: str) -> int:
    return main(["bench", *argv])


def test_tiny_bench_runs_resumes_and_refuses_other_settings(
    tiny_tree: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    argv = [
        "--trees",
        str(tiny_tree),
        "--scenes",
        SCENE,
        "--trials",
        "2",
        "--workers",
        "1",
        "--max-sim-time",
        "1",
    ]
    assert bench(*argv, "--out", str(out)) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0].startswith("| Scenes | Tree | AFSR (%)")
    assert "| paper (1) | tiny | 0.00 | – | – |" in printed

    rows = read_trials(out)
    assert [(r["job"]["trial"], r["seed"], r["scene"]) for r in rows] == [(0, 0, SCENE), (1, 1, SCENE)]
    assert all(r["final_success"] is False and r["grasp_attempts"] == 0 for r in rows)
    for k in (0, 1):
        trial_dir = out / "runs" / "tiny" / SCENE / f"trial-{k}"
        assert (trial_dir / "result.json").is_file()
        assert (trial_dir / "ticks.jsonl").is_file()
        assert not (trial_dir / "run.mcap").exists()
    table = (out / TABLE_FILE).read_text(encoding="utf-8")
    assert "## Table I: per scene and tree" in table and "## Table II: per tree" in table
    assert f"| {SCENE} | tiny | 0/2 | – | – | – | – | – |" in table
    assert (out / SUMMARY_FILE).stat().st_size > 0

    # An interrupted bench: the last trial's line is missing, so a resume runs that trial only.
    lines = (out / TRIALS_FILE).read_text(encoding="utf-8").splitlines(keepends=True)
    (out / TRIALS_FILE).write_text(lines[0], encoding="utf-8")
    assert bench("--resume", str(out)) == 0
    assert [r["job"]["trial"] for r in read_trials(out)] == [0, 1]
    assert [s["trials_run"] for s in load_bench_file(out)["sessions"]] == [2, 1]

    assert bench("--resume", str(out), "--trials", "3") == 2
    err = capsys.readouterr().err
    assert "cannot resume with different settings" in err and "trials: 2 != 3" in err
    assert bench(*argv, "--out", str(out)) == 2
    assert "already holds a bench" in capsys.readouterr().err
    tiny_tree.write_text(TINY_TREE.replace("RUNNING, RUNNING", "RUNNING"), encoding="utf-8")
    assert bench("--resume", str(out)) == 2
    assert f"tree file(s) edited since the bench started: {tiny_tree}" in capsys.readouterr().err


def test_a_failing_trial_is_recorded_and_the_bench_goes_on(tiny_tree: Path, tmp_path: Path) -> None:
    missing = str(tmp_path / "no-such-scene.yaml")
    settings = BenchSettings(trees=(str(tiny_tree),), scenes=(missing, SCENE), trials=1, max_sim_time_s=1.0)
    out = tmp_path / "bench"
    outcome = run_bench(out, settings, TrialOptions(progress=False, record=False), workers=2)
    assert (outcome.total, outcome.ran, outcome.interrupted) == (2, 2, False)
    failed, ran = sorted(read_trials(out), key=lambda r: r["job"]["scene"])
    assert failed["job"]["scene"] == "no-such-scene"
    assert failed["aborted"] is True and failed["end_reason"] == "exception"
    assert "unknown scene" in failed["abort_reason"]
    assert ran["job"]["scene"] == SCENE and ran["end_reason"] != "exception"
    assert bench_tables(out).failed == 1


def test_jobs_seeds_and_names(tiny_tree: Path, tmp_path: Path) -> None:
    settings = BenchSettings(trees=(str(tiny_tree),), scenes=(SCENE, "random-pile:4"), trials=3, seed=2)
    jobs = expand_jobs(settings, TrialOptions(), tmp_path)
    assert [j.key for j in jobs[:4]] == [
        ("tiny", SCENE, 0),
        ("tiny", SCENE, 1),
        ("tiny", SCENE, 2),
        ("tiny", "random-pile-4", 0),
    ]
    assert [j.options.seed for j in jobs[:3]] == [2000, 2001, 2002] == [trial_seed(2, k) for k in range(3)]
    assert jobs[3].out_dir == tmp_path / "runs" / "tiny" / "random-pile-4" / "trial-0"
    assert scene_key("/a/b/my_scene.yaml") == "my_scene"
    with pytest.raises(UserInputError, match="share the scene name"):
        BenchSettings(trees=(str(tiny_tree),), scenes=("/a/x.yaml", "/b/x.yaml"))
    with pytest.raises(UserInputError, match="--trials"):
        BenchSettings(trees=(str(tiny_tree),), scenes=(SCENE,), trials=0)


def test_scene_sets_expand() -> None:
    paper = expand_scenes("paper", seed=0, random_count=8)
    assert len(paper) == 8 and paper[0] == "paper-1-red-cup" and paper[-1] == "paper-8-ball-in-cup"
    assert expand_scenes("random-pile,paper-3-pringles", seed=5, random_count=2) == (
        "random-pile:5",
        "random-pile:6",
        "paper-3-pringles",
    )
    with pytest.raises(UserInputError, match="unknown scene"):
        expand_scenes("paper-9-nothing", seed=0, random_count=1)


def test_trees_by_path_or_name(tiny_tree: Path) -> None:
    assert tree_files(f"{tiny_tree},viso_grasp") == (
        str(tiny_tree.resolve()),
        str(TREES_DIR / "viso_grasp.yaml"),
    )
    with pytest.raises(UserInputError, match="no tree file 'nope'"):
        tree_files("nope")


def test_read_trials_tolerates_a_cut_last_line_only(tmp_path: Path) -> None:
    line = json.dumps({"job": {"tree": "t", "scene": "s", "trial": 0}})
    (tmp_path / TRIALS_FILE).write_text(line + "\n" + line[:10], encoding="utf-8")
    assert len(read_trials(tmp_path)) == 1
    drop_cut_line(tmp_path)
    assert (tmp_path / TRIALS_FILE).read_text(encoding="utf-8") == line + "\n"
    (tmp_path / TRIALS_FILE).write_text(line[:10] + "\n" + line + "\n", encoding="utf-8")
    with pytest.raises(UserInputError, match=":1: not valid JSON"):
        read_trials(tmp_path)


def result_line(tree: str, scene: str, trial: int, success: bool, attempts: int, successes: int) -> str:
    return json.dumps(
        {
            "scene": scene,
            "tree": f"{tree}.yaml",
            "seed": trial,
            "target": "x",
            "final_success": success,
            "grasp_attempts": attempts,
            "grasp_successes": successes,
            "end_reason": "root succeeded",
            "job": {"tree": tree, "scene": scene, "trial": trial},
        }
    )


def test_report_tables_beside_the_paper(tmp_path: Path) -> None:
    scenes = ("paper-3-pringles", "random-pile:1")
    settings = BenchSettings(trees=("/t/viso_grasp.yaml", "/t/mine.yaml"), scenes=scenes, trials=2)
    prepare_folder(tmp_path, settings, resume=False)
    lines = [
        result_line("viso_grasp", "paper-3-pringles", 0, True, 2, 2),
        result_line("viso_grasp", "paper-3-pringles", 1, False, 4, 1),
        result_line("mine", "paper-3-pringles", 0, False, 0, 0),
        result_line("viso_grasp", "random-pile-1", 0, True, 1, 1),
    ]
    (tmp_path / TRIALS_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
    tables = write_report(tmp_path)
    assert (tables.finished, tables.total, tables.failed) == (4, 8, 0)
    table = (tmp_path / TABLE_FILE).read_text(encoding="utf-8")
    # viso_grasp on Pringles: FS 1/2, #GA 2 (successful trial only), GSR 3/6; the paper: 5/5, 1.6, 87.5
    assert "| paper-3-pringles | viso_grasp | 1/2 | 2.0 | 50.0 | 5/5 | 1.6 | 87.5 |" in table
    assert "| paper-3-pringles | mine | 0/2 | – | – | – | – | – |" not in table
    assert "| paper-3-pringles | mine | 0/1 | – | – | – | – | – |" in table
    # one paper scene: the paper's figures beside it are its Table I row for that scene
    assert "| paper (1) | viso_grasp | 50.00 | 2.00 | 50.00 | 100.00 | 1.60 | 87.50 |" in table
    assert "| random-pile (1) | viso_grasp | 100.00 | 1.00 | 100.00 | – | – | – |" in table
    assert (tmp_path / SUMMARY_FILE).stat().st_size > 0
    assert (tmp_path / BENCH_FILE).is_file()


def test_report_all_paper_scenes_show_the_paper_table_two(tmp_path: Path) -> None:
    scenes = expand_scenes("paper", seed=0, random_count=1)
    prepare_folder(
        tmp_path, BenchSettings(trees=("/t/no_fusion.yaml",), scenes=scenes, trials=1), resume=False
    )
    lines = [result_line("no_fusion", s, 0, True, 1, 1) for s in scenes]
    (tmp_path / TRIALS_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
    (row,) = bench_tables(tmp_path).rows
    assert (row.suite, row.ours.scenes, row.ours.afsr) == ("paper", 8, 100.0)
    assert row.paper is not None and (row.paper.afsr, row.paper.aga, row.paper.agsr) == (70.0, 3.43, 73.19)


def test_tree_digest_covers_included_files(tmp_path: Path) -> None:
    common = tmp_path / "common.yaml"
    common.write_text(
        "subtrees:\n  Idle:\n    StatusQueue: {name: Idle, eventually: SUCCESS}\n", encoding="utf-8"
    )
    tree = tmp_path / "t.yaml"
    tree.write_text("root:\n  include: {file: common.yaml, subtree: Idle}\n", encoding="utf-8")
    before = tree_digests([str(tree)])
    assert tree_digests([str(tree)]) == before
    common.write_text(common.read_text(encoding="utf-8").replace("SUCCESS", "FAILURE"), encoding="utf-8")
    assert tree_digests([str(tree)]) != before
