"""Shared test fixtures."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from py_trees.blackboard import Blackboard


@pytest.fixture(autouse=True)
def clean_blackboard() -> Iterator[None]:
    """py_trees' blackboard is a process-wide singleton: every test starts and ends with an empty one."""
    Blackboard.storage.clear()
    yield
    Blackboard.storage.clear()
    Blackboard.clients.clear()
