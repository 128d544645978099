"""Build a py_trees tree from a tree file: parameters, type checks, remapping, blackboard validation.

    tree = load_tree("trees/viso_grasp.yaml", overrides={"q_max": "0.7"}, provided_keys={"target_label"})
    outcome = run_tree(tree, world, ...)

Every problem raises one :class:`~visograsp_bt.executive.tree_file.TreeFileError` naming file and line.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import re
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour

from behaviours.base import ErrorCode, Leaf
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.builtin_nodes import CONCURRENT_TYPE, GUARD_TYPE
from visograsp_bt.executive.param_types import coerce, parse_override, type_label
from visograsp_bt.executive.registry import NodeKind, NodeType, Registry, default_registry
from visograsp_bt.executive.tree_file import NodeDef, TreeFile, Value, Where, parse_tree_file

PARAM_REF = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
"""``${name}`` references to shared parameters."""

KEY_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""Valid blackboard key names."""

PATH_SEPARATOR = "/"
"""Separator of node paths in logs (``Root/Observe/UpdateObjects``)."""

ERROR_DEFAULTS: Mapping[str, Any] = {"error_code": ErrorCode.NONE, "error_msg": ""}
"""Initial values of every leaf's error ports."""


@dataclass(frozen=True)
class LeafInfo:
    """What ``visograsp tree show`` prints about a leaf.

    Attributes:
        path: node path from the root.
        type: registered type name.
        reads: input port -> blackboard key.
        writes: output port -> blackboard key (error ports included).
        params: the leaf's Params instance.
        where: position in the tree file.

    """

    path: str
    type: str
    reads: dict[str, str]
    writes: dict[str, str]
    params: Any
    where: Where


@dataclass
class LoadedTree:
    """A validated, built tree.

    Attributes:
        path: the tree file.
        name: the tree's name.
        description: the file's header comment.
        root: the built py_trees root.
        parameters: final parameter values (defaults with overrides applied).
        defaults: the parameter defaults from the file(s).
        initial_blackboard: values to write before the first tick.
        leaves: every leaf, in tree order.
        node_types: node path -> the type name used in the file (logs show these, not py_trees classes).
        node_params: node path -> the node's validated Params instance (every node, in tree order).

    """

    path: Path
    name: str
    description: str
    root: Behaviour
    parameters: dict[str, Any]
    defaults: dict[str, Any]
    initial_blackboard: dict[str, Any]
    leaves: list[LeafInfo]
    node_types: dict[str, str]
    node_params: dict[str, Any] = dataclasses.field(default_factory=dict)


