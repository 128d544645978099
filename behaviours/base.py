"""The base class of every leaf: declared ports and parameters, error codes, blackboard access.

A leaf declares its blackboard ports as class attributes (BehaviorTree.CPP's ``providedPorts``) and its
tuning values as a frozen dataclass ``Params``; a tree file only wires ports to keys and sets values::

    class TargetVisible(Leaf):
        \"\"\"SUCCESS if the target's visible fraction >= threshold, else FAILURE. Never RUNNING.\"\"\"

        READS = {"target_visibility": Port(float, "visible fraction of the target in the last frame")}

        @dataclass(frozen=True)
        class Params:
            min_visible_fraction: float = 0.3
            \"\"\"Smallest visible fraction that counts as visible (0..1).\"\"\"

        def update(self) -> Status:
            if self.read("target_visibility") >= self.params.min_visible_fraction:
                return self.succeed("target visible")
            return self.fail(ErrorCode.TARGET_NOT_VISIBLE, "target occluded")

Lifecycle (py_trees): ``__init__`` only stores configuration; ``setup(world=..., clock=..., **services)``
connects to the world and services; ``initialise`` resets per-activation state; ``update`` never blocks;
``terminate`` cancels work (a leaf with ``MOVES_ARM = True`` stops the arm when pre-empted).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import py_trees
from py_trees.common import Access, Status

if TYPE_CHECKING:
    from drivers.protocols import World
    from visograsp_bt.executive.clock import Clock


class ErrorCode(enum.IntEnum):
    """Why a leaf failed, written to its ``error_code`` port (nav2 style).

    ``NONE`` = 0, generic codes 1-99, leaf-specific codes from 100. Recovery is decided by condition
    leaves that read the code (``ErrorCodesPresent``), never by hidden retries inside an action.
    """

    NONE = 0
    UNKNOWN = 1
    """A failure without a more specific reason."""
    INVALID_INPUT = 5
    """A blackboard input had an unusable value."""
    SERVICE_UNAVAILABLE = 6
    """A backend (VLM, detector) did not answer."""
    TARGET_NOT_FOUND = 100
    """The current target is not in the object list."""
    NO_GRASP = 110
    """No grasp candidate meets the criteria."""
    NO_IK = 111
    """No inverse-kinematics solution for the grasp or view pose."""
    GRASP_FAILED = 112
    """The gripper closed on nothing or dropped the object."""
    MOTION_FAILED = 113
    """A motion ended with an error (collision, joint limit, trajectory)."""
    NO_OCCLUDER = 130
    """Occlusion reasoning found no plausible occluder."""
    NOTHING_LEFT = 140
    """Every recovery was tried (what, in the message): the tree stops instead of repeating itself."""


@dataclass(frozen=True)
class Port:
    """A declared blackboard port of a leaf.

    Attributes:
        type: the Python type of the value (for documentation and ``visograsp tree show``).
        description: what the value means, with units.
        key: blackboard key used when the tree file does not remap the port (the port's name if None).
    """

    type: type | str
    description: str
    key: str | None = None

    @property
    def type_name(self) -> str:
        """Short name of the port's type."""
        return self.type if isinstance(self.type, str) else self.type.__name__


ERROR_PORTS: Mapping[str, Port] = {
    "error_code": Port(ErrorCode, "why the leaf last failed (ErrorCode; NONE until it fails)"),
    "error_msg": Port(str, "human-readable detail of the last failure"),
}
"""Output ports every leaf has (nav2's ``error_code_id``/``error_msg``); remap them like any output."""


@dataclass(frozen=True)
class NoParams:
    """A leaf without tuning parameters."""


class Leaf(py_trees.behaviour.Behaviour):
    """Base of every registered leaf (see the module docstring for an example).

    Class attributes:
        READS: input port name -> :class:`Port`.
        WRITES: output port name -> :class:`Port` (``error_code``/``error_msg`` are added for every leaf).
        Params: frozen dataclass of tuning values; fields without default are required in tree files.
        MOVES_ARM: when True, :meth:`terminate` stops the arm if the leaf is pre-empted.

    Args:
        name: unique instance name (shown in logs).
        params: tuning values; the class defaults when omitted.
        remap: port name -> blackboard key; ports not listed use their own name as key.
    """

    READS: ClassVar[Mapping[str, Port]] = {}
    WRITES: ClassVar[Mapping[str, Port]] = {}
    Params: ClassVar[type] = NoParams
    MOVES_ARM: ClassVar[bool] = False

    def __init__(self, name: str, params: Any = None, *, remap: Mapping[str, str] | None = None) -> None:
        super().__init__(name=name)
        self.params = self.Params() if params is None else params
        if not isinstance(self.params, self.Params):
            raise TypeError(
                f"{type(self).__name__} expects {self.Params.__name__}, got {type(params).__name__}"
            )
        remap = dict(remap or {})
        reads, writes = self.read_ports(self.params), self.output_ports(self.params)
        unknown = set(remap) - set(reads) - set(writes)
        if unknown:
            raise KeyError(f"{type(self).__name__} has no port(s) {sorted(unknown)}")
        ports = {**reads, **writes}
        self.keys: dict[str, str] = {p: remap.get(p, port.key or p) for p, port in ports.items()}
        self.bb = self.attach_blackboard_client(name=name)
        for port in reads:
            self.bb.register_key(key=port, access=Access.READ, remap_to=_absolute(self.keys[port]))
        for port in writes:
            self.bb.register_key(key=port, access=Access.WRITE, remap_to=_absolute(self.keys[port]))
        self.world: World | None = None
        self.clock: Clock | None = None
        self.feedback_message = "not started"

    @classmethod
    def read_ports(cls, params: Any) -> Mapping[str, Port]:
        """Input ports for these parameters (override for leaves whose key is a parameter)."""
        return cls.READS

    @classmethod
    def write_ports(cls, params: Any) -> Mapping[str, Port]:
        """Output ports for these parameters, without the error ports."""
        return cls.WRITES

    @classmethod
    def output_ports(cls, params: Any) -> Mapping[str, Port]:
        """All output ports: :meth:`write_ports` plus :data:`ERROR_PORTS`."""
        return {**cls.write_ports(params), **ERROR_PORTS}

    def setup(self, **kwargs: Any) -> None:
        """Receive the world, the run's clock and services (py_trees: "a simulator instance").

        Args:
            **kwargs: ``world`` (:class:`drivers.protocols.World`), ``clock`` (the run's clock) and any
                services a subclass needs; subclasses call ``super().setup(**kwargs)`` first.
        """
        self.world = kwargs.get("world")
        self.clock = kwargs.get("clock")

    def terminate(self, new_status: Status) -> None:
        """Stop the arm when a motion leaf is pre-empted (``new_status`` INVALID); never sets status."""
        if self.MOVES_ARM and new_status == Status.INVALID and self.world is not None:
            self.world.arm.stop()

    def now_s(self) -> float:
        """The run's time (s): the ``clock`` from setup, else the world's clock."""
        if self.clock is not None:
            return self.clock.now_s()
        if self.world is not None:
            return self.world.now_s()
        raise RuntimeError(f"{self.name}: setup() received neither clock nor world")

    def require(self, kwargs: Mapping[str, Any], service: str) -> Any:
        """A service from ``setup`` kwargs, with a clear error naming the leaf when it is missing."""
        if kwargs.get(service) is None:
            raise RuntimeError(f"{type(self).__name__} '{self.name}' needs setup({service}=...)")
        return kwargs[service]

    def read(self, port: str, default: Any = dataclasses.MISSING) -> Any:
        """Value of an input port; ``default`` when its key was never written (else KeyError)."""
        if port not in self.read_ports(self.params):
            raise AttributeError(f"{type(self).__name__} declares no input port '{port}'")
        if default is dataclasses.MISSING:
            return self.bb.get(port)
        return self.bb.get(port) if self.bb.exists(port) else default

    def has(self, port: str) -> bool:
        """Whether the key behind an input port has been written."""
        return bool(self.bb.exists(port))

    def write(self, port: str, value: Any) -> None:
        """Write an output port."""
        if port not in self.output_ports(self.params):
            raise AttributeError(f"{type(self).__name__} declares no output port '{port}'")
        self.bb.set(port, value, overwrite=True)

    def succeed(self, message: str) -> Status:
        """Set a stable ``feedback_message`` and return SUCCESS."""
        self.feedback_message = message
        return Status.SUCCESS

    def running(self, message: str) -> Status:
        """Set a stable ``feedback_message`` (no counters or timers in it) and return RUNNING."""
        self.feedback_message = message
        return Status.RUNNING

    def fail(self, code: ErrorCode, message: str) -> Status:
        """Write ``error_code``/``error_msg``, set ``feedback_message`` and return FAILURE."""
        self.write("error_code", code)
        self.write("error_msg", message)
        self.feedback_message = message
        return Status.FAILURE


def _absolute(key: str) -> str:
    """The blackboard's absolute name of a key (py_trees keys live under '/')."""
    return key if key.startswith("/") else "/" + key
