"""The Ray instance a bench runs on: a local one started for it, or an existing cluster joined.

With no address a private local instance is started (``address="local"``: never one that ``ray start``
left running): ``num_cpus`` = the bench's workers, no dashboard, no usage statistics, its temporary
folder (sockets, logs) a fresh ``/tmp/visograsp-ray-*`` removed at shutdown. ``HOST:PORT`` or ``auto``
joins a cluster started with ``ray start`` (which is left running). Either way nothing Ray prints reaches
the terminal: its log records, its notices to the driver (a worker died) and what its processes print
while starting go to the bench folder's ``ray.log``.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import ray

from visograsp_bt.errors import UserInputError

RAY_LOG = "ray.log"
"""Ray's own output during the bench's sessions, in the bench folder (appended)."""
AUTO_ADDRESS = "auto"
CONNECT_CHECK_S = 5.0
"""A cluster address must accept a TCP connection within this time (Ray itself retries for minutes)."""
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}
"""Set while a local instance starts (its processes inherit them)."""


@dataclass
class RayCluster:
    """The Ray instance of a bench session.

    Attributes:
        address: the GCS address (``HOST:PORT``).
        local: started for this bench (and shut down after it).
        start_s: seconds ``ray.init`` took.
        max_trials: trials at a time; None for as many as the cluster has CPUs (read on every call of
            :meth:`slots`, so nodes that join are used).
        temp_dir: the local instance's temporary folder (removed at shutdown); None when joined.

    """

    address: str
    local: bool
    start_s: float
    max_trials: int | None
    temp_dir: str | None = None

    def slots(self) -> int:
        """Trials to keep running at once (at least 1)."""
        if self.max_trials is not None:
            return self.max_trials
        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def describe(self) -> dict[str, object]:
        """The session entry's engine fields."""
        return {
            "engine": f"ray {ray.__version__}",
            "ray_address": self.address,
            "ray_local": self.local,
            "ray_start_s": round(self.start_s, 3),
            "cluster_cpus": ray.cluster_resources().get("CPU", 0),
        }


def check_address(address: str) -> None:
    """Refuse an address that is neither ``auto`` nor a reachable ``HOST:PORT``.

    Raises:
        UserInputError: malformed, or nothing accepts a connection there within :data:`CONNECT_CHECK_S`.

    """
    if address == AUTO_ADDRESS:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserInputError(
            f"--address {address!r}: expected HOST:PORT (the head's GCS port, 6379 by default) or auto"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_CHECK_S).close()
    except OSError as exc:
        raise UserInputError(
            f"--address {address}: no Ray head there ({exc.strerror or exc}); start one with ray start --head"
        ) from exc


@contextmanager
def _fd_output_to(log: TextIO) -> Iterator[None]:
    """Point file descriptors 1 and 2 at ``log`` (Ray's C++ code and child processes write there)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    try:
        yield
    finally:
        log.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])


@contextmanager
def _ray_logging_to(log: TextIO) -> Iterator[None]:
    """Ray's ``ray`` logger writes to ``log`` only (not to the terminal)."""
    logger = logging.getLogger("ray")
    handler = logging.StreamHandler(log)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    saved = (logger.handlers[:], logger.propagate, logger.level)
    logger.handlers, logger.propagate = [handler], False
    logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.handlers, logger.propagate = saved[0], saved[1]
        logger.setLevel(saved[2])


@contextmanager
def ray_cluster(log_dir: Path, *, workers: int | None, address: str | None) -> Iterator[RayCluster]:
    """Start a local Ray instance (``address`` None) or join a cluster, for the ``with`` block.

    A process that is already connected to Ray (an embedding program, a test) keeps its connection:
    the bench uses it and does not shut it down.

    Args:
        log_dir: where ``ray.log`` goes (the bench folder).
        workers: the local instance's CPUs (default 1); on a cluster, trials at a time (default: its CPUs).
        address: ``HOST:PORT`` or ``auto``; None for a local instance.

    Raises:
        UserInputError: bad ``workers`` or ``address``, or Ray did not start or connect.

    """
    if workers is not None and workers < 1:
        raise UserInputError(f"bench: --workers must be at least 1, got {workers}")
    if ray.is_initialized():
        yield RayCluster(ray.get_runtime_context().gcs_address, False, 0.0, workers)
        return
    if address is not None:
        check_address(address)
    log_dir.mkdir(parents=True, exist_ok=True)
    temp_dir = None if address is not None else tempfile.mkdtemp(prefix="visograsp-ray-")
    with open(log_dir / RAY_LOG, "a", encoding="utf-8") as log, _ray_logging_to(log):
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        log.write(f"--- {stamp} ray {ray.__version__}, address {address or 'local'}\n")
        log.flush()
        t0 = time.perf_counter()
        saved_env = {k: os.environ.get(k) for k in RAY_ENV}
        try:
            os.environ.update(RAY_ENV)
            with _fd_output_to(log):
                ray.init(
                    address=address or "local",
                    num_cpus=(workers or 1) if address is None else None,
                    include_dashboard=False if address is None else None,
                    log_to_driver=False,
                    logging_level=logging.INFO,
                    configure_logging=False,
                    _temp_dir=temp_dir,
                )
        except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
            where = f"the local Ray instance (its files: {temp_dir})" if temp_dir else f"--address {address}"
            raise UserInputError(
                f"{where}: Ray did not start: {exc} (details in {log_dir / RAY_LOG})"
            ) from exc
        finally:
            for key, value in saved_env.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
        cluster = RayCluster(
            ray.get_runtime_context().gcs_address,
            address is None,
            time.perf_counter() - t0,
            workers if address is not None else (workers or 1),
            temp_dir,
        )
        try:
            with redirect_stdout(log):  # Ray's driver prints its notices (a worker died) on sys.stdout
                yield cluster
        finally:
            with _fd_output_to(log):
                ray.shutdown()
            if temp_dir is not None:
                shutil.rmtree(temp_dir, ignore_errors=True)
