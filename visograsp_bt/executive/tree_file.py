"""Parse tree files (format: ``trees/FORMAT.md``) into node definitions that remember file and line.

The YAML is composed with PyYAML's node API (``SafeLoader``), so every node, parameter and key keeps
its start mark; includes and named subtrees are expanded here, with cycle detection. Parameters
(``${name}``) are substituted later by the loader, once command-line overrides are known.

Before composing, the event stream is checked: YAML aliases (``*name``, merge keys ``<<: *name``) are
refused, since a few lines of them expand into billions of values (an "alias bomb") or into a value that
contains itself, and nesting is bounded by :data:`MAX_NESTING` (PyYAML composes recursively).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from visograsp_bt.errors import UserInputError

TOP_LEVEL_KEYS = ("tree", "parameters", "blackboard", "subtrees", "root")
"""Keys allowed at the top of a tree file."""

NODE_FIELDS = ("name", "inputs", "outputs", "child", "children")
"""Keys of a node's mapping that are not parameters."""

INCLUDE_KEY = "include"
SUBTREE_KEY = "subtree"

MAX_NESTING = 100
"""Deepest YAML nesting (mappings and lists inside each other) a tree file may have; a decorator takes 2."""

MAX_INCLUDE_DEPTH = 16
"""Longest chain of files including each other."""


class TreeFileError(UserInputError):
    """A tree file is malformed; the message starts with ``file:line:``.

    Args:
        message: what is wrong and how to fix it.
        file: the offending file.
        line: 1-based line in ``file``, when known.
    """

    def __init__(self, message: str, *, file: Path | str | None = None, line: int | None = None) -> None:
        self.file = None if file is None else Path(file)
        self.line = line
        where = "" if file is None else (f"{file}:{line}: " if line is not None else f"{file}: ")
        super().__init__(where + message)


@dataclass(frozen=True)
class Where:
    """A position in a tree file (1-based line)."""

    file: Path
    line: int

    def error(self, message: str) -> TreeFileError:
        """A :class:`TreeFileError` at this position."""
        return TreeFileError(message, file=self.file, line=self.line)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}"


@dataclass(frozen=True)
class Value:
    """A plain value from the file (parameters not yet substituted) and where it was written."""

    value: Any
    where: Where


@dataclass(frozen=True)
class NodeDef:
    """One node of a tree file, before it is built.

    Attributes:
        type: the registered type name.
        name: the instance name given in the file, or None.
        params: parameter name -> value.
        inputs: input port -> blackboard key.
        outputs: output port -> blackboard key.
        child: the decorated node (decorators), or None.
        children: the children (composites), or None when the key is absent.
        where: position of the node's type tag.
    """

    type: str
    name: str | None
    params: dict[str, Value]
    inputs: dict[str, Value]
    outputs: dict[str, Value]
    child: NodeDef | None
    children: tuple[NodeDef, ...] | None
    where: Where


@dataclass
class TreeFile:
    """A parsed tree file with includes and subtrees expanded.

    Attributes:
        path: the file.
        name: ``tree:`` or the file stem.
        description: the comment lines at the top of the file.
        parameters: shared parameter defaults (including those of included files).
        blackboard: initial blackboard values (including those of included files).
        root: the root node definition.
        sources: the files read (resolved): this one first, then every included one, each once (what a
            bench ships to its workers; not part of the repr, so tree digests do not depend on it).
    """

    path: Path
    name: str
    description: str
    parameters: dict[str, Value] = field(default_factory=dict)
    blackboard: dict[str, Value] = field(default_factory=dict)
    root: NodeDef | None = None
    sources: list[Path] = field(default_factory=list, repr=False, compare=False)


def parse_tree_file(path: Path | str) -> TreeFile:
    """Parse a tree file and everything it includes.

    Raises:
        TreeFileError: YAML syntax, structure, unknown subtree, missing file or include cycle.
    """
    tree = _FileParser(Path(path), stack=()).parse()
    if tree.root is None:
        raise TreeFileError("no 'root:' node", file=tree.path, line=1)
    return tree


