"""The paper's metrics (§V) on hand-computed examples, and Table I -> Table II of the paper itself."""

from __future__ import annotations

import pytest

from visograsp_bt.executive.metrics import (
    SceneMetrics,
    final_success,
    grasp_success_rate,
    mean_grasp_attempts,
    scene_metrics,
    tree_metrics,
)
from visograsp_bt.executive.paper_figures import PAPER_METHODS, PAPER_TRIALS, paper_scene_index


def trial(success: bool, attempts: int, successes: int) -> dict[str, object]:
    return {"final_success": success, "grasp_attempts": attempts, "grasp_successes": successes}


# Five trials of one scene: three reach the target after 2, 3 and 4 attempts, two are aborted.
SCENE = [
    trial(True, 2, 2),  # one occluder removed, then the target
    trial(True, 3, 2),  # one failed grasp
    trial(True, 4, 3),
    trial(False, 4, 0),  # four failed grasps: aborted
    trial(False, 1, 1),  # an occluder lifted, then out of time
]


def test_scene_metrics_by_hand() -> None:
    assert final_success(SCENE) == 3
    # #GA over the successful trials only: (2 + 3 + 4) / 3
    assert mean_grasp_attempts(SCENE) == pytest.approx(3.0)
    # GSR pooled over all trials: (2 + 2 + 3 + 0 + 1) / (2 + 3 + 4 + 4 + 1) = 8 / 14
    assert grasp_success_rate(SCENE) == pytest.approx(100.0 * 8 / 14)
    cell = scene_metrics(SCENE)
    assert (cell.trials, cell.final_success) == (5, 3)
    assert cell.final_success_rate == pytest.approx(60.0)


def test_undefined_values_are_none() -> None:
    failed = [trial(False, 4, 0), trial(False, 2, 1)]
    assert mean_grasp_attempts(failed) is None
    assert grasp_success_rate(failed) == pytest.approx(100.0 / 6)
    idle = [trial(False, 0, 0)]
    assert grasp_success_rate(idle) is None
    assert scene_metrics(idle) == SceneMetrics(1, 0, None, None)


def test_tree_metrics_average_over_defined_scenes() -> None:
    cells = [
        scene_metrics(SCENE),  # FS 3/5, #GA 3.0, GSR 57.14
        scene_metrics([trial(True, 1, 1), trial(True, 1, 1)]),  # FS 2/2, #GA 1.0, GSR 100
        scene_metrics([trial(False, 4, 0), trial(False, 0, 0)]),  # FS 0/2, no #GA, GSR 0
        scene_metrics([trial(False, 0, 0)]),  # FS 0/1, neither #GA nor GSR
    ]
    row = tree_metrics(cells)
    assert row.scenes == 4
    assert row.afsr == pytest.approx((60.0 + 100.0 + 0.0 + 0.0) / 4)
    assert row.aga == pytest.approx((3.0 + 1.0) / 2)
    assert row.agsr == pytest.approx((100.0 * 8 / 14 + 100.0 + 0.0) / 3)
    assert tree_metrics([]).afsr is None


def paper_cells(method: str) -> list[SceneMetrics]:
    return [
        SceneMetrics(PAPER_TRIALS, c.final_success, c.grasp_attempts, c.grasp_success_rate)
        for c in PAPER_METHODS[method].scenes.values()
    ]


@pytest.mark.parametrize("method", list(PAPER_METHODS))
def test_paper_afsr_is_the_mean_of_table_one(method: str) -> None:
    """Table II's AFSR is exactly the mean of Table I's FS/5 for every method."""
    assert len(PAPER_METHODS[method].scenes) == 8
    assert tree_metrics(paper_cells(method)).afsr == pytest.approx(PAPER_METHODS[method].average.afsr)


def test_paper_table_two_other_columns_are_not_all_plain_means() -> None:
    """#AGA and AGSR of Table II are plain means of Table I for some methods, not for 'Ours'.

    Ours: mean #GA = 24.2 / 8 = 3.025 (paper 3.10), mean GSR = 685.6 / 8 = 85.7 (paper 83.86).
    Init view: 3.475 (paper 3.48) and 64.09 (paper 64.08) agree to the paper's rounding.
    """
    ours = tree_metrics(paper_cells("Ours"))
    assert ours.aga == pytest.approx(3.025)
    assert ours.agsr == pytest.approx(85.7)
    assert ours.aga != pytest.approx(PAPER_METHODS["Ours"].average.aga, abs=0.01)
    init = tree_metrics(paper_cells("Init view"))
    assert init.aga == pytest.approx(PAPER_METHODS["Init view"].average.aga, abs=0.01)
    assert init.agsr == pytest.approx(PAPER_METHODS["Init view"].average.agsr, abs=0.01)


def test_paper_ga_column_counts_all_attempts_of_the_five_trials() -> None:
    """For 'Ours', #GA x 5 attempts at rate GSR give a whole number of successful grasps in every scene.

    So the paper's Table I #GA is all attempts of the five trials / 5 (failed trials included), and its
    GSR is pooled over the trials — our GSR; our #GA follows the text (successful trials only).
    """
    for cell in PAPER_METHODS["Ours"].scenes.values():
        attempts = round(cell.grasp_attempts * PAPER_TRIALS)
        successes = cell.grasp_success_rate / 100.0 * attempts
        assert successes == pytest.approx(round(successes), abs=0.02)


def test_paper_scene_index() -> None:
    assert paper_scene_index("paper-3-pringles") == 3
    assert paper_scene_index("random-pile-3") is None
