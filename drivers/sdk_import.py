"""Optional vendor SDK imports: core code never imports them; each hardware driver asks for its SDK here."""

from __future__ import annotations

import importlib
from types import ModuleType


class DriverUnavailableError(RuntimeError):
    """A hardware SDK is not installed (install the ``robot`` extra)."""


def import_sdk(module: str, package: str) -> ModuleType:
    """Import an optional vendor SDK module, or explain how to install it.

    Args:
        module: the import name (``rtde_control``, ``pyorbbecsdk``, ``pyrealsense2``).
        package: the PyPI package that provides it.

    Raises:
        DriverUnavailableError: the module is not installed.

    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise DriverUnavailableError(
            f"the '{module}' module is missing: install {package} (pip install -e \".[robot]\")"
        ) from None
