"""A bench folder's report: ``table.md`` (Tables I and II, ours beside the paper's) and ``summary.png``.

``summary.png`` has bar charts of FS/N and GSR per scene and tree and a Table II panel.

Reads ``bench.json`` and ``trials.jsonl`` (:mod:`visograsp_bt.executive.bench`); the metrics are
:mod:`visograsp_bt.executive.metrics`, the paper's figures :mod:`visograsp_bt.executive.paper_figures`.
"""

from __future__ import annotations

import platform
import subprocess
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from visograsp_bt import REPO_ROOT
from visograsp_bt.executive.bench_folder import (
    load_settings,
    read_trials,
    row_key,
    scene_keys,
    total_wall_time_s,
    tree_names,
)
from visograsp_bt.executive.metrics import SceneMetrics, TreeMetrics, scene_metrics, tree_metrics
from visograsp_bt.executive.paper_figures import PAPER_TRIALS, paper_method_for_tree, paper_scene_index
from visograsp_bt.executive.runner import EndReason
from visograsp_bt.scenes.occluded import OCCLUDED_KINDS, OCCLUDED_PREFIX

TABLE_FILE = "table.md"
SUMMARY_FILE = "summary.png"
DASH = "–"
"""Shown for an undefined value (no successful trial, no grasp attempt, no paper figure)."""

PAPER_SUITE = "paper"
RANDOM_SUITES = ("random-pile", "random-packed")
CUSTOM_SUITE = "custom"

FIGURE_DPI = 110
PLOT_TOP_PERCENT = 122.0
"""Upper y limit of the percent charts: room for the legend above 100 %."""
BAR_GROUP_WIDTH = 0.8
"""Share of a scene's slot the bars of all trees take."""


@dataclass(frozen=True)
class Cell:
    """Table I: one (scene, tree) cell, ours and the paper's (None where the paper has none)."""

    scene: str
    tree: str
    ours: SceneMetrics
    paper: SceneMetrics | None


@dataclass(frozen=True)
class Row:
    """Table II: one tree over one scene suite, ours and the paper's (paper suite only)."""

    suite: str
    tree: str
    ours: TreeMetrics
    paper: TreeMetrics | None


@dataclass(frozen=True)
class Repeats:
    """Per tree: trials in which a failed grasp attempt repeated the one before it (the same object,
    region and side: ``result.json``'s ``repeated_failures``, #13's "never the same failing thing").
    """

    tree: str
    trials: int
    with_repeat: int
    repeats: int


@dataclass(frozen=True)
class MotionStops:
    """Per tree: grasp attempts that a motion error ended (a protective stop, an unreachable pose, a phase
    timeout), by the grasp primitive's phase and error, as the robot reported them (the ``robot`` entry
    of each attempt in result.json); most frequent first.
    """

    tree: str
    attempts: int
    by_cause: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class BenchTables:
    """Everything the report shows."""

    cells: list[Cell]
    rows: list[Row]
    repeats: list[Repeats]
    motion_stops: list[MotionStops]
    finished: int
    total: int
    failed: int
    wall_time_s: float
    settings: dict[str, Any]


def suite_of(scene: str) -> str:
    """The suite of a bench scene: paper, random-pile, random-packed, occluded-KIND or custom."""
    if paper_scene_index(scene) is not None:
        return PAPER_SUITE
    kind = scene.split("-")[1] if scene.startswith(OCCLUDED_PREFIX + "-") and scene.count("-") == 2 else ""
    if kind in OCCLUDED_KINDS:
        return f"{OCCLUDED_PREFIX}-{kind}"
    return next((s for s in RANDOM_SUITES if scene.startswith(s + "-")), CUSTOM_SUITE)


def paper_cell(scene: str, tree: str) -> SceneMetrics | None:
    """The paper's Table I figures for a paper scene and a tree reproducing one of its methods."""
    index, method = paper_scene_index(scene), paper_method_for_tree(tree)
    if index is None or method is None or index not in method[1].scenes:
        return None
    c = method[1].scenes[index]
    return SceneMetrics(PAPER_TRIALS, c.final_success, c.grasp_attempts, c.grasp_success_rate)


