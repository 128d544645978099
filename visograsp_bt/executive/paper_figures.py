"""The paper's real-robot results, Tables I and II, for side-by-side comparison with a bench.

Source: VISO-Grasp (Shi et al.), §V, Table I "Real-world experiment setups and results" (5 trials per
scene, UR10e + Robotiq 2F85) and Table II "Average performance results". Numbers copied verbatim,
including the paper's own rounding (e.g. 94.44). The paper's method names map to our trees by
:data:`PAPER_METHOD_TREES`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperCell:
    """One Table I cell: FS (of :data:`PAPER_TRIALS`), #GA and GSR (%)."""

    final_success: int
    grasp_attempts: float
    grasp_success_rate: float


@dataclass(frozen=True)
class PaperAverage:
    """One Table II row: AFSR (%), #AGA and AGSR (%)."""

    afsr: float
    aga: float
    agsr: float


@dataclass(frozen=True)
class PaperMethod:
    """A compared method of the paper: its Table I cells by scene index (1-8) and its Table II row."""

    tree: str
    scenes: dict[int, PaperCell]
    average: PaperAverage


PAPER_TRIALS = 5
"""Trials per scene and method in the paper ("FS(/5)")."""

PAPER_SCENE_PREFIX = "paper-"
"""Bundled paper scenes are named ``paper-<index>-<name>``, index as in Table I."""


def _cells(*rows: tuple[int, float, float]) -> dict[int, PaperCell]:
    return {i + 1: PaperCell(*row) for i, row in enumerate(rows)}


PAPER_METHODS: dict[str, PaperMethod] = {
    "Ours": PaperMethod(
        "viso_grasp",
        _cells(
            (5, 3.4, 88.2),
            (4, 3.0, 80.0),
            (5, 1.6, 87.5),
            (5, 2.8, 85.7),
            (5, 2.4, 100.0),
            (3, 4.0, 85.0),
            (4, 3.2, 75.0),
            (4, 3.8, 84.2),
        ),
        PaperAverage(87.50, 3.10, 83.86),
    ),
    "w/o GF": PaperMethod(
        "no_fusion",
        _cells(
            (5, 3.6, 94.44),
            (3, 3.6, 66.7),
            (5, 2.0, 90.0),
            (3, 3.4, 82.4),
            (5, 3.2, 68.8),
            (1, 4.0, 45.0),
            (4, 3.6, 83.3),
            (2, 3.8, 55.0),
        ),
        PaperAverage(70.00, 3.43, 73.19),
    ),
    "Init view": PaperMethod(
        "init_view",
        _cells(
            (5, 3.4, 88.2),
            (3, 3.0, 33.3),
            (4, 3.2, 68.8),
            (2, 3.2, 62.5),
            (3, 3.6, 88.9),
            (1, 3.6, 27.8),
            (3, 3.8, 63.2),
            (3, 4.0, 80.0),
        ),
        PaperAverage(60.00, 3.48, 64.08),
    ),
    "Top-down": PaperMethod(
        "top_down",
        _cells(
            (2, 3.6, 61.1),
            (4, 2.2, 70.0),
            (2, 2.8, 30.8),
            (4, 3.2, 62.5),
            (4, 2.6, 46.1),
            (1, 4.0, 70.0),
            (2, 4.0, 75.0),
            (2, 4.0, 45.0),
        ),
        PaperAverage(52.50, 3.30, 56.50),
    ),
    "Breyer's": PaperMethod(
        "breyer_nbv",
        _cells(
            (2, 4.0, 27.8),
            (0, 4.0, 6.3),
            (0, 4.0, 11.8),
            (1, 4.0, 18.8),
            (0, 4.0, 0.0),
            (2, 4.0, 85.0),
            (0, 4.0, 22.2),
            (0, 4.0, 21.1),
        ),
        PaperAverage(12.50, 4.00, 22.5),
    ),
}
"""The paper's methods, in Table II order reversed (best first)."""

PAPER_METHOD_TREES: dict[str, str] = {name: method.tree for name, method in PAPER_METHODS.items()}
"""Paper method name -> our tree file stem."""


def paper_method_for_tree(tree: str) -> tuple[str, PaperMethod] | None:
    """The paper's method (name, figures) a tree (file stem) reproduces, or None."""
    for name, method in PAPER_METHODS.items():
        if method.tree == tree:
            return name, method
    return None


def paper_scene_index(scene: str) -> int | None:
    """Table I's scene index of a bundled paper scene name (``paper-3-pringles`` -> 3), or None."""
    if not scene.startswith(PAPER_SCENE_PREFIX):
        return None
    head = scene[len(PAPER_SCENE_PREFIX) :].split("-", 1)[0]
    return int(head) if head.isdigit() else None
