"""Run a slow service call (a VLM question, an AMOV3D update) off the tick thread, so ``update`` never blocks.

A leaf starts the call in ``initialise`` and polls it in ``update``: RUNNING until the answer is there.
With ``blocking=True`` the call runs inline instead; the simulated backends answer in microseconds and
an inline call keeps a simulated run exactly reproducible (a thread's answer would land on a tick that
depends on the machine's load).

Calls run one at a time, in order, on one daemon worker thread (an unfinished call never holds the
process at exit). Each call runs inside its own :class:`~visograsp_bt.core.cancel.CancelScope`:
:meth:`BackgroundCall.cancel` (a pre-empted leaf) and :func:`cancel_all` (shutdown) abort a running HTTP
request at once instead of letting it finish unobserved.
"""

from __future__ import annotations

import atexit
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Generic, TypeVar

from visograsp_bt.core.cancel import CancelScope, entered

T = TypeVar("T")

_Job = tuple[Future[object], CancelScope, Callable[[], object]]


class _Worker:
    """One daemon thread that runs the submitted calls in order."""

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue[_Job] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.live: set[CancelScope] = set()

    def submit(self, future: Future[object], scope: CancelScope, fn: Callable[[], object]) -> None:
        with self._lock:
            self.live.add(scope)
            self._jobs.put((future, scope, fn))
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="visograsp-service", daemon=True)
                self._thread.start()
        time.sleep(0)  # hand the GIL to the worker now: a quick call is then done by the next tick

    def _run(self) -> None:
        while True:
            future, scope, fn = self._jobs.get()
            if scope.cancelled:
                future.cancel()
            if not future.set_running_or_notify_cancel():
                self._forget(scope)
                continue
            try:
                with entered(scope):
                    result = fn()
            except BaseException as exc:  # noqa: BLE001 - handed to the leaf through result()
                future.set_exception(exc)
            else:
                future.set_result(result)
            finally:
                self._forget(scope)

    def _forget(self, scope: CancelScope) -> None:
        with self._lock:
            self.live.discard(scope)

    def cancel_all(self) -> int:
        with self._lock:
            scopes = list(self.live)
        for scope in scopes:
            scope.cancel()
        return len(scopes)


_WORKER = _Worker()


def cancel_all() -> int:
    """Cancel every queued or running background call (shutdown); returns how many were live."""
    return _WORKER.cancel_all()


atexit.register(cancel_all)


class BackgroundCall(Generic[T]):
    """One call of ``fn``, inline or on the worker thread.

    Args:
        fn: the call, without arguments.
        blocking: run it inline (deterministic) instead of on the worker thread.
    """

    def __init__(self, fn: Callable[[], T], *, blocking: bool) -> None:
        self._future: Future[T] = Future()
        self._scope = CancelScope()
        if blocking:
            try:
                with entered(self._scope):
                    self._future.set_result(fn())
            except Exception as exc:  # noqa: BLE001 - handed to the leaf through result()
                self._future.set_exception(exc)
        else:
            _WORKER.submit(self._future, self._scope, fn)  # type: ignore[arg-type]

    def done(self) -> bool:
        """Whether the answer (or the error) is there."""
        return self._future.done()

    def result(self) -> T:
        """The answer; re-raises the call's exception. Call only when :meth:`done`."""
        return self._future.result(timeout=0)

    def cancel(self) -> None:
        """Drop the call (pre-empted leaf, shutdown): a queued call never starts, a running one aborts."""
        self._future.cancel()
        self._scope.cancel()
