"""One rule for "a new view": moved or turned beyond the thresholds, or a new epoch (a grasp attempt)."""

from __future__ import annotations

import numpy as np

from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.view_change import NEW_VIEW_DEG, NEW_VIEW_M, NewViewRule, ViewCounter, is_new_view


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def test_moved_or_turned_beyond_the_thresholds_is_a_new_view() -> None:
    T0 = make_transform(t=[0.3, 0.0, 0.5])
    assert not is_new_view(T0, make_transform(t=[0.3 + 0.5 * NEW_VIEW_M, 0.0, 0.5]))
    assert is_new_view(T0, make_transform(t=[0.3 + 1.5 * NEW_VIEW_M, 0.0, 0.5]))
    assert not is_new_view(T0, make_transform(_rot_z(0.5 * NEW_VIEW_DEG), [0.3, 0.0, 0.5]))
    assert is_new_view(T0, make_transform(_rot_z(1.5 * NEW_VIEW_DEG), [0.3, 0.0, 0.5]))
    assert not is_new_view(T0, make_transform(t=[0.35, 0.0, 0.5]), NewViewRule(moved_m=0.1))


def test_counter_counts_views_and_a_new_epoch_makes_the_same_pose_new() -> None:
    counter = ViewCounter()
    T0, T1 = make_transform(t=[0.3, 0.0, 0.5]), make_transform(t=[0.3, 0.1, 0.5])
    # Expect: first pose new, repeat not, moved pose new, same pose after an attempt (epoch 1) new
    assert [counter.accept(T0), counter.accept(T0), counter.accept(T1), counter.accept(T1, epoch=1)] == [
        True,
        False,
        True,
        True,
    ]
    assert counter.count == 3
    counter.reset()
    assert counter.count == 0 and counter.accept(T1, epoch=1)