class _FileParser:
    """Parser state of one file; includes get their own parser with a longer ``stack``."""

    def __init__(self, path: Path, stack: tuple[Path, ...]) -> None:
        self.path = path.resolve()
        self.shown = path
        self.stack = (*stack, self.path)
        self.loader: yaml.SafeLoader | None = None
        self.subtree_nodes: dict[str, yaml.Node] = {}
        self.subtrees: dict[str, NodeDef] = {}
        self.resolving: list[str] = []
        self.tree = TreeFile(path=path, name=path.stem, description="")

    def where(self, node: yaml.Node) -> Where:
        return Where(self.shown, node.start_mark.line + 1)

    def parse(self) -> TreeFile:
        if len(self.stack) > MAX_INCLUDE_DEPTH:
            raise TreeFileError(f"includes nested deeper than {MAX_INCLUDE_DEPTH} files", file=self.shown)
        text = _read_text(self.path, self.shown)
        self.tree.description = _header_comment(text)
        try:
            _check_events(text, self.shown)
            self.loader = yaml.SafeLoader(text)
            top = self.loader.get_single_node()
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = None if mark is None else mark.line + 1
            problem = getattr(exc, "problem", None) or str(exc)
            raise TreeFileError(f"YAML syntax error: {problem}", file=self.shown, line=line) from exc
        if not isinstance(top, yaml.MappingNode):
            raise TreeFileError("a tree file must be a mapping with a 'root:' key", file=self.shown, line=1)
        sections = self.mapping(top, "the top level")
        for key, (key_node, _) in sections.items():
            if key not in TOP_LEVEL_KEYS:
                raise self.where(key_node).error(
                    f"unknown top-level key '{key}'; allowed: {', '.join(TOP_LEVEL_KEYS)}"
                )
        if "tree" in sections:
            self.tree.name = str(self.scalar(sections["tree"][1]))
        for key in ("parameters", "blackboard"):
            if key in sections:
                target = getattr(self.tree, key)
                for name, (name_node, value_node) in self.mapping(sections[key][1], key).items():
                    target[name] = Value(self.plain(value_node), self.where(name_node))
        if "subtrees" in sections:
            self.subtree_nodes = {
                k: v for k, (_, v) in self.mapping(sections["subtrees"][1], "subtrees").items()
            }
        if "root" in sections:
            self.tree.root = self.node(sections["root"][1])
        self.tree.sources.insert(0, self.path)  # before the included files parsed above
        return self.tree

    def mapping(self, node: yaml.Node, what: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
        """A mapping node's entries by (string) key, keeping the key nodes for their lines."""
        if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null":
            return {}
        if not isinstance(node, yaml.MappingNode):
            raise self.where(node).error(f"{what} must be a mapping")
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for key_node, value_node in node.value:
            key = self.scalar(key_node)
            if not isinstance(key, str):
                raise self.where(key_node).error(f"keys of {what} must be strings, got {key!r}")
            if key in out:
                raise self.where(key_node).error(f"duplicate key '{key}' in {what}")
            out[key] = (key_node, value_node)
        return out

    def scalar(self, node: yaml.Node) -> Any:
        if not isinstance(node, yaml.ScalarNode):
            raise self.where(node).error("expected a single value here")
        return self.plain(node)

    def plain(self, node: yaml.Node) -> Any:
        assert self.loader is not None
        try:
            return self.loader.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            raise self.where(node).error(f"bad value: {exc}") from exc

    def node(self, node: yaml.Node) -> NodeDef:
        """A node written as ``TypeName``, ``{TypeName: {...}}``, ``{include: ...}`` or ``{subtree: ...}``."""
        if isinstance(node, yaml.ScalarNode):
            type_name = self.scalar(node)
            if not isinstance(type_name, str):
                raise self.where(node).error(f"expected a node type name, got {type_name!r}")
            return NodeDef(type_name, None, {}, {}, {}, None, None, self.where(node))
        entries = self.mapping(node, "a node")
        if len(entries) != 1:
            raise self.where(node).error(
                f"a node is a mapping with exactly one key (its type), got {list(entries) or 'none'}"
            )
        ((tag, (tag_node, body)),) = entries.items()
        if tag == INCLUDE_KEY:
            return self.include(body)
        if tag == SUBTREE_KEY:
            return self.subtree_ref(body)
        fields = self.mapping(body, f"node '{tag}'")
        params = {
            k: Value(self.plain(v), self.where(kn)) for k, (kn, v) in fields.items() if k not in NODE_FIELDS
        }
        name = self.scalar(fields["name"][1]) if "name" in fields else None
        if name is not None and not isinstance(name, str):
            raise self.where(fields["name"][1]).error(f"name must be a string, got {name!r}")
        child = self.node(fields["child"][1]) if "child" in fields else None
        children = None
        if "children" in fields:
            seq = fields["children"][1]
            if not isinstance(seq, yaml.SequenceNode):
                raise self.where(seq).error(f"children of '{tag}' must be a list")
            children = tuple(self.node(item) for item in seq.value)
        return NodeDef(
            type=tag,
            name=name,
            params=params,
            inputs=self.remap(fields.get("inputs"), "inputs"),
            outputs=self.remap(fields.get("outputs"), "outputs"),
            child=child,
            children=children,
            where=self.where(tag_node),
        )

    def remap(self, entry: tuple[yaml.Node, yaml.Node] | None, what: str) -> dict[str, Value]:
        if entry is None:
            return {}
        return {
            k: Value(self.scalar(v), self.where(kn)) for k, (kn, v) in self.mapping(entry[1], what).items()
        }

    def reference(self, body: yaml.Node, main_key: str) -> tuple[dict[str, Any], Where]:
        """``key: value`` or ``key: {main_key: value, name: ..., ...}`` as a dict."""
        if isinstance(body, yaml.ScalarNode):
            return {main_key: self.scalar(body)}, self.where(body)
        fields = self.mapping(body, "a reference")
        return {k: self.scalar(v) for k, (_, v) in fields.items()}, self.where(body)

    def subtree_ref(self, body: yaml.Node) -> NodeDef:
        ref, where = self.reference(body, "ref")
        _check_keys(ref, ("ref", "name"), where, "subtree reference")
        return _renamed(self.named_subtree(str(ref.get("ref")), where), ref.get("name"))

    def named_subtree(self, name: str, where: Where) -> NodeDef:
        if name in self.subtrees:
            return self.subtrees[name]
        if name not in self.subtree_nodes:
            known = ", ".join(sorted(self.subtree_nodes)) or "none"
            raise where.error(f"unknown subtree '{name}' in {self.shown}; defined subtrees: {known}")
        if name in self.resolving:
            cycle = " -> ".join([*self.resolving[self.resolving.index(name) :], name])
            raise where.error(f"subtree cycle: {cycle}")
        self.resolving.append(name)
        self.subtrees[name] = self.node(self.subtree_nodes[name])
        self.resolving.pop()
        return self.subtrees[name]

    def include(self, body: yaml.Node) -> NodeDef:
        ref, where = self.reference(body, "file")
        _check_keys(ref, ("file", "subtree", "name"), where, "include")
        if not isinstance(ref.get("file"), str):
            raise where.error("include needs a file name: 'include: other.yaml'")
        target = (self.path.parent / ref["file"]).resolve()
        if target in self.stack:
            cycle = " -> ".join(p.name for p in (*self.stack[self.stack.index(target) :], target))
            raise where.error(f"include cycle: {cycle}")
        if not target.is_file():
            raise where.error(f"included file not found: {ref['file']} (looked in {self.path.parent})")
        parser = _FileParser(self.shown.parent / ref["file"], self.stack)
        included = parser.parse()
        for section in ("parameters", "blackboard"):
            mine = getattr(self.tree, section)
            for key, value in getattr(included, section).items():
                mine.setdefault(key, value)
        if ref.get("subtree") is not None:
            found = parser.named_subtree(str(ref["subtree"]), where)
        elif included.root is not None:
            found = included.root
        else:
            raise where.error(f"{ref['file']} has no 'root:'; name one of its subtrees with 'subtree:'")
        self.tree.sources += [p for p in included.sources if p not in self.tree.sources]
        return _renamed(found, ref.get("name"))


def _read_text(path: Path, shown: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise TreeFileError(f"cannot read tree file: {exc.strerror}", file=shown) from exc
    except UnicodeDecodeError as exc:
        raise TreeFileError(
            f"not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})", file=shown
        ) from exc


def _check_events(text: str, shown: Path) -> None:
    """Refuse aliases and too deep nesting, from the parser's events (no recursion, nothing built).

    Raises:
        TreeFileError: an alias, or nesting deeper than :data:`MAX_NESTING`.
        yaml.YAMLError: a syntax error (reported by the caller).
    """
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise TreeFileError(
                f"YAML alias '*{event.anchor}' is not allowed in tree files (aliases can expand without "
                "bound or refer to themselves); write the value out, or share it as a ${parameter}",
                file=shown,
                line=line,
            )
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_NESTING:
                raise TreeFileError(
                    f"nested deeper than {MAX_NESTING} levels; split the tree into subtrees or files",
                    file=shown,
                    line=line,
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _check_keys(ref: dict[str, Any], allowed: tuple[str, ...], where: Where, what: str) -> None:
    extra = sorted(set(ref) - set(allowed))
    if extra:
        raise where.error(f"unknown key(s) {extra} in {what}; allowed: {', '.join(allowed)}")


def _renamed(node: NodeDef, name: Any) -> NodeDef:
    return node if name is None else dataclasses.replace(node, name=str(name))


def _header_comment(text: str) -> str:
    """The comment lines at the top of a file, without '#'."""
    lines = []
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped.startswith("#"):
            break
        lines.append(stripped.lstrip("#").strip())
    return "\n".join(lines).strip()
