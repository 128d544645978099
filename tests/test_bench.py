"""``visograsp bench`` on Ray: tiny and short benches, resume, a crashed worker, the time limit, the report.

One local Ray instance (2 CPUs) serves the whole module; it is shut down at the end, and no Ray process
may be left behind.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray

from visograsp_bt.cli import main
from visograsp_bt.cli.bench_cmd import TREES_DIR, expand_scenes, tree_files
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench import CRASHED_DIR, expand_jobs, run_bench, tree_sources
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
from visograsp_bt.executive.bench_progress import running_afsr
from visograsp_bt.executive.bench_report import SUMMARY_FILE, TABLE_FILE, bench_tables, write_report
from visograsp_bt.executive.bench_worker import TrialPayload, materialise, run_payload
from visograsp_bt.executive.ray_cluster import RAY_LOG, check_address, ray_cluster
from visograsp_bt.executive.result import RunResult
from visograsp_bt.executive.sim_trial_run import TrialOptions
from visograsp_bt.scenes.schema import load_scene

TINY_TREE = """\
# Succeeds after two ticks and grasps nothing (bench test tree).
root:
  StatusQueue: {name: Idle, queue: [RUNNING, RUNNING], eventually: SUCCESS}
"""
SCENE = "paper-1-red-cup"
ENDLESS_TREE = TINY_TREE.replace("eventually: SUCCESS", "eventually: RUNNING")

# The crash-test trial functions below are defined here; Ray's workers receive them by value.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _ray_processes(temp_dir: str) -> list[int]:
    """Processes whose command line names the Ray instance's temporary folder (its raylet, GCS, ...)."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and temp_dir in (entry / "cmdline").read_bytes().decode(errors="replace"):
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


