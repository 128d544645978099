"""Reference text of registered node types (``visograsp tree types``; nav2's ``nav2_tree_nodes.xml``).

Parameter descriptions are the attribute docstrings of each ``Params`` dataclass, read from the source.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import typing

from behaviours.base import ERROR_PORTS, Leaf, Port
from visograsp_bt.executive.param_types import type_label
from visograsp_bt.executive.registry import NodeKind, NodeType


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal after each field), by field name."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for stmt, nxt in zip(body, [*body[1:], None], strict=True):
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            if (
                isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs


def _param_lines(params: type) -> list[str]:
    hints = typing.get_type_hints(params, include_extras=True)
    docs = field_docs(params)
    lines = []
    for f in dataclasses.fields(params):
        if f.default is not dataclasses.MISSING:
            default = f"default {f.default!r}"
        elif f.default_factory is not dataclasses.MISSING:
            default = f"default {f.default_factory()!r}"
        else:
            default = "required"
        doc = f" -- {docs[f.name]}" if f.name in docs else ""
        lines.append(f"    {f.name}: {type_label(hints[f.name])} ({default}){doc}")
    return lines or ["    (none)"]


def _port_lines(ports: typing.Mapping[str, Port]) -> list[str]:
    lines = []
    for name, port in ports.items():
        key = f" [key {port.key}]" if port.key else ""
        lines.append(f"    {name}: {port.type_name}{key} -- {port.description}")
    return lines or ["    (none)"]


def _has_dynamic_ports(cls: type[Leaf]) -> bool:
    return any(
        getattr(cls, m).__func__ is not getattr(Leaf, m).__func__ for m in ("read_ports", "write_ports")
    )


def describe_type(node_type: NodeType) -> str:
    """A type's kind, summary, parameters and (leaves) ports."""
    lines = [f"{node_type.name} ({node_type.kind.value}): {node_type.description}", "  parameters:"]
    lines += _param_lines(node_type.params)
    if node_type.kind is NodeKind.LEAF:
        cls = typing.cast(type[Leaf], node_type.build)
        if _has_dynamic_ports(cls):
            lines.append("  ports: named by its parameters (see the summary)")
        lines += [
            "  reads:",
            *_port_lines(cls.READS),
            "  writes:",
            *_port_lines({**cls.WRITES, **ERROR_PORTS}),
        ]
    return "\n".join(lines)
