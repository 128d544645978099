"""The run's clock: simulated time advanced by the runner, or the wall clock on hardware.

Leaves and the sim-clock decorators read time only through a :class:`Clock` handed to them in
``setup(clock=...)``; nothing in a tree reads :func:`time.monotonic` directly, so a simulated run is
deterministic and can run faster or slower than real time.
"""

from __future__ import annotations

import time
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
    """Monotonic wall time since construction, for runs on hardware (the world's ``step`` sleeps)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        """Wall seconds since construction."""
        return time.monotonic() - self._t0

    def advance(self, dt_s: float) -> None:
        """Nothing to do: wall time advances by itself while the world sleeps in ``step``."""
