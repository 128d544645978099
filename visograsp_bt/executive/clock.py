"""The run's clock: simulated time advanced by the runner, or the wall clock.

The runner owns the clock (see ``docs/clocks.md``). On a :class:`SimClock` it steps the world by one
period after every tick and advances the clock by the same amount, so a simulated run is deterministic
and runs as fast or as slowly as the machine allows. On a :class:`WallClock` the world moves by itself
(a robot, or the real-time simulator) and the runner waits for the next tick's deadline.

Leaves and the time-based decorators read time only through the :class:`Clock` handed to them in
``setup(clock=...)``; nothing in a tree reads :func:`time.monotonic` or sleeps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """A source of the current run time in seconds."""

    def now_s(self) -> float:
        """Seconds since the start of the run's time base."""
        ...

    def advance(self, dt_s: float) -> None:
        """Tell the clock that the world advanced by ``dt_s`` (the runner calls this after each step)."""
        ...


class SimClock:
    """Simulated time: moves only when the runner advances it, exactly one period per tick.

    Args:
        start_s: time at construction (s); usually the world's ``now_s()`` before the first tick.

    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._start_s = float(start_s)
        self._elapsed_s = 0.0

    def now_s(self) -> float:
        """Current sim time (s)."""
        return self._start_s + self._elapsed_s

    def advance(self, dt_s: float) -> None:
        """Move sim time forward by ``dt_s`` (s); negative steps are refused."""
        if dt_s < 0.0:
            raise ValueError(f"SimClock cannot go backwards (dt_s={dt_s})")
        self._elapsed_s += dt_s


class WallClock:
    """Wall time since construction; the runner waits on it between ticks (robot, real-time simulator).

    Args:
        time_source: monotonic seconds (injectable: tests drive a fake clock, nothing sleeps).
        sleep: waits the given seconds (injectable with ``time_source``).
        rate: run seconds per wall second, in (0, 1]; 1 on the robot. Below 1 the clock runs slower
            than the wall: a real-time simulator paced to it moves in slow motion, for machines that
            cannot step physics in real time (everything else stays as on the robot: the world moves
            by itself, ticks are 0.1 s of this clock apart, overruns are counted).

    Raises:
        ValueError: ``rate`` outside (0, 1].

    """

    def __init__(
        self,
        time_source: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        *,
        rate: float = 1.0,
    ) -> None:
        if not 0.0 < rate <= 1.0:
            raise ValueError(f"WallClock rate must lie in (0, 1], not {rate}")
        self._time, self._sleep, self.rate = time_source, sleep, float(rate)
        self._t0 = time_source()

    def now_s(self) -> float:
        """Run seconds since construction: wall seconds times ``rate``."""
        return (self._time() - self._t0) * self.rate

    def advance(self, dt_s: float) -> None:
        """Nothing to do: wall time advances by itself."""

    def sleep_until(self, t_s: float) -> None:
        """Wait until ``now_s() >= t_s`` (returns at once when that time has passed)."""
        remaining = t_s - self.now_s()
        if remaining > 0.0:
            self._sleep(remaining / self.rate)
