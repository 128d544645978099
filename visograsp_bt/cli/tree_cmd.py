"""``visograsp tree show FILE [--set k=v ...] [--dot out.svg] [--json]`` and
``visograsp tree types [TYPE ...]``.
"""

from __future__ import annotations

import argparse
import enum
import json
import math
import shutil
import sys
from pathlib import Path
from typing import Any

import py_trees

from visograsp_bt.cli.checks import check_output_file
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.loader import ERROR_DEFAULTS, LoadedTree, load_tree, parse_set_args
from visograsp_bt.executive.node_docs import describe_type
from visograsp_bt.executive.registry import default_registry
from visograsp_bt.executive.run_keys import PROVIDED_KEYS

GRAPHVIZ = "dot"

DOT_SUFFIXES = (".svg", ".png", ".pdf", ".dot")
"""Formats ``tree show --dot`` writes (by suffix; ``.dot`` is the graphviz source)."""


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``tree show``."""
    parser = subparsers.add_parser("tree", help="inspect tree files")
    sub = parser.add_subparsers(dest="tree_command", metavar="ACTION")
    sub.required = True
    show = sub.add_parser(
        "show", help="validate a tree file and print it, its parameters and blackboard keys"
    )
    show.add_argument("file", type=Path, help="tree file (YAML, see trees/FORMAT.md)")
    show.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a shared parameter (repeatable)",
    )
    show.add_argument(
        "--provide",
        action="append",
        default=[],
        metavar="KEY",
        help="another blackboard key the caller writes before the first tick (repeatable; the keys "
        "'visograsp run' provides are always known)",
    )
    show.add_argument(
        "--json", action="store_true", help="print the nodes as JSON (path, type, parameters, ports)"
    )
    show.add_argument("--dot", type=Path, metavar="OUT", help="also draw the tree (svg/png/pdf by suffix)")
    show.set_defaults(func=show_tree)
    types = sub.add_parser("types", help="list the node types a tree file may use, with parameters and ports")
    types.add_argument("names", nargs="*", metavar="TYPE", help="only these types (default: all)")
    types.set_defaults(func=list_types)


def show_tree(args: argparse.Namespace) -> int:
    """Print the validated tree; exit code 2 on a bad file."""
    try:
        if args.dot is not None:
            check_output_file("--dot", args.dot, DOT_SUFFIXES)
        tree = load_tree(
            args.file, overrides=parse_set_args(args.overrides), provided_keys=[*PROVIDED_KEYS, *args.provide]
        )
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(nodes_json(tree), indent=2))
        return 0
    print(describe(tree))
    if args.dot is not None:
        print(write_dot(tree, args.dot))
    return 0


def list_types(args: argparse.Namespace) -> int:
    """Print the reference of registered types; exit code 2 for an unknown name."""
    registry = default_registry()
    names = args.names or registry.names()
    for name in names:
        node_type = registry.get(name)
        if node_type is None:
            close = registry.suggest(name)
            hint = f"; did you mean {' or '.join(close)}?" if close else ""
            print(f"visograsp: unknown node type '{name}'{hint}", file=sys.stderr)
            return 2
        print(describe_type(node_type) + "\n")
    return 0


def describe(tree: LoadedTree) -> str:
    """The text ``tree show`` prints."""
    lines = [f"Tree '{tree.name}' ({tree.path})"]
    if tree.description:
        lines += ["", *("  " + d for d in tree.description.splitlines())]
    lines += ["", py_trees.display.unicode_tree(tree.root).rstrip(), "", "Parameters:"]
    for name, value in tree.parameters.items():
        note = "" if value == tree.defaults[name] else f"  (default {tree.defaults[name]!r})"
        lines.append(f"  {name} = {value!r}{note}")
    if not tree.parameters:
        lines.append("  (none)")
    lines += ["", "Initial blackboard:"]
    lines += [f"  {k} = {v!r}" for k, v in tree.initial_blackboard.items()]
    lines += ["", "Leaves (reads / writes: port -> key; error ports shown only when remapped):"]
    for leaf in tree.leaves:
        lines.append(f"  {leaf.path}  [{leaf.type}]  {leaf.where}")
        params = ", ".join(f"{k}={v!r}" for k, v in vars(leaf.params).items())
        if params:
            lines.append(f"      params: {params}")
        if leaf.reads:
            lines.append("      reads:  " + ", ".join(_arrow(p, k) for p, k in leaf.reads.items()))
        writes = {p: k for p, k in leaf.writes.items() if p not in ERROR_DEFAULTS or p != k}
        if writes:
            lines.append("      writes: " + ", ".join(_arrow(p, k) for p, k in writes.items()))
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    """Parameter values as JSON: tuples as lists, enums by name, non-finite floats as text."""
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


def nodes_json(tree: LoadedTree) -> dict[str, Any]:
    """What ``tree show --json`` prints: the tree's name, parameters and every node in tree order with
    its path, type, parameters and (leaves) ports as ``port -> blackboard key``.
    """
    leaves = {leaf.path: leaf for leaf in tree.leaves}
    nodes = []
    for path, type_name in tree.node_types.items():
        params = tree.node_params.get(path)
        node: dict[str, Any] = {
            "path": path,
            "type": type_name,
            "parameters": {k: _jsonable(v) for k, v in (vars(params) if params is not None else {}).items()},
        }
        leaf = leaves.get(path)
        if leaf is not None:
            node["ports"] = {"inputs": dict(leaf.reads), "outputs": dict(leaf.writes)}
            node["where"] = str(leaf.where)
        nodes.append(node)
    return {
        "tree": tree.name,
        "file": str(tree.path),
        "parameters": {k: _jsonable(v) for k, v in tree.parameters.items()},
        "blackboard": {k: _jsonable(v) for k, v in tree.initial_blackboard.items()},
        "nodes": nodes,
    }


def _arrow(port: str, key: str) -> str:
    return port if port == key else f"{port} -> {key}"


def write_dot(tree: LoadedTree, out: Path) -> str:
    """Render the tree with graphviz, or write the ``.dot`` source when ``dot`` is not installed."""
    graph = py_trees.display.dot_tree(tree.root)
    if shutil.which(GRAPHVIZ) is None:
        source = out.with_suffix(".dot")
        source.write_text(graph.to_string(), encoding="utf-8")
        return f"graphviz '{GRAPHVIZ}' not found: wrote {source} (render with: dot -Tsvg {source} -o {out})"
    graph.write(str(out), format=out.suffix.lstrip(".") or "svg")
    return f"wrote {out}"
