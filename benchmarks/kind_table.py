"""Per-kind results of several occlusion-suite bench folders in one Markdown table (prints it).

Run from the repository root: ``.venv/bin/python -m benchmarks.kind_table DIR [DIR ...]``. Each DIR is a
``visograsp bench`` folder (``trials.jsonl``, ``bench.json``, ``table.md``). Rows are the scene kinds of
``occluded:KIND:SEED`` scenes plus "all"; there is one column per (suite, perception profile, tree),
in the order the folders and their trees come. A cell reads ``held/trials, #GA`` (#GA: mean grasp
attempts of the trials that held the target, as Table I of ``table.md``). The header names each
column's commit (the ``commit:`` line of ``table.md``); columns of different commits are flagged with
the commit in the cell's header, so a table that mixes commits says so.
"""

from __future__ import annotations

import argparse
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from visograsp_bt.scenes.occluded import OCCLUDED_KINDS

SCENE_KIND = re.compile(r"^occluded-(?P<kind>[a-z]+)-\d+$")
"""Scene names of the occlusion suites: ``occluded-KIND-SEED``."""


@dataclass
class Cell:
    """Tallies of one (column, kind)."""

    trials: int = 0
    held: int = 0
    attempts_when_held: list[int] = field(default_factory=list)

    def add(self, held: bool, attempts: int) -> None:
        """Count one trial."""
        self.trials += 1
        if held:
            self.held += 1
            self.attempts_when_held.append(attempts)

    def text(self) -> str:
        """``held/trials, #GA`` (``–`` for #GA when nothing was held; empty without trials)."""
        if not self.trials:
            return ""
        ga = self.attempts_when_held
        mean = f"{sum(ga) / len(ga):.1f}" if ga else "–"
        return f"{self.held}/{self.trials}, {mean}"


@dataclass
class Column:
    """One (suite, profile, tree) of one bench folder."""

    suite: str
    profile: str
    tree: str
    commit: str
    cells: dict[str, Cell] = field(default_factory=dict)


def _commit(folder: Path) -> str:
    table = folder / "table.md"
    if table.is_file():
        for line in table.read_text().splitlines():
            if line.startswith("- commit:"):
                return line.split(":", 1)[1].strip()
    return "?"


def read_folder(folder: Path) -> list[Column]:
    """The columns of one bench folder (one per tree), tallied per kind from ``trials.jsonl``."""
    settings = json.loads((folder / "bench.json").read_text())["settings"]
    suite, profile, commit = (
        settings.get("suite") or "scenes",
        settings["perception_profile"],
        _commit(folder),
    )
    columns: dict[str, Column] = {}
    for tree in settings["trees"]:
        name = Path(tree).stem
        columns[name] = Column(suite, profile, name, commit)
    for line in (folder / "trials.jsonl").read_text().splitlines():
        if not line.strip():
            continue
        trial = json.loads(line)
        match = SCENE_KIND.match(trial["scene"])
        if match is None:
            continue
        column = columns[Path(trial["tree"]).stem]
        for key in (match["kind"], "all"):
            column.cells.setdefault(key, Cell()).add(
                bool(trial["final_success"]), int(trial["grasp_attempts"])
            )
    return list(columns.values())


def markdown(columns: list[Column]) -> str:
    """The table: kinds as rows, one column per (suite, profile, tree)."""
    commits = {c.commit for c in columns}
    head = [
        f"{c.tree}, {c.suite}, {c.profile}" + (f" ({c.commit})" if len(commits) > 1 else "") for c in columns
    ]
    lines = ["| kind | " + " | ".join(head) + " |", "|---|" + "---|" * len(columns)]
    for kind in (*OCCLUDED_KINDS, "all"):
        cells = [c.cells.get(kind, Cell()).text() for c in columns]
        if any(cells):
            label = f"**{kind}**" if kind == "all" else kind
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    note = f"commit {next(iter(commits))}" if len(commits) == 1 else "commits differ per column"
    return "\n".join(lines) + f"\n\nheld/trials, #GA of the trials that held the target; {note}.\n"


def main() -> None:
    """Print the table of the folders on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="visograsp bench output folders")
    args = parser.parse_args()
    columns = [c for folder in args.folders for c in read_folder(folder)]
    print(markdown(columns), end="")


if __name__ == "__main__":
    main()
