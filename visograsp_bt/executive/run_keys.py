"""Blackboard keys a run writes before the first tick (``visograsp run``/``bench``; ``tree show`` knows them).

A light module (no simulator import), so that validating a tree file needs nothing else.
"""

from __future__ import annotations

PROVIDED_KEYS: tuple[str, ...] = ("target_label", "view_center")
"""The prompt's target label, and the workspace centre the fixed views look at."""
