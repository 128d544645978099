"""benchmarks.kind_table: per-kind tallies of bench folders, one column per (suite, profile, tree)."""

from __future__ import annotations

import json
from pathlib import Path

from benchmarks.kind_table import markdown, read_folder


def _folder(
    tmp: Path, name: str, commit: str, profile: str, trials: list[tuple[str, str, bool, int]]
) -> Path:
    d = tmp / name
    d.mkdir()
    trees = sorted({t for _, t, _, _ in trials})
    settings = {
        "suite": "occluded-dev",
        "perception_profile": profile,
        "trees": [f"/x/trees/{t}.yaml" for t in trees],
    }
    (d / "bench.json").write_text(json.dumps({"settings": settings, "sessions": []}))
    (d / "table.md").write_text(f"# Bench results\n\n- date: today\n- commit: {commit}\n")
    rows = [
        {"scene": s, "tree": f"/x/trees/{t}.yaml", "final_success": ok, "grasp_attempts": ga}
        for s, t, ok, ga in trials
    ]
    (d / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return d


def test_cells_count_held_trials_and_attempts_of_the_held_ones(tmp_path: Path) -> None:
    a = _folder(
        tmp_path,
        "a",
        "abc1234",
        "ideal",
        [
            ("occluded-inside-0", "viso_grasp", True, 2),
            ("occluded-inside-1", "viso_grasp", False, 5),
            ("occluded-behind-0", "viso_grasp", True, 1),
            ("occluded-inside-0", "no_fusion", False, 3),
            ("paper-1-wooden-block", "viso_grasp", True, 1),  # not an occlusion scene: not counted
        ],
    )
    columns = read_folder(a)
    assert [c.tree for c in columns] == ["no_fusion", "viso_grasp"]
    viso = columns[1]
    assert viso.cells["inside"].text() == "1/2, 2.0"
    assert viso.cells["all"].text() == "2/3, 1.5"
    assert columns[0].cells["inside"].text() == "0/1, –"
    table = markdown(columns)
    assert "| inside | 0/1, – | 1/2, 2.0 |" in table
    assert "| behind |  | 1/1, 1.0 |" in table
    assert "commit abc1234" in table


def test_columns_of_different_commits_say_so(tmp_path: Path) -> None:
    a = _folder(tmp_path, "a", "aaaaaaa", "ideal", [("occluded-under-0", "viso_grasp", True, 1)])
    b = _folder(tmp_path, "b", "bbbbbbb", "realistic", [("occluded-under-0", "viso_grasp", False, 4)])
    table = markdown(read_folder(a) + read_folder(b))
    assert "viso_grasp, occluded-dev, ideal (aaaaaaa)" in table
    assert "viso_grasp, occluded-dev, realistic (bbbbbbb)" in table
    assert "commits differ per column" in table
