"""``visograsp tree show FILE [--set k=v ...] [--dot out.svg]`` and ``visograsp tree types [TYPE ...]``."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import py_trees

from visograsp_bt.cli.checks import check_output_file
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.loader import ERROR_DEFAULTS, LoadedTree, load_tree, parse_set_args
from visograsp_bt.executive.node_docs import describe_type
from visograsp_bt.executive.registry import default_registry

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
        help="blackboard key the caller writes before the first tick (repeatable)",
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
        tree = load_tree(args.file, overrides=parse_set_args(args.overrides), provided_keys=args.provide)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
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
