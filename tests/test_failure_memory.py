"""The failure memory: what counts as the same view, the same grasp, a repeat, and the give-up reason."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from visograsp_bt.planning.failure_memory import (
    FailedGrasp,
    NoGraspAt,
    after_removal,
    like_failed,
    repeated_failures,
    summary,
    tried_from_view,
    tried_here,
)

DOWN = (0.0, 0.0, -1.0)


def test_a_no_grasp_record_holds_at_its_view_until_the_next_attempt() -> None:
    records = [NoGraspAt(3, "green bowl", "initial", (0.2, 0.0, 0.4), attempt=1)]
    assert tried_here(records, 3, np.array([0.22, 0.0, 0.41]), attempt=1)  # within 5 cm: the same view
    assert not tried_here(records, 3, np.array([0.3, 0.0, 0.4]), attempt=1)  # another view
    assert not tried_here(records, 4, np.array([0.2, 0.0, 0.4]), attempt=1)  # another object
    assert not tried_here(records, 3, np.array([0.2, 0.0, 0.4]), attempt=2)  # an attempt since: stale
    assert tried_from_view(records, 3, "initial", 1) and not tried_from_view(records, 3, "top_down", 1)


def test_a_grasp_like_a_failed_one_is_the_same_region_from_the_same_side() -> None:
    failed = [FailedGrasp(3, (0.5, 0.0, 0.05), DOWN)]
    assert like_failed(failed, 3, np.array([0.51, 0.0, 0.05]), np.array([0.0, 0.1, -1.0]))
    assert not like_failed(failed, 3, np.array([0.55, 0.0, 0.05]), np.array(DOWN))  # elsewhere
    assert not like_failed(failed, 3, np.array([0.5, 0.0, 0.05]), np.array([1.0, 0.0, -0.3]))  # other side
    assert not like_failed(failed, 4, np.array([0.5, 0.0, 0.05]), np.array(DOWN))  # other object


def test_after_a_stop_on_the_way_every_grasp_on_the_object_repeats_it_until_a_removal() -> None:
    failed = [FailedGrasp(3, (0.5, 0.0, 0.05), DOWN, on_the_way=True), FailedGrasp(4, (0.2, 0.0, 0.05), DOWN)]
    assert like_failed(failed, 3, np.array([0.58, 0.04, 0.05]), np.array([0.0, 0.1, -1.0]))  # elsewhere
    assert like_failed(failed, 3, np.array([0.5, 0.0, 0.05]), np.array([1.0, 0.0, -0.3]))  # other side
    assert not like_failed(failed, 5, np.array([0.5, 0.0, 0.05]), np.array(DOWN))  # other object
    assert after_removal(failed) == [replace(failed[1], before_removal=True)]  # its own failure stays


def test_two_failures_on_an_object_block_it_until_another_object_is_removed() -> None:
    elsewhere, side = np.array([0.58, 0.04, 0.05]), np.array([1.0, 0.0, -0.3])
    once = [FailedGrasp(3, (0.5, 0.0, 0.05), DOWN)]
    assert not like_failed(once, 3, elsewhere, side)
    twice = [*once, FailedGrasp(3, (0.45, 0.0, 0.05), DOWN)]
    assert like_failed(twice, 3, elsewhere, side)  # any grasp on it now
    assert not like_failed(twice, 4, elsewhere, side)
    kept = after_removal(twice)
    assert not like_failed(kept, 3, elsewhere, side)  # the scene changed: try it again ...
    assert like_failed(kept, 3, np.array([0.5, 0.0, 0.05]), np.array(DOWN))  # ... but not where it failed
    assert like_failed([*kept, *once, *once], 3, elsewhere, side)  # and two new failures block it again


def test_repeated_failures_count_consecutive_alike_attempts_only() -> None:
    a, b = FailedGrasp(3, (0.5, 0.0, 0.05), DOWN), FailedGrasp(3, (0.6, 0.0, 0.05), DOWN)
    assert repeated_failures([]) == 0 and repeated_failures([a, b, a]) == 0
    assert repeated_failures([a, a, b, b]) == 2


def test_the_give_up_reason_names_objects_by_view_and_failed_attempts() -> None:
    records = [
        NoGraspAt(1, "red cup", "initial", (0.2, 0.0, 0.4), 0),
        NoGraspAt(3, "green bowl", "initial", (0.2, 0.0, 0.4), 0),
        NoGraspAt(3, "green bowl", "top_down", (0.5, 0.0, 0.5), 0),
    ]
    text = summary(records, [FailedGrasp(3, (0.5, 0.0, 0.05), DOWN)])
    assert text == (
        "no executable grasp on red cup, green bowl from the initial view; "
        "no executable grasp on green bowl from the top_down view; 1 failed grasp attempt(s)"
    )
    assert summary([], []) == "nothing recorded"
