"""Entry point of a bench trial process, kept free of heavy imports.

The job arrives pickled and is unpickled only after the process's stdout and stderr point at the
trial's ``worker.log``, so nothing a library prints on import (pybullet's build banner) reaches the
terminal and the bench's progress bar. Ctrl-C is ignored here: the parent terminates its trials.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from pathlib import Path


def job_process_main(log_path: str, job_pickle: bytes) -> None:
    """Redirect output to ``log_path``, then run the pickled :class:`~visograsp_bt.executive.bench.Job`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w", encoding="utf-8") as log:
        os.dup2(log.fileno(), sys.stdout.fileno())
        os.dup2(log.fileno(), sys.stderr.fileno())
        from visograsp_bt.executive.bench import run_job

        run_job(pickle.loads(job_pickle))
