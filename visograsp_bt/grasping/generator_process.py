"""A grasp generator that runs in a process of its own, so grasp generation and AMOV3D use two cores.

Python threads share one interpreter lock: ticked together by a ``Concurrent`` node, AMOV3D and grasp
generation (both mostly short numpy calls) wait for each other's lock more than they run. Here the
generator lives in a child process; :meth:`GeneratorProcess.generate` sends the frame down a pipe and
waits for the grasps, and the waiting thread holds no lock. The child computes exactly what the wrapped
generator computes in the parent (same object, pickled once at start; frames and grasps are plain
arrays), so a run gives the same grasps either way.

The child ignores Ctrl-C (the terminal signals the whole process group; the parent stops the run and
closes the child), and ends when its pipe closes: when :meth:`close` is called or the parent dies.
"""

from __future__ import annotations

import multiprocessing
import signal
import threading
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection
from types import TracebackType

from threadpoolctl import threadpool_limits

from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame
from visograsp_bt.grasping.generator import GraspGenerator

CLOSE_TIMEOUT_S = 5.0
"""How long :meth:`GeneratorProcess.close` waits for the child to end before terminating it (s)."""


@dataclass(frozen=True)
class _Failure:
    """What the child sends back when the generator raised: the exception, formatted."""

    text: str


def _serve(conn: Connection, generator: GraspGenerator, blas_threads: int) -> None:
    """The child's loop: ``(frame, roi)`` in, :class:`GraspSet` (or :class:`_Failure`) out, until None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        while True:
            try:
                request = conn.recv()
            except EOFError:  # the parent closed its end or died
                return
            if request is None:
                return
            frame, roi = request
            try:
                reply: GraspSet | _Failure = generator.generate(frame, roi=roi)
            except Exception:  # noqa: BLE001 - handed to the parent, which raises it in the tick
                reply = _Failure(traceback.format_exc(limit=8))
            conn.send(reply)


class GeneratorProcess:
    """Runs ``generator`` in a child process; satisfies :class:`GraspGenerator`. Close it when done."""

    def __init__(self, generator: GraspGenerator, *, blas_threads: int = 1) -> None:
        """Start the child (``spawn``: a fresh interpreter, about a second) with a copy of ``generator``.

        Args:
            generator: any picklable generator (the geometric one, or the learned one with its network).
            blas_threads: BLAS threads in the child (as the tree runner limits the parent's).

        """
        self._num_bins = generator.num_bins
        context = multiprocessing.get_context("spawn")
        self._conn, child_end = context.Pipe()
        self._process = context.Process(
            target=_serve, args=(child_end, generator, blas_threads), name="visograsp-grasps", daemon=True
        )
        self._process.start()
        child_end.close()
        self._lock = threading.Lock()

    @property
    def num_bins(self) -> int:
        """K, as the wrapped generator's."""
        return self._num_bins

    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        """The wrapped generator's grasps on ``frame``, computed in the child.

        Raises:
            RuntimeError: the child has ended (or was closed), or the generator raised there (its
                traceback in the message).

        """
        with self._lock:
            try:
                self._conn.send((frame, roi))
                reply = self._conn.recv()
            except (EOFError, OSError) as exc:
                code = self._process.exitcode
                raise RuntimeError(f"the grasp generator process has ended (exit code {code})") from exc
        if isinstance(reply, _Failure):
            raise RuntimeError(f"grasp generation failed in its process:\n{reply.text}")
        assert isinstance(reply, GraspSet)
        return reply

    def close(self) -> None:
        """Ask the child to end, wait for it (terminate it after :data:`CLOSE_TIMEOUT_S`); idempotent."""
        with self._lock:
            if not self._conn.closed:
                try:
                    self._conn.send(None)
                except OSError:  # already gone
                    pass
                self._conn.close()
        self._process.join(CLOSE_TIMEOUT_S)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(CLOSE_TIMEOUT_S)

    def __enter__(self) -> GeneratorProcess:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
