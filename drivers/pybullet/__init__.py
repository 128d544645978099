"""PyBullet backend: UR10e-like arm, 2F-85-like gripper, wrist RGB-D camera, scenes and the trial referee.

Importing this package imports pybullet once with the process's standard error pointed at /dev/null:
pybullet's C code prints its build banner there, which must not reach the user's terminal. Later
``import pybullet`` statements find the module loaded and print nothing.
"""

from __future__ import annotations

import ctypes
import os
import sys


def _import_pybullet_quietly() -> None:
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401

        ctypes.CDLL(None).fflush(None)  # in case C's stream is buffered (stderr usually is not)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


if "pybullet" not in sys.modules:
    _import_pybullet_quietly()
