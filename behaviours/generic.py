"""Small leaves useful in any tree and in tests: blackboard checks and writes, waits, status stubs."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any

from py_trees.common import Status

from behaviours.base import ErrorCode, Leaf, Port
from visograsp_bt.executive.param_types import NON_NEGATIVE

STATUS_BY_NAME: Mapping[str, Status] = {s.name: s for s in (Status.SUCCESS, Status.FAILURE, Status.RUNNING)}
"""Statuses a stub may return, by name as written in tree files."""

TIME_EPS_S = 1e-9
"""Tolerance for comparing sums of tick periods with a duration (0.1 * 3 != 0.3 in floating point)."""


class CheckBlackboardFlag(Leaf):
    """SUCCESS if blackboard ``key`` equals ``value``, else FAILURE (also when never written). Never RUNNING.

    Usage in YAML: ``- CheckBlackboardFlag: {name: TargetHeld, key: target_held}``
    """

    @dataclass(frozen=True)
    class Params:
        """Parameters of CheckBlackboardFlag."""

        key: str
        """Blackboard key to compare (it is the leaf's only input port)."""
        value: Any = True
        """Value that means SUCCESS."""

    @classmethod
    def read_ports(cls, params: Any) -> Mapping[str, Port]:
        """One input port named after ``params.key``."""
        return {params.key: Port(object, f"compared with {params.value!r}")}

    def update(self) -> Status:
        """Compare the key's value."""
        key, value = self.params.key, self.params.value
        if self.has(key) and self.read(key) == value:
            return self.succeed(f"{key} == {value!r}")
        self.feedback_message = f"{key} != {value!r}"
        return Status.FAILURE


class SetBlackboard(Leaf):
    """Write ``value`` to blackboard ``key`` and succeed.

    Usage in YAML: ``- SetBlackboard: {name: ResetAttempts, key: grasp_attempts, value: 0}``
    """

    @dataclass(frozen=True)
    class Params:
        """Parameters of SetBlackboard."""

        key: str
        """Blackboard key to write (it is the leaf's only output port besides the error ports)."""
        value: Any = None
        """Value to write."""

    @classmethod
    def write_ports(cls, params: Any) -> Mapping[str, Port]:
        """One output port named after ``params.key``."""
        return {params.key: Port(object, "set from the tree file")}

    def update(self) -> Status:
        """Write the value."""
        self.write(self.params.key, self.params.value)
        return self.succeed(f"set {self.params.key}")


class Enabled(Leaf):
    """Condition set by the tree file: SUCCESS when ``flag`` is true, else FAILURE. A switch for a branch,
    typically ``flag: ${parameter}`` (e.g. view planning off in the fixed-view ablations).

    Usage in YAML: ``- Enabled: {name: ViewPlanningOn, flag: ${view_planning}}``
    """

    @dataclass(frozen=True)
    class Params:
        """Parameters of Enabled."""

        flag: bool
        """Whether the branch behind this condition is switched on."""

    def update(self) -> Status:
        """Return the flag."""
        if self.params.flag:
            return self.succeed("enabled")
        self.feedback_message = "disabled by the tree file"
        return Status.FAILURE


class WaitSimTime(Leaf):
    """RUNNING until ``duration_s`` of run time have passed since activation, then SUCCESS.

    Usage in YAML: ``- WaitSimTime: {name: Settle, duration_s: 0.5}``
    """

    @dataclass(frozen=True)
    class Params:
        """Parameters of WaitSimTime."""

        duration_s: Annotated[float, NON_NEGATIVE]
        """How long to wait (s of run time)."""

    def __init__(self, name: str, params: Any = None, *, remap: Mapping[str, str] | None = None) -> None:
        super().__init__(name, params, remap=remap)
        self.start_s = 0.0

    def initialise(self) -> None:
        """Start waiting now."""
        self.start_s = self.now_s()

    def update(self) -> Status:
        """Compare the elapsed run time with the duration."""
        if self.now_s() - self.start_s >= self.params.duration_s - TIME_EPS_S:
            return self.succeed("waited")
        return self.running("waiting")


class ErrorCodesPresent(Leaf):
    """SUCCESS if the ``code`` input is one of ``codes`` (ErrorCode names), else FAILURE.

    The recovery condition of nav2's ``AreErrorCodesPresent``. Its input port ``code`` reads the key
    ``error_code`` unless remapped to the key an action's ``error_code`` output was remapped to.
    Usage in YAML: ``- ErrorCodesPresent: {codes: [NO_GRASP], inputs: {code: grasp_error}}``
    """

    READS = {"code": Port(ErrorCode, "error code written by an earlier action", key="error_code")}

    @dataclass(frozen=True)
    class Params:
        """Parameters of ErrorCodesPresent."""

        codes: tuple[str, ...]
        """ErrorCode names that mean SUCCESS, e.g. [NO_GRASP, NO_IK]."""

    def __init__(self, name: str, params: Any = None, *, remap: Mapping[str, str] | None = None) -> None:
        super().__init__(name, params, remap=remap)
        unknown = [c for c in self.params.codes if c not in ErrorCode.__members__]
        if unknown:
            raise ValueError(f"unknown error code(s) {unknown}; known: {', '.join(ErrorCode.__members__)}")

    def update(self) -> Status:
        """Look the current code up."""
        code = ErrorCode(self.read("code", ErrorCode.NONE))
        if code.name in self.params.codes:
            return self.succeed(f"error {code.name} present")
        self.feedback_message = f"error {code.name} not in {list(self.params.codes)}"
        return Status.FAILURE


class StatusQueue(Leaf):
    """Return the statuses of ``queue`` one per tick, then ``eventually`` forever (test stub, mocking).

    Usage in YAML: ``- StatusQueue: {name: FakeMove, queue: [RUNNING, RUNNING], eventually: SUCCESS}``
    """

    @dataclass(frozen=True)
    class Params:
        """Parameters of StatusQueue."""

        queue: tuple[str, ...] = ()
        """Statuses (SUCCESS, FAILURE, RUNNING) returned on the first ticks of the run."""
        eventually: str = "SUCCESS"
        """Status returned once the queue is used up."""

    def __init__(self, name: str, params: Any = None, *, remap: Mapping[str, str] | None = None) -> None:
        super().__init__(name, params, remap=remap)
        names = (*self.params.queue, self.params.eventually)
        unknown = [n for n in names if n not in STATUS_BY_NAME]
        if unknown:
            raise ValueError(f"unknown status(es) {unknown}; known: {', '.join(STATUS_BY_NAME)}")
        self.ticks = 0

    def update(self) -> Status:
        """Next status of the queue."""
        queue = self.params.queue
        name = queue[self.ticks] if self.ticks < len(queue) else self.params.eventually
        self.ticks += 1
        status = STATUS_BY_NAME[name]
        if status == Status.FAILURE:
            return self.fail(ErrorCode.UNKNOWN, "scripted failure")
        self.feedback_message = f"scripted {name}"
        return status


LEAVES: tuple[type[Leaf], ...] = (
    CheckBlackboardFlag,
    SetBlackboard,
    Enabled,
    WaitSimTime,
    ErrorCodesPresent,
    StatusQueue,
)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
