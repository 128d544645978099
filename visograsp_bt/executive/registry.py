"""Registry of the node types a tree file may name (BehaviorTree.CPP's factory).

A tree file can only name registered types: leaves (subclasses of :class:`behaviours.base.Leaf`),
decorators and composites. Nothing is imported or evaluated from the file itself.

    registry = Registry()
    registry.register_leaf("TargetVisible", TargetVisible)

:func:`default_registry` holds the built-in composites and decorators plus the leaves of every module in
:data:`LEAF_MODULES` (each such module lists its leaf classes in a ``LEAVES`` tuple).
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import py_trees

from behaviours.base import Leaf
from visograsp_bt.executive.builtin_nodes import BUILTIN_COMPOSITES, BUILTIN_DECORATORS

LEAF_MODULES: tuple[str, ...] = (
    "behaviours.generic",
    "behaviours.perception",
    "behaviours.planning",
    "behaviours.grasping",
    "behaviours.recovery",
    "behaviours.breyer",
)
"""Modules whose ``LEAVES`` tuple is registered by :func:`default_registry` (class name = YAML tag)."""

MAX_SUGGESTIONS = 3
"""How many closest matches an unknown-type error suggests."""

SUGGESTION_CUTOFF = 0.5
"""difflib similarity below which a name is not suggested."""


class NodeKind(enum.Enum):
    """What a registered type builds."""

    LEAF = "leaf"
    DECORATOR = "decorator"
    COMPOSITE = "composite"


@dataclass(frozen=True)
class NodeType:
    """A registered type.

    Attributes:
        name: the tag used in tree files.
        kind: leaf, decorator (one ``child``) or composite (``children``).
        params: frozen dataclass of the type's parameters (validated by the loader).
        build: leaves: the Leaf class; decorators: ``build(name, params, child)``;
            composites: ``build(name, params, children)``.
        description: first line of the type's docstring.
    """

    name: str
    kind: NodeKind
    params: type
    build: Callable[..., py_trees.behaviour.Behaviour]
    description: str


class Registry:
    """Node types by name."""

    def __init__(self) -> None:
        self._types: dict[str, NodeType] = {}

    def register_leaf(self, name: str, cls: type[Leaf]) -> None:
        """Register a leaf class under ``name``.

        Raises:
            TypeError: ``cls`` is not a Leaf or its ``Params`` is not a frozen dataclass.
            ValueError: ``name`` is already registered.
        """
        if not (isinstance(cls, type) and issubclass(cls, Leaf)):
            raise TypeError(f"{name}: {cls!r} is not a subclass of behaviours.base.Leaf")
        self._add(NodeType(name, NodeKind.LEAF, cls.Params, cls, _first_line(cls.__doc__)))

    def register_decorator(
        self, name: str, build: Callable[..., py_trees.behaviour.Behaviour], params: type, description: str
    ) -> None:
        """Register a decorator built by ``build(name, params, child)``."""
        self._add(NodeType(name, NodeKind.DECORATOR, params, build, description))

    def register_composite(
        self, name: str, build: Callable[..., py_trees.behaviour.Behaviour], params: type, description: str
    ) -> None:
        """Register a composite built by ``build(name, params, children)``."""
        self._add(NodeType(name, NodeKind.COMPOSITE, params, build, description))

    def _add(self, node_type: NodeType) -> None:
        if node_type.name in self._types:
            raise ValueError(f"node type '{node_type.name}' is already registered")
        params = node_type.params
        if not (dataclasses.is_dataclass(params) and params.__dataclass_params__.frozen):  # type: ignore[attr-defined]
            raise TypeError(f"{node_type.name}: Params must be a frozen dataclass")
        self._types[node_type.name] = node_type

    def get(self, name: str) -> NodeType | None:
        """The registered type, or None."""
        return self._types.get(name)

    def names(self, kind: NodeKind | None = None) -> list[str]:
        """Sorted registered names (of one kind, when given)."""
        return sorted(n for n, t in self._types.items() if kind is None or t.kind is kind)

    def suggest(self, name: str) -> list[str]:
        """Closest registered names to a misspelt one (difflib)."""
        by_lower = {n.lower(): n for n in self._types}
        close = difflib.get_close_matches(
            name.lower(), list(by_lower), n=MAX_SUGGESTIONS, cutoff=SUGGESTION_CUTOFF
        )
        return [by_lower[c] for c in close]


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().splitlines()[0] if doc and doc.strip() else ""


def register_module_leaves(registry: Registry, module_name: str) -> None:
    """Register every class in ``module_name.LEAVES`` under its class name."""
    module: Any = importlib.import_module(module_name)
    for cls in module.LEAVES:
        registry.register_leaf(cls.__name__, cls)


def default_registry() -> Registry:
    """Built-in composites and decorators plus the leaves of :data:`LEAF_MODULES`."""
    registry = Registry()
    for name, build, params, description in BUILTIN_COMPOSITES:
        registry.register_composite(name, build, params, description)
    for name, build, params, description in BUILTIN_DECORATORS:
        registry.register_decorator(name, build, params, description)
    for module_name in LEAF_MODULES:
        register_module_leaves(registry, module_name)
    return registry