def paper_row(tree: str, cells: Sequence[Cell]) -> TreeMetrics | None:
    """The paper's figures to set beside a tree's Table II row over the paper scenes ``cells``.

    Table II itself when the cells cover all of the paper's scenes; otherwise the means of the paper's
    Table I over the same scenes (:func:`tree_metrics`), so that a partial bench compares like with like.
    """
    method = paper_method_for_tree(tree)
    if method is None:
        return None
    papers = [c.paper for c in cells if c.paper is not None]
    if len(papers) < len(method[1].scenes):
        return tree_metrics(papers) if papers else None
    avg = method[1].average
    return TreeMetrics(len(method[1].scenes), avg.afsr, avg.aga, avg.agsr)


def bench_tables(directory: Path) -> BenchTables:
    """Tables I and II of the bench in ``directory``, trees and scenes in the bench's order."""
    settings = load_settings(directory)
    rows = read_trials(directory)
    by_cell: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        tree, scene, _ = row_key(row)
        by_cell.setdefault((tree, scene), []).append(row)
    trees, scenes = tree_names(settings.trees), scene_keys(settings.scenes)
    cells = [
        Cell(scene, tree, scene_metrics(by_cell[(tree, scene)]), paper_cell(scene, tree))
        for scene in scenes
        for tree in trees
        if (tree, scene) in by_cell
    ]
    suites = list(dict.fromkeys(suite_of(c.scene) for c in cells))
    table_two = []
    for suite in suites:
        for tree in trees:
            mine = [c for c in cells if c.tree == tree and suite_of(c.scene) == suite]
            if mine:
                paper = paper_row(tree, mine) if suite == PAPER_SUITE else None
                table_two.append(Row(suite, tree, tree_metrics([c.ours for c in mine]), paper))
    counts: dict[str, list[int]] = {}
    for row in rows:
        counts.setdefault(row_key(row)[0], []).append(int(row.get("repeated_failures") or 0))
    repeats = [
        Repeats(tree, len(c), sum(1 for n in c if n), sum(c)) for tree in trees if (c := counts.get(tree))
    ]
    return BenchTables(
        cells=cells,
        rows=table_two,
        repeats=repeats,
        motion_stops=motion_stops(rows, trees),
        finished=len(rows),
        total=len(trees) * len(scenes) * settings.trials,
        failed=sum(1 for r in rows if r.get("end_reason") == EndReason.EXCEPTION.value),
        wall_time_s=total_wall_time_s(directory),
        settings=settings.to_dict(),
    )


def _fmt(value: float | None, digits: int) -> str:
    return DASH if value is None else f"{value:.{digits}f}"


def _fs(m: SceneMetrics | None) -> str:
    return DASH if m is None else f"{m.final_success}/{m.trials}"


def _tree_values(m: TreeMetrics | None) -> tuple[float | None, float | None, float | None]:
    return (None, None, None) if m is None else (m.afsr, m.aga, m.agsr)


