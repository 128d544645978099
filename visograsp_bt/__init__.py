"""VISO-Grasp BT: target-driven grasping of hidden objects in clutter, as a behaviour-tree task executive."""

from pathlib import Path

__version__ = "0.1.0"

REPO_ROOT = Path(__file__).resolve().parent.parent
"""Root of the source checkout (trees/ and logs/ live here)."""
