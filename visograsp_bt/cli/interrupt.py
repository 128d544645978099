"""SIGTERM handled like Ctrl-C, and the exit codes of an interrupted command.

``timeout``, systemd and container runtimes stop a process with SIGTERM, whose default action kills it
on the spot: no ``result.json``, a recording without its footer, the arm left to its own safety.
Inside :func:`stop_on_signals` the first SIGINT or SIGTERM raises :class:`StopSignal` (a
``KeyboardInterrupt``) in the main thread, so the runner stops the arm, shuts the tree down and closes
the logs exactly as after Ctrl-C; a repeated signal during that clean-up is reported and ignored
(SIGKILL still ends the process at once; ``visograsp logs recover`` reads what it leaves).

Exit codes: :data:`EXIT_INTERRUPTED` (130 = 128 + SIGINT) after Ctrl-C, :data:`EXIT_TERMINATED`
(143 = 128 + SIGTERM) after SIGTERM, the shells' convention for a process ended by that signal.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType
from typing import TextIO

EXIT_INTERRUPTED = 128 + signal.SIGINT
"""Exit code of a command stopped by Ctrl-C (SIGINT)."""
EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit code of a command stopped by SIGTERM."""

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignal(KeyboardInterrupt):
    """The first SIGINT or SIGTERM inside :func:`stop_on_signals`; ``str()`` is the signal's name."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass
class SignalState:
    """Which stop signal arrived (None: none yet)."""

    received: int | None = None

    @property
    def name(self) -> str:
        """The signal's name ("SIGINT" when none arrived: a bare KeyboardInterrupt is Ctrl-C)."""
        return signal.Signals(self.received).name if self.received is not None else "SIGINT"

    @property
    def exit_code(self) -> int:
        """:data:`EXIT_TERMINATED` after SIGTERM, :data:`EXIT_INTERRUPTED` otherwise."""
        return EXIT_TERMINATED if self.received == signal.SIGTERM else EXIT_INTERRUPTED


def exit_code_for(exc: BaseException) -> int:
    """The exit code for an interruption (a :class:`StopSignal` or a bare ``KeyboardInterrupt``)."""
    return EXIT_TERMINATED if getattr(exc, "signum", None) == signal.SIGTERM else EXIT_INTERRUPTED


@contextmanager
def stop_on_signals(stream: TextIO | None = None) -> Iterator[SignalState]:
    """Turn the first SIGINT/SIGTERM into :class:`StopSignal`; ignore (and report) later ones.

    Outside the main thread (where Python cannot install handlers) this does nothing.
    """
    state = SignalState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    out = stream or sys.stderr

    def handler(signum: int, _frame: FrameType | None) -> None:
        if state.received is None:
            state.received = signum
            raise StopSignal(signum)
        name = signal.Signals(signum).name
        print(f"visograsp: {name} again: still stopping the arm and closing the logs", file=out, flush=True)

    previous = {s: signal.signal(s, handler) for s in HANDLED_SIGNALS}
    try:
        yield state
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