@pytest.fixture(scope="module")
def local_ray(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One local Ray instance (2 CPUs) for the module, started as ``visograsp bench`` starts it."""
    log_dir = tmp_path_factory.mktemp("ray")
    with ray_cluster(log_dir, workers=2, address=None) as cluster:
        assert cluster.local and cluster.temp_dir is not None and cluster.slots() == 2
        assert ray.cluster_resources()["CPU"] == 2
        temp_dir = cluster.temp_dir
        yield log_dir
    assert not ray.is_initialized()
    deadline = time.monotonic() + 20
    while _ray_processes(temp_dir) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert _ray_processes(temp_dir) == [], "Ray processes left after shutdown"
    assert not Path(temp_dir).exists()


@pytest.fixture
def tiny_tree(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY_TREE, encoding="utf-8")
    return path


def bench(*argv: str) -> int:
    return main(["bench", *argv])


def test_tiny_bench_runs_resumes_and_refuses_other_settings(
    local_ray: Path, tiny_tree: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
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

    rows = sorted(read_trials(out), key=lambda r: r["job"]["trial"])
    assert [(r["job"]["trial"], r["seed"], r["scene"]) for r in rows] == [(0, 0, SCENE), (1, 1, SCENE)]
    assert all(r["job"]["attempts"] == 1 and r["job"]["worker"] for r in rows)
    assert len({r["job"]["worker"] for r in rows}) == 2  # a fresh worker process per trial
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
    kept = json.loads(lines[0])["job"]["trial"]
    (out / TRIALS_FILE).write_text(lines[0], encoding="utf-8")
    assert bench("--resume", str(out)) == 0
    assert [r["job"]["trial"] for r in read_trials(out)] == [kept, 1 - kept]
    sessions = load_bench_file(out)["sessions"]
    assert [s["trials_run"] for s in sessions] == [2, 1]
    assert sessions[0]["engine"] == f"ray {ray.__version__}" and sessions[0]["workers"] == 1

    assert bench("--resume", str(out), "--trials", "3") == 2
    err = capsys.readouterr().err
    assert "cannot resume with different settings" in err and "trials: 2 != 3" in err
    assert bench(*argv, "--out", str(out)) == 2
    assert "already holds a bench" in capsys.readouterr().err
    tiny_tree.write_text(TINY_TREE.replace("RUNNING, RUNNING", "RUNNING"), encoding="utf-8")
    assert bench("--resume", str(out)) == 2
    assert f"tree file(s) edited since the bench started: {tiny_tree}" in capsys.readouterr().err


def test_a_failing_trial_is_recorded_and_the_bench_goes_on(
    local_ray: Path, tiny_tree: Path, tmp_path: Path
) -> None:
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


def result_line(
    tree: str, scene: str, trial: int, success: bool, attempts: int, successes: int, repeated: int = 0
) -> str:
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
            "repeated_failures": repeated,
            "job": {"tree": tree, "scene": scene, "trial": trial},
        }
    )


def test_report_tables_beside_the_paper(tmp_path: Path) -> None:
    scenes = ("paper-3-pringles", "random-pile:1")
    settings = BenchSettings(trees=("/t/viso_grasp.yaml", "/t/mine.yaml"), scenes=scenes, trials=2)
    prepare_folder(tmp_path, settings, resume=False)
    lines = [
        result_line("viso_grasp", "paper-3-pringles", 0, True, 2, 2),
        result_line("viso_grasp", "paper-3-pringles", 1, False, 4, 1, repeated=2),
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
    # one of viso_grasp's three trials repeated a failed attempt twice; mine's one trial never did
    assert "| viso_grasp | 1/3 | 2 |" in table and "| mine | 0/1 | 0 |" in table
    assert (tmp_path / SUMMARY_FILE).stat().st_size > 0
    assert (tmp_path / BENCH_FILE).is_file()


def test_report_counts_the_attempts_a_motion_error_ended(tmp_path: Path) -> None:
    settings = BenchSettings(trees=("/t/viso_grasp.yaml",), scenes=("paper-3-pringles",), trials=2)
    prepare_folder(tmp_path, settings, resume=False)

    def attempt(phase: str, error: str) -> dict[str, object]:
        return {"kind": "grasp_attempt", "robot": {"phase": phase, "error": error, "message": "m"}}

    rows = []
    for trial, events in enumerate(
        [
            [attempt("hover", "collision"), attempt("hover", "collision"), attempt("lifting", "none")],
            [attempt("approach", "collision"), {"kind": "scene_restored"}, {"kind": "grasp_attempt"}],
        ]
    ):
        row = json.loads(result_line("viso_grasp", "paper-3-pringles", trial, True, len(events), 1))
        rows.append(json.dumps({**row, "events": events}))
    (tmp_path / TRIALS_FILE).write_text("\n".join(rows) + "\n", encoding="utf-8")
    write_report(tmp_path)
    table = (tmp_path / TABLE_FILE).read_text(encoding="utf-8")
    # 5 attempts (one from before the robot outcome was recorded), 3 ended by a motion error
    assert "| viso_grasp | 5 | 3 | hover: collision (2), approach: collision (1) |" in table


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


def test_short_real_trials_on_a_paper_scene_come_back_whole(
    local_ray: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    argv = ["--trees", "viso_grasp", "--scenes", "paper-2-jello-box", "--trials", "2", "--workers", "2"]
    assert bench(*argv, "--max-sim-time", "2", "--record", "--out", str(out)) == 0
    assert "| paper (1) | viso_grasp |" in capsys.readouterr().out
    rows = sorted(read_trials(out), key=lambda r: r["job"]["trial"])
    assert [r["seed"] for r in rows] == [0, 1]
    for row in rows:
        assert row["end_reason"] == "max sim time reached" and row["sim_time_s"] >= 2.0
        assert row["ticks"] > 0 and row["views"] >= 1
        assert row["tree"] == str(TREES_DIR / "viso_grasp.yaml")  # the driver's file, not the worker's copy
        trial_dir = out / "runs" / "viso_grasp" / "paper-2-jello-box" / f"trial-{row['job']['trial']}"
        assert RunResult.read(trial_dir).to_dict() == {k: v for k, v in row.items() if k != "job"}
        ticks = (trial_dir / "ticks.jsonl").read_text(encoding="utf-8").splitlines()
        assert len(ticks) >= row["ticks"]
        assert (trial_dir / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
        assert (trial_dir / "worker.log").is_file()


def crash_first_attempt(
    markers: Path, payload: TrialPayload, scratch: Path, checkpoint: bytes | None
) -> RunResult:
    """Kill this worker process on the first attempt of the red-cup trial and on every jello-box one."""
    marker = markers / payload.scene.name
    if payload.scene.name == "paper-2-jello-box" or not marker.exists():
        marker.touch()
        print("about to die", flush=True)
        os._exit(3)
    return run_payload(payload, scratch, checkpoint)


def test_a_crashed_worker_is_retried_once_then_recorded(
    local_ray: Path, tiny_tree: Path, tmp_path: Path
) -> None:
    markers = tmp_path / "markers"
    markers.mkdir()
    settings = BenchSettings(
        trees=(str(tiny_tree),), scenes=(SCENE, "paper-2-jello-box"), trials=1, max_sim_time_s=1.0
    )
    out = tmp_path / "bench"
    crash = functools.partial(crash_first_attempt, markers)
    outcome = run_bench(out, settings, TrialOptions(progress=False, record=False), trial_function=crash)
    assert (outcome.ran, outcome.retried) == (2, 2)
    rows = {r["job"]["scene"]: r for r in read_trials(out)}
    retried, dead = rows[SCENE], rows["paper-2-jello-box"]
    assert retried["job"]["attempts"] == 2 and retried["end_reason"] == "root succeeded"
    assert dead["job"]["attempts"] == 2 and dead["aborted"] is True and dead["end_reason"] == "exception"
    died = "error: the worker process died in each of 2 attempts: WorkerCrashedError"
    assert dead["abort_reason"].startswith(died)
    first = out / "runs" / "tiny" / SCENE / "trial-0"
    assert "about to die" in (first / CRASHED_DIR.format(n=1) / "worker.log").read_text(encoding="utf-8")
    assert (first / "result.json").is_file() and (first / "ticks.jsonl").is_file()
    assert load_bench_file(out)["sessions"][-1]["retried"] == 2
    assert not list(Path(tempfile.gettempdir()).glob("visograsp-trial-*-tiny-*"))  # no scratch folder left


def test_a_trial_past_the_time_limit_is_cancelled_and_recorded(
    local_ray: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    endless = tmp_path / "endless.yaml"
    endless.write_text(ENDLESS_TREE, encoding="utf-8")
    out = tmp_path / "bench"
    argv = ["--trees", str(endless), "--scenes", SCENE, "--trials", "1", "--max-sim-time", "3600"]
    t0 = time.perf_counter()
    assert bench(*argv, "--trial-timeout", "3", "--out", str(out)) == 0
    assert time.perf_counter() - t0 < 120
    (row,) = read_trials(out)
    assert row["abort_reason"].startswith("timeout: the trial ran longer than --trial-timeout 3 s")
    assert row["aborted"] is True and row["end_reason"] == "exception"
    assert [e["kind"] for e in row["events"]] == []
    trial_dir = out / "runs" / "endless" / SCENE / "trial-0"
    assert RunResult.read(trial_dir).abort_reason == row["abort_reason"]
    assert (trial_dir / "ticks.jsonl").is_file() and (trial_dir / "worker.log").is_file()  # kept
    assert load_bench_file(out)["sessions"][-1]["timed_out"] == 1
    err = capsys.readouterr().err
    assert "0 trial(s) run again after their worker died, 1 cancelled at --trial-timeout" in err
    assert not list(Path(tempfile.gettempdir()).glob("visograsp-trial-*-endless-*"))


def test_engine_flags_are_checked_before_anything_starts(
    tiny_tree: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--trees", str(tiny_tree), "--scenes", SCENE, "--trials", "1"]
    for flags, message in (
        (["--trial-timeout", "0"], "--trial-timeout must be a positive number of seconds, got 0.0"),
        (["--trial-timeout", "nan"], "--trial-timeout must be a positive number of seconds, got nan"),
        (["--workers", "0"], "--workers must be at least 1, got 0"),
        (["--address", "head-node"], "--address 'head-node': expected HOST:PORT"),
    ):
        out = tmp_path / f"bench-{len(message)}"
        assert bench(*argv, *flags, "--out", str(out)) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert not (out / BENCH_FILE).exists()
    with pytest.raises(UserInputError, match="no Ray head there"):
        check_address("127.0.0.1:1")


def test_tree_files_travel_with_their_includes(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "common.yaml").write_text(  # its subtree is in a third file, included lazily
        "subtrees:\n  Idle:\n    include: {file: deeper.yaml, subtree: Leaf}\n", encoding="utf-8"
    )
    (shared / "deeper.yaml").write_text(
        "subtrees:\n  Leaf:\n    StatusQueue: {name: Idle, eventually: SUCCESS}\n", encoding="utf-8"
    )
    tree = tmp_path / "trees" / "t.yaml"
    tree.parent.mkdir()
    tree.write_text("root:\n  include: {file: ../shared/common.yaml, subtree: Idle}\n", encoding="utf-8")
    sources = tree_sources(tree)
    assert list(sources) == [str(p.resolve()) for p in (tree, shared / "common.yaml", shared / "deeper.yaml")]
    options = TrialOptions(tree=tree, grasp_checkpoint="/x.pt")
    payload = TrialPayload(load_scene(SCENE), False, options, sources)
    scratch = tmp_path / "scratch"
    options = materialise(payload, scratch, b"weights")
    assert options.tree != tree and options.tree.is_file() and scratch in options.tree.parents
    assert tree_sources(options.tree) != sources  # the copy's paths, the same texts
    assert list(tree_sources(options.tree).values()) == list(sources.values())
    assert Path(str(options.grasp_checkpoint)).read_bytes() == b"weights"
    assert tree_digests([str(options.tree)]) != [] and options.seed == payload.options.seed


def test_running_afsr_per_tree() -> None:
    rows = [
        json.loads(result_line("a", "s1", 0, True, 1, 1)),
        json.loads(result_line("a", "s1", 1, False, 1, 0)),
        json.loads(result_line("a", "s2", 0, True, 1, 1)),
        json.loads(result_line("b", "s1", 0, False, 0, 0)),
    ]
    assert running_afsr(rows) == {"a": 75.0, "b": 0.0}
    assert running_afsr([]) == {}


def test_ray_log_holds_what_ray_printed(local_ray: Path) -> None:
    text = (local_ray / RAY_LOG).read_text(encoding="utf-8")
    assert text.startswith("--- ") and f"ray {ray.__version__}, address local" in text
