"""Tree files that would hang, exhaust memory or overflow the stack are refused with a message (exit 2)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from visograsp_bt.cli import main
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.tree_file import MAX_NESTING, TreeFileError

GOOD_ROOT = (
    "root:\n  Sequence:\n    name: Main\n    children:\n      - WaitSimTime: {name: Done, duration_s: 0.1}\n"
)

BOMB = (
    "parameters:\n"
    '  a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x"]\n'
    "  b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
    "  c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\n"
    "  d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
    "  e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\n"
    "  f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
    "  g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]\n"
    "  h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]\n"
    "  i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]\n" + GOOD_ROOT
)


def _write(tmp_path: Path, text: str | bytes, name: str = "t.yaml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def test_an_alias_bomb_is_refused_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, BOMB)
    t0 = time.monotonic()
    assert main(["tree", "show", str(path)]) == 2
    assert time.monotonic() - t0 < 5.0
    err = capsys.readouterr().err
    assert f"{path}:3:" in err and "alias '*a' is not allowed" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "text",
    [
        "parameters:\n  loop: &loop [1, *loop]\n" + GOOD_ROOT,  # an anchor that contains itself
        "blackboard:\n  base: &base {x: 1}\n  more: {<<: *base, y: 2}\n" + GOOD_ROOT,  # merge key
        "subtrees:\n  S: &s {WaitSimTime: {name: A, duration_s: 0.1}}\n"
        "root:\n  Sequence:\n    name: M\n    children: [*s, *s]\n",  # aliased nodes
    ],
)
def test_every_alias_is_refused(tmp_path: Path, text: str) -> None:
    with pytest.raises(TreeFileError, match="alias .* is not allowed"):
        load_tree(_write(tmp_path, text))


def _nested_decorators(count: int) -> str:
    lines = ["root:"]
    indent = "  "
    for i in range(count):
        lines += [f"{indent}Inverter:", f"{indent}  name: N{i}", f"{indent}  child:"]
        indent += "    "
    lines.append(f"{indent}WaitSimTime: {{name: Leaf, duration_s: 0.1}}")
    return "\n".join(lines) + "\n"


def test_deep_nesting_is_refused_without_recursion_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, _nested_decorators(3000))
    assert main(["tree", "show", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"nested deeper than {MAX_NESTING} levels" in err and "RecursionError" not in err
    flow = _write(tmp_path, "parameters:\n  x: " + "[" * 5000 + "]" * 5000 + "\n" + GOOD_ROOT, "flow.yaml")
    with pytest.raises(TreeFileError, match="nested deeper"):
        load_tree(flow)


def test_nesting_within_the_bound_still_loads(tmp_path: Path) -> None:
    tree = load_tree(_write(tmp_path, _nested_decorators(MAX_NESTING // 2 - 2)))
    assert tree.root.name == "N0"


def test_a_non_utf8_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, GOOD_ROOT.encode() + b"# caf\xe9\n")
    assert main(["tree", "show", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: not a UTF-8 text file (byte 0xe9" in err
