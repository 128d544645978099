"""Run a slow service call (a VLM question) off the tick thread, so that ``update`` never blocks.

A leaf starts the call in ``initialise`` and polls it in ``update``: RUNNING until the answer is there.
With ``blocking=True`` the call runs inline instead; the simulated backends answer in microseconds and
an inline call keeps a simulated run exactly reproducible (a thread's answer would land on a tick that
depends on the machine's load).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Generic, TypeVar

T = TypeVar("T")

_EXECUTOR = ThreadPoolExecutor(max_workers=1, thread_name_prefix="visograsp-service")
"""One worker: service questions are asked one at a time, in order."""


class BackgroundCall(Generic[T]):
    """One call of ``fn``, inline or on a worker thread.

    Args:
        fn: the call, without arguments.
        blocking: run it inline (deterministic) instead of on the worker thread.
    """

    def __init__(self, fn: Callable[[], T], *, blocking: bool) -> None:
        self._future: Future[T] = Future()
        if blocking:
            try:
                self._future.set_result(fn())
            except Exception as exc:  # noqa: BLE001 - handed to the leaf through result()
                self._future.set_exception(exc)
        else:
            self._future = _EXECUTOR.submit(fn)

    def done(self) -> bool:
        """Whether the answer (or the error) is there."""
        return self._future.done()

    def result(self) -> T:
        """The answer; re-raises the call's exception. Call only when :meth:`done`."""
        return self._future.result(timeout=0)

    def cancel(self) -> None:
        """Drop the call when the leaf is pre-empted (a running HTTP request finishes unobserved)."""
        self._future.cancel()
