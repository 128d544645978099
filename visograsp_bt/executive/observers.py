"""Pluggable run observers (BehaviorTree.CPP's ``StatusChangeLogger``/``TreeObserver``).

The runner computes a :class:`TickInfo` once per tick (statuses, changes, keys written) right after the
tree's tick and hands it to every observer, in order. Observers never change the tree or the world.
``TickLogger`` writes ``ticks.jsonl``; ``TransitionCounter`` counts status transitions for tests.
"""

from __future__ import annotations

import dataclasses
import enum
import json
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.loader import PATH_SEPARATOR

SUMMARY_ITEMS = 3
"""How many leading items of an array or list a summary shows."""

SUMMARY_STR_CHARS = 80
"""Longest string kept in a summary."""

SUMMARY_DEPTH = 2
"""How deep containers and dataclasses are summarised."""

TICKS_FILE = "ticks.jsonl"


@dataclass(frozen=True)
class NodeRecord:
    """A node of the tree as the logs name it."""

    path: str
    type: str
    depth: int
    node: Behaviour


def index_nodes(root: Behaviour, types: Mapping[str, str] | None = None) -> list[NodeRecord]:
    """Every node in depth-first order with its ``/``-joined name path.

    Args:
        root: the tree's root.
        types: path -> type name to report (the tree file's names); the py_trees class name otherwise.
    """
    out: list[NodeRecord] = []
    types = types or {}

    def visit(node: Behaviour, prefix: str, depth: int) -> None:
        path = f"{prefix}{PATH_SEPARATOR}{node.name}" if prefix else node.name
        out.append(NodeRecord(path, types.get(path, type(node).__name__), depth, node))
        for child in node.children:
            visit(child, path, depth + 1)

    visit(root, "", 0)
    return out


@dataclass(frozen=True)
class StatusChange:
    """A node whose status changed during a tick."""

    path: str
    previous: Status
    status: Status
    feedback: str


@dataclass(frozen=True)
class TickInfo:
    """What happened in one tick.

    Attributes:
        tick: 1-based tick number.
        sim_time_s: run time at which the tree was ticked (s).
        wall_ms: wall time of the tree's tick (ms), observers excluded.
        root_status: status of the root after the tick.
        tip: path of the tree's tip (deepest running/finished node), or "".
        nodes: the tree's nodes (same order every tick).
        statuses: path -> status after the tick.
        changes: nodes whose status changed, in tree order.
        written: blackboard key (no leading '/') -> value, for keys written during the tick.
        blackboard: key -> value of the whole blackboard after the tick (read-only view).
    """

    tick: int
    sim_time_s: float
    wall_ms: float
    root_status: Status
    tip: str
    nodes: tuple[NodeRecord, ...]
    statuses: Mapping[str, Status]
    changes: tuple[StatusChange, ...]
    written: Mapping[str, Any]
    blackboard: Mapping[str, Any]


class Observer(Protocol):
    """Receives every tick of a run; ``close`` is called exactly once, also after errors."""

    def on_tick(self, info: TickInfo) -> None:
        """Handle one tick (must not block for long: its time is measured as observer overhead)."""
        ...

    def close(self) -> None:
        """Flush and release files."""
        ...


def summarise(value: Any, depth: int = SUMMARY_DEPTH) -> Any:
    """A short JSON-able summary of a blackboard value (arrays as shape/dtype/first values)."""
    if value is None or isinstance(value, bool | int | float):
        return _json_float(value) if isinstance(value, float) else value
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, str):
        return value if len(value) <= SUMMARY_STR_CHARS else value[:SUMMARY_STR_CHARS] + "..."
    if isinstance(value, np.generic):
        return summarise(value.item(), depth)
    if isinstance(value, np.ndarray):
        flat = value.reshape(-1)[:SUMMARY_ITEMS]
        return {
            "shape": list(value.shape),
            "dtype": str(value.dtype),
            "first": [summarise(v) for v in flat.tolist()],
        }
    if depth <= 0:
        return f"<{type(value).__name__}>"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: summarise(getattr(value, f.name), depth - 1) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, **fields}
    if isinstance(value, Mapping):
        items = list(value.items())
        out = {str(k): summarise(v, depth - 1) for k, v in items[:SUMMARY_ITEMS]}
        return {"len": len(items), "first": out} if len(items) > SUMMARY_ITEMS else out
    if isinstance(value, list | tuple | set | frozenset):
        seq = list(value)
        return {"len": len(seq), "first": [summarise(v, depth - 1) for v in seq[:SUMMARY_ITEMS]]}
    if hasattr(value, "__len__"):
        return {"type": type(value).__name__, "len": len(value)}
    return f"<{type(value).__name__}>"


def _json_float(x: float) -> float | str:
    return x if np.isfinite(x) else str(x)


