"""Cancelling a blocking service call (a VLM question over HTTP) from another thread.

The thread that runs the call enters a :class:`CancelScope`; code deep inside the call (the HTTP
transport) looks the scope up with :func:`current_scope` and registers how to abort what it is blocked
on (shut its socket down). Whoever owns the call (a leaf, or shutdown) calls :meth:`CancelScope.cancel`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar


class CancelScope:
    """A cancellation flag with abort callbacks; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._aborts: dict[int, Callable[[], None]] = {}
        self._next_key = 0

    @property
    def cancelled(self) -> bool:
        """Whether :meth:`cancel` was called."""
        return self._event.is_set()

    def cancel(self) -> None:
        """Set the flag and run every registered abort once (errors in an abort are ignored)."""
        with self._lock:
            if self._event.is_set():
                return
            self._event.set()
            aborts = list(self._aborts.values())
            self._aborts.clear()
        for abort in aborts:
            try:
                abort()
            except OSError:
                pass

    def on_cancel(self, abort: Callable[[], None]) -> Callable[[], None]:
        """Register ``abort`` (run at once if already cancelled); returns the function that unregisters it."""
        with self._lock:
            if not self._event.is_set():
                key = self._next_key
                self._next_key += 1
                self._aborts[key] = abort
                return lambda: self._unregister(key)
        abort()
        return lambda: None

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True when cancelled meanwhile (returns at once then)."""
        return self._event.wait(max(0.0, seconds))

    def _unregister(self, key: int) -> None:
        with self._lock:
            self._aborts.pop(key, None)


_CURRENT: ContextVar[CancelScope | None] = ContextVar("visograsp_cancel_scope", default=None)


def current_scope() -> CancelScope | None:
    """The scope of the call running on this thread (None outside any)."""
    return _CURRENT.get()


@contextmanager
def entered(scope: CancelScope) -> Iterator[CancelScope]:
    """Make ``scope`` the current one for the duration of the block."""
    token = _CURRENT.set(scope)
    try:
        yield scope
    finally:
        _CURRENT.reset(token)
