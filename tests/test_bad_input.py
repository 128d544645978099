"""Bad command-line values and files: a message naming the item, exit 2, no traceback, nothing left behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from visograsp_bt.cli import main
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.param_types import coerce, parse_override
from visograsp_bt.perception.config import PerceptionConfig

SCENE = ["--scene", "paper-3-pringles", "--no-record", "--quiet"]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = main(["run", *SCENE, *argv])
    except SystemExit as exc:  # argparse: exit 2 with "argument --x: ..."
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-5"], "argument --seed: must be >= 0"),
        (["--max-sim-time", "-1"], "argument --max-sim-time: must be a finite number of seconds > 0"),
        (["--max-sim-time", "nan"], "argument --max-sim-time: must be a finite number"),
        (["--set", "q_max=nan"], "--set q_max=nan: expected a number, got 'nan'"),
        (["--set", "q_max=-1"], "parameter 'q_max' (from --set q_max) must be in [0, 1], got -1.0"),
        (["--set", "q_max=${kappa_max}"], "--set q_max=${kappa_max}: a value cannot refer to parameters"),
        (["--set", "success_calibration=/no/cal.json"], "grasp calibration '/no/cal.json': [Errno 2]"),
    ],
)
def test_bad_run_values_are_refused(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(argv, capsys)
    assert code == 2 and message in err


def _tree(tmp_path: Path, params: str, node: str = "WaitSimTime: {name: W, duration_s: 1.0}") -> Path:
    path = tmp_path / "t.yaml"
    path.write_text(
        f"parameters:\n{params}root:\n  Sequence:\n    name: M\n    memory: true\n"
        f"    children:\n      - {node}\n"
    )
    return path


@pytest.mark.parametrize(
    ("params", "node", "message"),
    [
        ("  d: .nan\n", "WaitSimTime: {name: W, duration_s: '${d}'}", "must be a number, got nan"),
        ("", "WaitSimTime: {name: W, duration_s: -5}", "parameter 'duration_s' must be >= 0, got -5.0"),
        (
            "",
            "Timeout: {name: T, duration_s: 0, child: {WaitSimTime: {name: W, duration_s: 1}}}",
            "parameter 'duration_s' must be > 0",
        ),
        (
            "  label: 'cup ${undefined}'\n",
            "WaitSimTime: {name: W, duration_s: 1}",
            "parameter 'label' = 'cup ${undefined}': a parameter's value cannot refer to parameters",
        ),
        ("", "WaitSimTime: {name: 'W ${undefined}', duration_s: 1}", "unknown parameter '${undefined}'"),
        ("", "WaitSimTime: {name: 'W ${1d}', duration_s: 1}", "starts no parameter"),
    ],
)
def test_bad_tree_values_are_refused(tmp_path: Path, params: str, node: str, message: str) -> None:
    with pytest.raises(UserInputError) as err:
        load_tree(_tree(tmp_path, params, node))
    assert message in str(err.value) and str(tmp_path / "t.yaml") in str(err.value)


def test_nan_is_never_a_parameter_value() -> None:
    with pytest.raises(TypeError, match="must be a number, got nan"):
        coerce(float("nan"), float)
    with pytest.raises(TypeError, match="must be a number, got nan"):
        coerce([1.0, float("nan")], tuple[float, ...])
    with pytest.raises(ValueError, match="expected a number"):
        parse_override("nan", 1.0)
    assert coerce(float("inf"), float) == float("inf")  # .inf switches a threshold off (ablations)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("vlm: http\nhttp_vlm:\n  timeout_s: abc\n", "timeout_s = 'abc': must be float, not str"),
        ("vlm: http\nhttp_vlm:\n  base_url: 5\n", "base_url = 5: must be str, not int"),
        ("vlm: http\nhttp_vlm:\n  timeout_s: .nan\n", "timeout_s = nan: must be a finite number > 0"),
        ("vlm: http\nhttp_vlm: [1, 2]\n", "http_vlm must be a mapping"),
        ("vlm: http\nhttp_vlm: {bogus: 1}\n", "http_vlm has unknown key(s) bogus"),
        ("vlm: [http]\n", "vlm must be a string"),
        ("vlms: http\n", "unknown key(s) vlms"),
    ],
)
def test_perception_file_errors_name_the_file(
    tmp_path: Path, text: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "perception.yaml"
    path.write_text(text)
    code, err = _run(["--perception", str(path), "--out", str(tmp_path / "run")], capsys)
    assert code == 2 and f"{path}: " in err and message in err
    assert not (tmp_path / "run").exists()
    with pytest.raises(UserInputError):
        PerceptionConfig.from_dict(__import__("yaml").safe_load(text), where=str(path))


def test_out_must_be_a_folder_that_holds_no_finished_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    code, err = _run(["--out", str(a_file)], capsys)
    assert code == 2 and err == f"visograsp: --out {a_file}: exists and is not a folder\n"
    code, err = _run(["--out", str(a_file / "sub")], capsys)
    assert code == 2 and "cannot write there" in err
    finished = tmp_path / "finished"
    finished.mkdir()
    (finished / "result.json").write_text(json.dumps({"final_success": True}))
    code, err = _run(["--out", str(finished)], capsys)
    assert code == 2 and "holds a finished run (result.json); pass --overwrite" in err
    assert json.loads((finished / "result.json").read_text()) == {"final_success": True}
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    code, err = _run(["--out", str(other), "--overwrite"], capsys)
    assert code == 2 and "not empty and holds no run" in err


def test_bad_input_leaves_no_run_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad_tree = tmp_path / "bad.yaml"
    bad_tree.write_text("root:\n  Sequense: {memory: true}\n")
    out = tmp_path / "logs" / "run1"
    code, err = _run(["--tree", str(bad_tree), "--out", str(out)], capsys)
    assert code == 2 and "unknown node type 'Sequense'" in err
    assert not out.exists()
    finished = tmp_path / "finished"
    finished.mkdir()
    (finished / "result.json").write_text("{}")
    code, _ = _run(["--tree", str(bad_tree), "--out", str(finished), "--overwrite"], capsys)
    assert code == 2 and finished.is_dir()  # a folder the user named is never removed


def test_output_files_of_other_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing" / "field.png"
    assert main(["field", "plot", "--scene", "paper-3-pringles", "--out", str(missing)]) == 2
    assert f"the folder {missing.parent} does not exist" in capsys.readouterr().err
    assert main(["tree", "show", "trees/viso_grasp.yaml", "--dot", str(tmp_path / "x.xyz")]) == 2
    assert "--dot" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["field", "eval", "--scene", "paper-3-pringles", "--seed", "-5"])
    assert exit_info.value.code == 2


def test_each_command_imports_only_its_module_and_no_simulator() -> None:
    import subprocess
    import sys

    from visograsp_bt.cli import COMMAND_MODULES, build_parser, command_module

    for module in COMMAND_MODULES:
        parser = build_parser((module,))
        registered = next(a for a in parser._actions if a.dest == "command").choices  # type: ignore[attr-defined]
        assert {command_module(c) for c in registered} == {module}
    code = (
        "import sys; from visograsp_bt.cli import main; "
        "main(['tree', 'show', 'trees/viso_grasp.yaml', '--provide', 'view_center', "
        "'--provide', 'target_label']); "
        "print('pybullet' in sys.modules, file=sys.stderr)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "Tree 'viso_grasp'" in done.stdout and done.stderr.strip() == "False"  # no pybullet: no banner
    quiet = subprocess.run(
        [sys.executable, "-c", "import drivers.pybullet.world"], capture_output=True, text=True, timeout=120
    )
    assert quiet.stdout == "" and quiet.stderr == ""


def test_a_reader_that_closes_the_pipe_gets_no_traceback() -> None:
    """`visograsp ... | head`: a closed pipe ends the command quietly with 141 (128 + SIGPIPE)."""
    import os
    import subprocess
    import sys

    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before anything is printed: every write meets EPIPE
    code = "import sys; from visograsp_bt.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", code, "tree", "show", "trees/viso_grasp.yaml", "--json"]
    try:
        done = subprocess.run(
            cmd, stdout=write_end, stderr=subprocess.PIPE, cwd=Path(__file__).parents[1], timeout=120
        )
    finally:
        os.close(write_end)
    err = done.stderr.decode()
    assert done.returncode == 141, err
    assert "Traceback" not in err