class TickLogger:
    """Writes ``DIR/ticks.jsonl``: a header line with the tree's nodes, then one line per tick.

    Header: ``{"header": {"tree": NAME, "nodes": [{"path", "type", "depth"}, ...]}}``.
    Tick line: ``{"tick", "t_s", "wall_ms", "status", "tip", "changes": [{"path", "from", "to",
    "feedback"}], "written": {key: summary}}``.

    Args:
        directory: run folder (created if needed).
        tree_name: name written in the header.
    """

    def __init__(self, directory: Path | str, tree_name: str = "") -> None:
        self.path = Path(directory) / TICKS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tree_name = tree_name
        self._file: IO[str] | None = self.path.open("w", encoding="utf-8")
        self._header_written = False

    def on_tick(self, info: TickInfo) -> None:
        """Append the tick's line (the header first, on the first tick)."""
        if self._file is None:
            return
        if not self._header_written:
            nodes = [{"path": n.path, "type": n.type, "depth": n.depth} for n in info.nodes]
            self._file.write(json.dumps({"header": {"tree": self.tree_name, "nodes": nodes}}) + "\n")
            self._header_written = True
        line = {
            "tick": info.tick,
            "t_s": round(info.sim_time_s, 6),
            "wall_ms": round(info.wall_ms, 3),
            "status": info.root_status.name,
            "tip": info.tip,
            "changes": [
                {"path": c.path, "from": c.previous.name, "to": c.status.name, "feedback": c.feedback}
                for c in info.changes
            ],
            "written": {k: summarise(v) for k, v in info.written.items()},
        }
        self._file.write(json.dumps(line) + "\n")
        self._file.flush()  # a killed run keeps every tick it logged

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None


class TransitionCounter:
    """Counts each node's status transitions (BehaviorTree.CPP's ``TreeObserver``), for tests."""

    def __init__(self) -> None:
        self.transitions: Counter[tuple[str, Status, Status]] = Counter()
        self.ticks = 0
        self.closed = False

    def on_tick(self, info: TickInfo) -> None:
        """Count the tick's changes."""
        self.ticks += 1
        for change in info.changes:
            self.transitions[(change.path, change.previous, change.status)] += 1

    def count(self, path: str, status: Status) -> int:
        """How many times the node at ``path`` entered ``status``."""
        return sum(n for (p, _, s), n in self.transitions.items() if p == path and s == status)

    def close(self) -> None:
        """Mark closed (tests check that the runner closes observers)."""
        self.closed = True


@dataclass(frozen=True)
class ReplayedTick:
    """The tree's state at one tick, reconstructed from ``ticks.jsonl``.

    Attributes:
        tick: the tick number.
        line: the tick's own log line.
        nodes: header entries (path, type, depth) in tree order.
        statuses: path -> status name after that tick.
        feedback: path -> feedback message at the node's latest change.
        last_tick: the last tick in the log.
        cut_line: the file's last line was cut short (a killed run) and was skipped.
    """

    tick: int
    line: dict[str, Any]
    nodes: list[dict[str, Any]]
    statuses: dict[str, str]
    feedback: dict[str, str]
    last_tick: int
    cut_line: bool = False


def replay_ticks(path: Path | str, tick: int | None = None) -> ReplayedTick:
    """Apply the status changes of ``ticks.jsonl`` up to ``tick`` (the last tick when None).

    Raises:
        UserInputError: missing or malformed file, or a tick outside the log.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise UserInputError(f"{p}: cannot read ({exc.strerror})") from exc
    lines = [line for line in lines if line.strip()]
    cut = False
    records = []
    for number, text in enumerate(lines, start=1):
        try:
            records.append(json.loads(text))
        except json.JSONDecodeError as exc:
            if number == len(lines) and number > 1:  # a killed run: its last line half written
                cut = True
                break
            raise UserInputError(f"{p}:{number}: not a tick log ({exc.msg})") from exc
    if not records or "header" not in records[0]:
        raise UserInputError(f"{p}: no header line; not written by TickLogger?")
    nodes = records[0]["header"]["nodes"]
    ticks = records[1:]
    if not ticks:
        raise UserInputError(f"{p}: the run has no ticks")
    last = int(ticks[-1]["tick"])
    wanted = last if tick is None else tick
    if not 1 <= wanted <= last:
        raise UserInputError(f"{p}: tick {wanted} is outside the run (ticks 1..{last})")
    statuses = {n["path"]: Status.INVALID.name for n in nodes}
    feedback = {n["path"]: "" for n in nodes}
    line: dict[str, Any] = {}
    for line in ticks:
        for change in line["changes"]:
            statuses[change["path"]] = change["to"]
            feedback[change["path"]] = change["feedback"]
        if line["tick"] == wanted:
            break
    return ReplayedTick(wanted, line, nodes, statuses, feedback, last, cut)