def parse_set_args(items: Sequence[str]) -> dict[str, str]:
    """``["q_max=0.7", ...]`` (the ``--set`` arguments) -> ``{"q_max": "0.7"}``."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UserInputError(f"--set {item!r}: expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def load_tree(
    path: Path | str,
    *,
    overrides: Mapping[str, str] | None = None,
    registry: Registry | None = None,
    provided_keys: Iterable[str] = (),
) -> LoadedTree:
    """Parse, validate and build a tree file.

    Clears the py_trees blackboard (storage, keys and clients: it is a process-wide singleton), so build
    one tree at a time.

    Args:
        path: the tree file.
        overrides: parameter name -> value text from the command line, typed by the declared default.
        registry: node types; :func:`default_registry` when omitted.
        provided_keys: blackboard keys the caller writes before the first tick (e.g. ``target_label``).

    Returns:
        The built tree with its metadata.

    Raises:
        TreeFileError: anything wrong with the file, with file and line.
        UserInputError: an override names an unknown parameter or has the wrong type.

    """
    tree_file = parse_tree_file(path)
    registry = registry or default_registry()
    defaults = {k: v.value for k, v in tree_file.parameters.items()}
    _check_no_references(tree_file)
    parameters = _apply_overrides(defaults, overrides or {}, tree_file)
    py_trees.blackboard.Blackboard.clear()
    builder = _Builder(registry, parameters, overridden=overrides or {})
    assert tree_file.root is not None
    root = builder.build(tree_file.root, parent_path="")
    initial = {k: builder.substitute(v.value, v.where) for k, v in tree_file.blackboard.items()}
    for info in builder.leaves:
        for port, key in info.writes.items():
            if port in ERROR_DEFAULTS:
                initial.setdefault(key, ERROR_DEFAULTS[port])
    _check_reads(builder, set(initial) | set(provided_keys))
    return LoadedTree(
        path=Path(path),
        name=tree_file.name,
        description=tree_file.description,
        root=root,
        parameters=parameters,
        defaults=defaults,
        initial_blackboard=initial,
        leaves=builder.leaves,
        node_types=builder.node_types,
        node_params=builder.node_params,
    )


def _check_no_references(tree: TreeFile) -> None:
    """Parameter values are plain: a ``${...}`` in one would never be substituted."""
    for name, value in tree.parameters.items():
        if "${" in str(value.value):
            raise value.where.error(
                f"parameter '{name}' = {value.value!r}: a parameter's value cannot refer to parameters"
            )


def _apply_overrides(
    defaults: dict[str, Any], overrides: Mapping[str, str], tree: TreeFile
) -> dict[str, Any]:
    out = dict(defaults)
    for name, text in overrides.items():
        if name not in defaults:
            known = ", ".join(sorted(defaults)) or "none"
            raise UserInputError(f"--set {name}: {tree.path} has no parameter '{name}'; parameters: {known}")
        if "${" in text:
            raise UserInputError(f"--set {name}={text}: a value cannot refer to parameters")
        try:
            out[name] = parse_override(text, defaults[name])
        except ValueError as exc:
            raise UserInputError(f"--set {name}={text}: {exc}") from exc
    return out


@dataclass(frozen=True)
class _Read:
    key: str
    reader: str
    port: str
    where: Where


class _Builder:
    """Builds behaviours from node definitions and collects leaf metadata and blackboard use."""

    def __init__(
        self, registry: Registry, parameters: dict[str, Any], overridden: Iterable[str] = ()
    ) -> None:
        self.registry = registry
        self.parameters = parameters
        self.overridden = set(overridden)
        self.leaves: list[LeafInfo] = []
        self.node_types: dict[str, str] = {}
        self.node_params: dict[str, Any] = {}
        self.reads: list[_Read] = []
        self.written: set[str] = set()

    def substitute(self, value: Any, where: Where) -> Any:
        """Replace ``${name}`` references (a whole-string reference keeps the parameter's type)."""
        if isinstance(value, list):
            return [self.substitute(v, where) for v in value]
        if isinstance(value, dict):
            return {k: self.substitute(v, where) for k, v in value.items()}
        if not isinstance(value, str) or "${" not in value:
            return value
        whole = PARAM_REF.fullmatch(value)
        if whole:
            return self._parameter(whole.group(1), where)
        text = PARAM_REF.sub(lambda m: str(self._parameter(m.group(1), where)), value)
        if "${" in PARAM_REF.sub("", value):
            raise where.error(f"{value!r}: '${{' starts no parameter reference; write ${{name}}")
        return text

    def _parameter(self, name: str, where: Where) -> Any:
        if name not in self.parameters:
            known = ", ".join(sorted(self.parameters)) or "none"
            raise where.error(f"unknown parameter '${{{name}}}'; parameters: {known}")
        return self.parameters[name]

    def node_type(self, node: NodeDef) -> NodeType:
        found = self.registry.get(node.type)
        if found is None:
            close = self.registry.suggest(node.type)
            hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
            raise node.where.error(
                f"unknown node type '{node.type}'{hint} Known types: {', '.join(self.registry.names())}"
            )
        return found

    def params(self, node: NodeDef, node_type: NodeType, label: str) -> Any:
        """The node's Params instance, with every value type-checked against its declared field."""
        fields = {f.name: f for f in dataclasses.fields(node_type.params)}
        hints = _type_hints(node_type.params)
        for pname, value in node.params.items():
            if pname not in fields:
                known = ", ".join(fields) or "none"
                raise value.where.error(
                    f"{label}: unknown parameter '{pname}'; parameters of {node.type}: {known}"
                )
        values: dict[str, Any] = {}
        for fname, f in fields.items():
            if fname not in node.params:
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    raise node.where.error(
                        f"{label}: missing parameter '{fname}' ({type_label(hints[fname])})"
                    )
                continue
            raw: Value = node.params[fname]
            value = self.substitute(raw.value, raw.where)
            try:
                values[fname] = coerce(value, hints[fname])
            except (TypeError, ValueError) as exc:
                ref = PARAM_REF.fullmatch(raw.value) if isinstance(raw.value, str) else None
                origin = f" (from --set {ref.group(1)})" if ref and ref.group(1) in self.overridden else ""
                raise raw.where.error(f"{label}: parameter '{fname}'{origin} {exc}") from exc
        return node_type.params(**values)

    def build(self, node: NodeDef, parent_path: str) -> Behaviour:
        node_type = self.node_type(node)
        name = str(self.substitute(node.name, node.where)) if node.name else node.type
        path = f"{parent_path}{PATH_SEPARATOR}{name}" if parent_path else name
        self.node_types[path] = node.type
        label = f"{node.type} '{name}'"
        params = self.params(node, node_type, label)
        self.node_params[path] = params
        self._check_shape(node, node_type, label)
        try:
            if node_type.kind is NodeKind.LEAF:
                return self._leaf(node, node_type, params, name, path)
            if node_type.kind is NodeKind.DECORATOR:
                assert node.child is not None
                if node.type == GUARD_TYPE:
                    self.reads.append(_Read(params.key, label, "key", node.where))
                return node_type.build(name, params, self.build(node.child, path))
            assert node.children is not None
            children, uses = [], []
            for child_def in node.children:
                leaves, reads = len(self.leaves), len(self.reads)
                children.append(self.build(child_def, path))
                uses.append(_KeyUse.of(self.leaves[leaves:], self.reads[reads:]))
            _check_unique_names(children, node)
            if node.type == CONCURRENT_TYPE:
                _check_independent(children, uses)
            return node_type.build(name, params, children)
        except (ValueError, TypeError, KeyError) as exc:
            raise node.where.error(f"{label}: {exc}") from exc

    def _check_shape(self, node: NodeDef, node_type: NodeType, label: str) -> None:
        kind = node_type.kind
        if kind is NodeKind.COMPOSITE and not node.children:
            raise node.where.error(f"{label}: a composite needs 'children:' with at least one node")
        if kind is NodeKind.DECORATOR and node.child is None:
            raise node.where.error(f"{label}: a decorator needs exactly one 'child:'")
        if kind is not NodeKind.COMPOSITE and node.children is not None:
            raise node.where.error(f"{label}: only composites have 'children:'")
        if kind is not NodeKind.DECORATOR and node.child is not None:
            raise node.where.error(f"{label}: only decorators have a 'child:'")
        if kind is not NodeKind.LEAF and (node.inputs or node.outputs):
            raise node.where.error(f"{label}: only leaves have 'inputs:'/'outputs:'")

    def _leaf(self, node: NodeDef, node_type: NodeType, params: Any, name: str, path: str) -> Behaviour:
        cls: type[Leaf] = node_type.build  # type: ignore[assignment]
        label = f"{node.type} '{name}'"
        reads, writes = cls.read_ports(params), cls.output_ports(params)
        remap: dict[str, str] = {}
        remap_where: dict[str, Where] = {}
        for section, ports in (("inputs", reads), ("outputs", writes)):
            for port, value in getattr(node, section).items():
                if port not in ports:
                    known = ", ".join(ports) or "none"
                    raise value.where.error(f"{label}: {section} names unknown port '{port}'; ports: {known}")
                key = self.substitute(value.value, value.where)
                if not isinstance(key, str) or not KEY_PATTERN.fullmatch(key):
                    raise value.where.error(
                        f"{label}: {section}.{port}: {key!r} is not a blackboard key name"
                    )
                remap[port] = key
                remap_where[port] = value.where
        leaf = cls(name, params, remap=remap)
        for port in reads:
            self.reads.append(_Read(leaf.keys[port], label, port, remap_where.get(port, node.where)))
        self.written.update(leaf.keys[p] for p in writes)
        self.leaves.append(
            LeafInfo(
                path=path,
                type=node.type,
                reads={p: leaf.keys[p] for p in reads},
                writes={p: leaf.keys[p] for p in writes},
                params=params,
                where=node.where,
            )
        )
        return leaf


@dataclass(frozen=True)
class _KeyUse:
    """The blackboard keys a subtree's leaves (and Guards) read and write, less the error ports (every
    leaf reports through them; when several concurrent children fail, they hold one of the errors).
    """

    reads: frozenset[str]
    writes: frozenset[str]

    @staticmethod
    def of(leaves: Sequence[LeafInfo], reads: Sequence[_Read]) -> _KeyUse:
        return _KeyUse(
            frozenset(r.key for r in reads),
            frozenset(k for leaf in leaves for p, k in leaf.writes.items() if p not in ERROR_DEFAULTS),
        )


def _check_independent(children: list[Behaviour], uses: list[_KeyUse]) -> None:
    """Children of a Concurrent node must not read or write a key that another of them writes."""
    for (child, use), (other, other_use) in itertools.combinations(zip(children, uses, strict=True), 2):
        shared = sorted((use.reads | use.writes) & other_use.writes | use.writes & other_use.reads)
        if shared:
            raise ValueError(
                f"children '{child.name}' and '{other.name}' share blackboard key(s) "
                f"{', '.join(repr(k) for k in shared)} that one of them writes; the children of "
                "a Concurrent node run at the same time and must be independent"
            )


def _check_unique_names(children: list[Behaviour], parent: NodeDef) -> None:
    seen: set[str] = set()
    for child, child_def in zip(children, parent.children or (), strict=True):
        if child.name in seen:
            raise child_def.where.error(
                f"two children of '{parent.name or parent.type}' are named '{child.name}'; "
                "give each a unique 'name:'"
            )
        seen.add(child.name)


def _check_reads(builder: _Builder, initial_keys: set[str]) -> None:
    available = builder.written | initial_keys
    for read in builder.reads:
        if read.key not in available:
            close = difflib.get_close_matches(read.key, sorted(available), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise read.where.error(
                f"{read.reader}: unknown blackboard key '{read.key}' (port '{read.port}'): "
                f"no leaf writes it and the initial blackboard does not provide it{hint}"
            )


def _type_hints(params: type) -> dict[str, Any]:
    return typing.get_type_hints(params, include_extras=True)
