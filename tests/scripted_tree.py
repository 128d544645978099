"""Tick a shipped tree file with its domain leaves replaced by scripted stand-ins (BehaviorTree.CPP style).

The stand-ins keep each leaf type's parameters and ports (so the shipped file loads and validates as it
is), but return what the test's script says: a status, a list of statuses (one per tick the leaf runs,
the last one repeated), or a function of the leaf (which may write the leaf's declared outputs). Leaves
without a script succeed. The generic leaves (blackboard checks and writes, Enabled, waits) stay real:
they are part of the tree's logic. Every tick records which leaves ran, in order, with their status.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.blackboard import Blackboard
from py_trees.common import Status

from behaviours import generic
from behaviours.base import Leaf
from visograsp_bt import REPO_ROOT
from visograsp_bt.executive.clock import SimClock
from visograsp_bt.executive.loader import LoadedTree, load_tree
from visograsp_bt.executive.registry import NodeKind, Registry, default_registry
from visograsp_bt.executive.run_keys import PROVIDED_KEYS

TREES = REPO_ROOT / "trees"

Behave = str | Sequence[str] | Callable[[Leaf], Status]
"""A status name, statuses for successive ticks (the last repeated), or a function of the leaf."""

REAL_LEAVES = {cls.__name__ for cls in generic.LEAVES}
"""Leaf types that keep their real implementation (pure tree logic)."""


class _Scripted(Leaf):
    """Base of the stand-ins: the behaviour comes from :attr:`script`, looked up by instance name."""

    script: Script

    def initialise(self) -> None:
        self.script.started.append(self.name)

    def update(self) -> Status:
        behave = self.script.behaviours.get(self.name, "SUCCESS")
        if callable(behave):
            status = behave(self)
        elif isinstance(behave, str):
            status = Status[behave]
        else:
            count = self.script.ticks_of.get(self.name, 0)
            status = Status[behave[min(count, len(behave) - 1)]]
        self.script.ticks_of[self.name] = self.script.ticks_of.get(self.name, 0) + 1
        self.feedback_message = f"scripted {status.name}"
        return status


@dataclass
class Script:
    """What each stand-in does, by instance name, and what happened.

    Attributes:
        behaviours: instance name -> behaviour.
        ticks: per tick, the (leaf name, status) pairs in the order the leaves ran.
        started: leaf names in the order they were (re)started.
        ticks_of: how often each leaf ran so far.

    """

    behaviours: dict[str, Behave] = field(default_factory=dict)
    ticks: list[list[tuple[str, str]]] = field(default_factory=list)
    started: list[str] = field(default_factory=list)
    ticks_of: dict[str, int] = field(default_factory=dict)

    def ran(self, tick: int) -> list[str]:
        """Names of the leaves that ran in ``tick`` (0-based), in order."""
        return [name for name, _ in self.ticks[tick]]

    def status(self, tick: int, name: str) -> str:
        """The status ``name`` returned in ``tick``."""
        return dict(self.ticks[tick])[name]

    def all_ran(self) -> list[str]:
        """Every leaf run of every tick, in order."""
        return [name for tick in self.ticks for name, _ in tick]


def scripted_registry(script: Script, real_leaves: Sequence[str] = ()) -> Registry:
    """The default registry with every domain leaf replaced by a stand-in bound to ``script``, except the
    generic ones and the types named in ``real_leaves``.
    """
    real = default_registry()
    registry = Registry()
    for name in real.names():
        node_type = real.get(name)
        assert node_type is not None
        if node_type.kind is NodeKind.COMPOSITE:
            registry.register_composite(name, node_type.build, node_type.params, node_type.description)
        elif node_type.kind is NodeKind.DECORATOR:
            registry.register_decorator(name, node_type.build, node_type.params, node_type.description)
        elif name in REAL_LEAVES or name in real_leaves:
            registry.register_leaf(name, node_type.build)  # type: ignore[arg-type]
        else:
            cls: Any = node_type.build
            stand_in = type(
                name,
                (_Scripted,),
                {
                    "Params": cls.Params,
                    "READS": cls.READS,
                    "WRITES": cls.WRITES,
                    "script": script,
                    "__doc__": cls.__doc__,
                },
            )
            registry.register_leaf(name, stand_in)
    return registry


class _LeafLog(py_trees.visitors.VisitorBase):
    def __init__(self, script: Script) -> None:
        super().__init__(full=False)
        self.script = script

    def initialise(self) -> None:
        self.script.ticks.append([])

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        if isinstance(behaviour, Leaf):
            self.script.ticks[-1].append((behaviour.name, behaviour.status.name))


@dataclass
class ScriptedRun:
    """A shipped tree, its stand-ins and a sim clock, ticked by :meth:`tick`."""

    tree: LoadedTree
    script: Script
    clock: SimClock
    bt: py_trees.trees.BehaviourTree

    def tick(self, times: int = 1, period_s: float = 0.1) -> Status:
        """Tick ``times`` times (stopping early when the root finishes); the root's last status."""
        for _ in range(times):
            self.bt.tick()
            self.clock.advance(period_s)
            if self.bt.root.status != Status.RUNNING:
                break
        return self.bt.root.status

    def bb(self, key: str) -> Any:
        """A blackboard value."""
        return Blackboard.get("/" + key)


def run_scripted(
    tree_file: str | Path,
    behaviours: Mapping[str, Behave] | None = None,
    *,
    overrides: Mapping[str, str] | None = None,
    blackboard: Mapping[str, Any] | None = None,
    real_leaves: Sequence[str] = (),
) -> ScriptedRun:
    """Load ``trees/<tree_file>`` with stand-ins and seed the blackboard (the run's provided keys too)."""
    script = Script(behaviours=dict(behaviours or {}))
    path = TREES / tree_file if not Path(tree_file).is_absolute() else Path(tree_file)
    tree = load_tree(
        path,
        overrides=overrides,
        registry=scripted_registry(script, real_leaves),
        provided_keys=PROVIDED_KEYS,
    )
    Blackboard.storage.clear()
    seed = {
        **tree.initial_blackboard,
        "target_label": "red cup",
        "view_center": (0.5, 0.0, 0.0),
        **(blackboard or {}),
    }
    for key, value in seed.items():
        Blackboard.set("/" + key, value)
    clock = SimClock(0.0)
    bt = py_trees.trees.BehaviourTree(tree.root)
    bt.visitors.append(_LeafLog(script))
    bt.setup(clock=clock)
    return ScriptedRun(tree, script, clock, bt)


def writes(**values: Any) -> Callable[[Leaf], Status]:
    """A behaviour that writes blackboard keys (through the leaf's ports) and succeeds."""

    def behave(leaf: Leaf) -> Status:
        for port, value in values.items():
            leaf.write(port, value)
        return Status.SUCCESS

    return behave