def table_one_markdown(tables: BenchTables) -> str:
    """Table I: per scene and tree, FS/N, #GA and GSR, with the paper's real-robot figures."""
    lines = [
        "| Scene | Tree | FS | #GA | GSR (%) | paper FS | paper #GA | paper GSR (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in tables.cells:
        cols = [_fs(c.ours), _fmt(c.ours.grasp_attempts, 1), _fmt(c.ours.grasp_success_rate, 1), _fs(c.paper)]
        if c.paper is None:
            cols += [DASH, DASH]
        else:
            cols += [_fmt(c.paper.grasp_attempts, 1), _fmt(c.paper.grasp_success_rate, 1)]
        lines.append(f"| {c.scene} | {c.tree} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def table_two_markdown(tables: BenchTables) -> str:
    """Table II: per scene suite and tree, AFSR, #AGA and AGSR, with the paper's real-robot figures."""
    lines = [
        "| Scenes | Tree | AFSR (%) | #AGA | AGSR (%) | paper AFSR (%) | paper #AGA | paper AGSR (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in tables.rows:
        cols = [_fmt(v, 2) for v in (*_tree_values(r.ours), *_tree_values(r.paper))]
        lines.append(f"| {r.suite} ({r.ours.scenes}) | {r.tree} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def motion_stops(rows: list[dict[str, Any]], trees: list[str]) -> list[MotionStops]:
    """Per tree, the attempts of ``rows`` (trial results) that ended with a motion error, by cause."""
    attempts: dict[str, int] = {}
    causes: dict[str, Counter[str]] = {}
    for row in rows:
        tree = row_key(row)[0]
        for event in row.get("events", []):
            if event.get("kind") != "grasp_attempt":
                continue
            attempts[tree] = attempts.get(tree, 0) + 1
            robot = event.get("robot") or {}
            if robot.get("error", "none") != "none":
                causes.setdefault(tree, Counter())[f"{robot.get('phase')}: {robot['error']}"] += 1
    return [
        MotionStops(tree, attempts[tree], tuple(causes.get(tree, Counter()).most_common()))
        for tree in trees
        if tree in attempts
    ]


def motion_stops_markdown(tables: BenchTables) -> str:
    """Per tree: the grasp attempts a motion error ended, and in which phase with which error."""
    lines = ["| Tree | attempts | ended by a motion error | phase: error (count) |", "|---|---|---|---|"]
    for m in tables.motion_stops:
        stopped = sum(n for _, n in m.by_cause)
        detail = ", ".join(f"{cause} ({n})" for cause, n in m.by_cause) or DASH
        lines.append(f"| {m.tree} | {m.attempts} | {stopped} | {detail} |")
    return "\n".join(lines)


def repeats_markdown(tables: BenchTables) -> str:
    """Per tree: the trials that repeated a failed grasp attempt, and the repeats in all."""
    lines = ["| Tree | trials with a repeated failed attempt | repeats |", "|---|---|---|"]
    lines += [f"| {r.tree} | {r.with_repeat}/{r.trials} | {r.repeats} |" for r in tables.repeats]
    return "\n".join(lines)


def git_commit() -> str:
    """``git rev-parse --short HEAD`` of the repository, or ``unknown``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def machine() -> str:
    """The machine in words: OS, CPU architecture, Python."""
    return f"{platform.platform()}, {platform.machine()}, Python {platform.python_version()}"


def conditions_line(settings: dict[str, Any]) -> str:
    """Suite, perception profile and trial arrangement of a bench (stated with every table)."""
    rearranged = "re-arranged for trials k > 0" if settings.get("rearrange") else "as written in every trial"
    depth = ", VGN depth noise" if settings.get("depth_noise") else ""
    return (
        f"suite: {settings.get('suite') or 'custom'}; perception profile: "
        f"{settings.get('perception_profile', 'ideal')}{depth}; scenes {rearranged}"
    )


def report_markdown(tables: BenchTables) -> str:
    """The whole ``table.md``."""
    s = tables.settings
    return "\n".join(
        [
            "# Bench results",
            "",
            f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
            f"- commit: {git_commit()}",
            f"- machine: {machine()}",
            f"- trials: {tables.finished} of {tables.total} finished ({tables.failed} failed with an error), "
            f"{s['trials']} per scene and tree, seed {s['seed']}, sim-time budget {s['max_sim_time_s']:g} s",
            f"- total wall time: {tables.wall_time_s:.0f} s",
            f"- {conditions_line(s)}",
            "",
            "FS: trials whose target was finally grasped; #GA: mean grasp attempts of the successful trials "
            f"({DASH} when none); GSR: successful grasps of any object / all grasp attempts. "
            "AFSR, #AGA, AGSR: "
            "means over the scenes (#AGA and AGSR over the scenes where #GA and GSR are defined). "
            "Paper: real robot, Table I and II of §V (its #GA counts every attempt of the five trials); "
            "on a bench of fewer than its 8 scenes, the paper's Table II figures are the means of its "
            "Table I over the same scenes.",
            "",
            "## Table I: per scene and tree",
            "",
            table_one_markdown(tables),
            "",
            "## Table II: per tree",
            "",
            table_two_markdown(tables),
            "",
            "## Repeated failures",
            "",
            "A repeat: a failed grasp attempt on the same object, in the same region (2 cm) and from the "
            "same side (30 deg) as the failed attempt just before it (`repeated_failures` of each "
            "trial's result.json; cycle-level repeats: `python -m benchmarks.cycle_repeats DIR`).",
            "",
            repeats_markdown(tables),
            "",
            "## Attempts a motion error ended",
            "",
            "As the robot reported them (the grasp primitive's phase and motion error, e.g. a protective "
            "stop on the way to the hover pose): a path blocked by the arm, not a grasp that slipped.",
            "",
            motion_stops_markdown(tables),
            "",
            f"![summary]({SUMMARY_FILE})",
            "",
        ]
    )


def plot_summary(tables: BenchTables, path: Path) -> None:
    """``summary.png``: FS/N and GSR per scene and tree (paper values as black markers), Table II panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = list(dict.fromkeys(c.scene for c in tables.cells))
    trees = list(dict.fromkeys(c.tree for c in tables.cells))
    fig, axes = plt.subplots(3, 1, figsize=(max(8.0, 1.1 * len(scenes) + 3.0), 11.0))
    metrics = (("FS / N (%)", lambda m: m.final_success_rate), ("GSR (%)", lambda m: m.grasp_success_rate))
    width = BAR_GROUP_WIDTH / max(1, len(trees))
    for ax, (label, value) in zip(axes[:2], metrics, strict=True):
        for i, tree in enumerate(trees):
            by_scene = {c.scene: c for c in tables.cells if c.tree == tree}
            xs = [j + (i - (len(trees) - 1) / 2) * width for j, s in enumerate(scenes) if s in by_scene]
            cells = [by_scene[s] for s in scenes if s in by_scene]
            ax.bar(xs, [value(c.ours) or 0.0 for c in cells], width, label=tree)
            paper = [(x, value(c.paper)) for x, c in zip(xs, cells, strict=True) if c.paper is not None]
            if paper:
                marker_label = "paper (real robot)" if i == 0 else None
                ax.scatter(
                    [x for x, _ in paper],
                    [v for _, v in paper],
                    color="black",
                    marker="_",
                    s=120,
                    zorder=3,
                    label=marker_label,
                )
        ax.set_ylabel(label)
        ax.set_ylim(0, PLOT_TOP_PERCENT)
        ax.set_yticks(range(0, 101, 20))
        ax.set_xticks(range(len(scenes)), scenes, rotation=20, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    if trees:
        axes[0].legend(fontsize=8, ncols=len(trees) + 1, loc="upper left")
    axes[0].set_title("Table I in simulation (black: paper, real robot)")
    _table_two_panel(axes[2], tables.rows)
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)


def _table_two_panel(ax: Any, rows: Sequence[Row]) -> None:
    ax.axis("off")
    ax.set_title("Table II (paper's real-robot figures in brackets)")
    if not rows:
        return

    def both(mine: float | None, paper: float | None, digits: int) -> str:
        text = _fmt(mine, digits)
        return text if paper is None else f"{text} ({paper:.{digits}f})"

    digits = (1, 2, 1)
    body = [
        [f"{r.suite} ({r.ours.scenes})", r.tree]
        + [both(m, p, d) for m, p, d in zip(_tree_values(r.ours), _tree_values(r.paper), digits, strict=True)]
        for r in rows
    ]
    table = ax.table(
        cellText=body, colLabels=["Scenes", "Tree", "AFSR (%)", "#AGA", "AGSR (%)"], loc="center"
    )
    table.scale(1.0, 1.4)


def write_report(directory: Path) -> BenchTables:
    """Write ``DIR/table.md`` and ``DIR/summary.png``; return the tables."""
    tables = bench_tables(directory)
    (directory / TABLE_FILE).write_text(report_markdown(tables), encoding="utf-8")
    plot_summary(tables, directory / SUMMARY_FILE)
    return tables
