"""``visograsp logs show DIR [--tick N]``, ``logs summary FILE.mcap`` and ``logs recover IN OUT``.

All three read what a killed run leaves (no ``result.json``, a cut last line in ``ticks.jsonl``, a
``run.mcap`` without footer) and say so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.mcap_summary import recover_mcap, summarise_mcap
from visograsp_bt.executive.observers import TICKS_FILE, ReplayedTick, replay_ticks
from visograsp_bt.executive.recorder import MCAP_FILE
from visograsp_bt.executive.result import RESULT_FILE, RunResult

STATUS_MARK = {"SUCCESS": "✔", "FAILURE": "✕", "RUNNING": "*", "INVALID": "-"}
"""Status symbols, as in py_trees' unicode rendering."""

INDENT = "    "


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``logs show``, ``logs summary`` and ``logs recover``."""
    parser = subparsers.add_parser("logs", help="read run logs and recordings")
    sub = parser.add_subparsers(dest="logs_command", metavar="ACTION")
    sub.required = True
    show = sub.add_parser("show", help="a run's summary and the tree's statuses at a tick")
    show.add_argument("dir", type=Path, help="run folder (holds result.json and ticks.jsonl)")
    show.add_argument("--tick", type=int, help="tick to show (default: the last)")
    show.set_defaults(func=show_logs)
    summary = sub.add_parser("summary", help="topics, message counts and time range of an MCAP file")
    summary.add_argument("file", type=Path, help="run.mcap")
    summary.set_defaults(func=summary_mcap)
    recover = sub.add_parser(
        "recover", help="rewrite a recording that was not closed (killed run) with its summary and index"
    )
    recover.add_argument("input", type=Path, help="run.mcap without footer")
    recover.add_argument("output", type=Path, help="new MCAP file")
    recover.add_argument("--overwrite", action="store_true", help="replace OUTPUT if it exists")
    recover.set_defaults(func=recover_command)


def show_logs(args: argparse.Namespace) -> int:
    """Print the run summary and the tree at the tick; exit code 2 on bad input."""
    try:
        text = format_run(args.dir, args.tick)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


def format_run(directory: Path, tick: int | None) -> str:
    """Summary of ``result.json`` (when present) followed by the replayed tree."""
    if not directory.is_dir():
        raise UserInputError(f"{directory}: not a run folder")
    lines: list[str] = []
    if (directory / RESULT_FILE).is_file():
        r = RunResult.read(directory)
        outcome = "target held" if r.final_success else "target NOT held"
        lines += [
            f"Run {directory}: scene {r.scene}, tree {r.tree}, seed {r.seed}, target '{r.target}'",
            f"  {outcome}; grasps {r.grasp_successes}/{r.grasp_attempts} successful; views {r.views}; "
            f"camera path {r.camera_path_m:.2f} m; VLM calls {r.vlm_calls}",
            f"  aborted: {r.aborted}" + (f" ({r.abort_reason})" if r.abort_reason else ""),
            f"  {r.ticks} ticks, sim {r.sim_time_s:.1f} s, wall {r.wall_time_s:.1f} s, "
            f"median tick {r.median_tick_ms:.1f} ms; ended: {r.end_reason}",
            f"  events: {len(r.events)}",
        ]
    else:
        lines.append(f"Run {directory}: no {RESULT_FILE} (the run did not finish: killed, or still running)")
    if (directory / MCAP_FILE).is_file():
        lines.append(f"  {format_recording(directory / MCAP_FILE)}")
    state = replay_ticks(directory / TICKS_FILE, tick)
    if state.cut_line:
        lines.append(f"  {TICKS_FILE}: the last line was cut short (killed while writing) and is skipped")
    lines += ["", format_tick(state)]
    return "\n".join(lines)


def format_recording(path: Path) -> str:
    """One line on a run's recording (more when it was not closed)."""
    try:
        r = summarise_mcap(path)
    except UserInputError as exc:
        return f"{path.name}: {exc}"
    line = f"{path.name}: {r.message_count} messages, t = {r.start_s:.1f} .. {r.end_s:.1f} s"
    return line if r.complete else f"{line}\n  {r.note}"


def format_tick(state: ReplayedTick) -> str:
    """The tree at one tick as an indented list with status marks and feedback."""
    line = state.line
    lines = [
        f"Tick {state.tick} of {state.last_tick} (t = {line['t_s']:.1f} s, {line['wall_ms']:.1f} ms), "
        f"root {line['status']}, tip {line['tip'] or '-'}"
    ]
    for node in state.nodes:
        path = node["path"]
        name = path.rsplit("/", 1)[-1]
        status = state.statuses[path]
        feedback = state.feedback[path]
        suffix = f" -- {feedback}" if feedback and status != "INVALID" else ""
        lines.append(
            f"{INDENT * node['depth']}[{STATUS_MARK.get(status, '?')}] {name} ({node['type']}){suffix}"
        )
    if line.get("written"):
        lines += ["", "Blackboard keys written in this tick:"]
        lines += [f"  {k}: {v}" for k, v in line["written"].items()]
    return "\n".join(lines)


def summary_mcap(args: argparse.Namespace) -> int:
    """Print the MCAP summary; exit code 2 on an unreadable file."""
    try:
        summary = summarise_mcap(args.file)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    print(
        f"{args.file}: {summary.message_count} messages, t = {summary.start_s:.3f} .. {summary.end_s:.3f} s"
    )
    width = max((len(t.topic) for t in summary.topics), default=0)
    for t in summary.topics:
        print(f"  {t.topic:<{width}}  {t.count:6d}  {t.schema} ({t.encoding})")
    if not summary.complete:
        print(f"visograsp: {summary.note}", file=sys.stderr)
    return 0


def recover_command(args: argparse.Namespace) -> int:
    """Rewrite a footer-less recording; exit code 2 on an unreadable input or an existing output."""
    try:
        summary = recover_mcap(args.input, args.output, overwrite=args.overwrite)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    state = "was complete" if summary.complete else "had no footer"
    print(
        f"{args.output}: {summary.message_count} messages on {len(summary.topics)} topics, "
        f"t = {summary.start_s:.3f} .. {summary.end_s:.3f} s, with summary and index ({args.input} {state})"
    )
    return 0
