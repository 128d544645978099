"""Every shipped tree file loads and builds (nav2's TestBTXMLFiles), and says what it does."""

from __future__ import annotations

from pathlib import Path

import pytest

from visograsp_bt import REPO_ROOT
from visograsp_bt.executive.loader import load_tree
from visograsp_bt.executive.sim_trial_run import PROVIDED_KEYS

LIBRARIES = ("common.yaml", "grasp_and_release.yaml")
"""Files without a root, included by the strategies."""
TREES = sorted(p for p in (REPO_ROOT / "trees").glob("*.yaml") if p.name not in LIBRARIES)


def test_the_paper_strategies_are_shipped() -> None:
    names = {p.stem for p in TREES}
    assert {"viso_grasp", "no_fusion", "init_view", "top_down"} <= names


@pytest.mark.parametrize("path", TREES, ids=[p.stem for p in TREES])
def test_tree_loads_with_header_comment(path: Path) -> None:
    tree = load_tree(path, provided_keys=PROVIDED_KEYS)
    assert tree.description.strip(), f"{path.name} must open with a comment saying what strategy it encodes"
    assert tree.leaves


def test_ablations_differ_only_in_parameters() -> None:
    params = {p.stem: load_tree(p, provided_keys=PROVIDED_KEYS).parameters for p in TREES}
    assert params["viso_grasp"]["fuse"] is True and params["no_fusion"]["fuse"] is False
    assert params["no_fusion"]["kappa_criterion"] is False and params["no_fusion"]["kappa_max"] == 30.0
    assert params["init_view"]["view_planning"] is False
    assert params["top_down"]["start_view"] == "top_down"
