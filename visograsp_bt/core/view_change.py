"""When a camera frame is a new view: the one rule used by grasp fusion, the TSDF baseline and the run's
view count (``result.json``'s ``views``).

A frame is a new view when the camera moved more than ``moved_m`` or turned more than ``turned_deg``
since the last new view, or when the scene may have changed since (a new ``epoch``, e.g. a grasp attempt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visograsp_bt.core.transforms import Mat4, rotation_angle_rad

NEW_VIEW_M = 0.01
"""A frame is a new view when the camera moved this far since the last one (m)..."""

NEW_VIEW_DEG = 3.0
"""... or turned this much (deg)."""


@dataclass(frozen=True)
class NewViewRule:
    """Thresholds of :func:`is_new_view`.

    Attributes:
        moved_m: camera translation that makes a new view (m).
        turned_deg: camera rotation that makes a new view (deg).

    """

    moved_m: float = NEW_VIEW_M
    turned_deg: float = NEW_VIEW_DEG


def is_new_view(T_world_last: Mat4, T_world_now: Mat4, rule: NewViewRule = NewViewRule()) -> bool:
    """Whether camera pose ``T_world_now`` is a new view after ``T_world_last`` (both T_world_camera)."""
    moved = float(np.linalg.norm(T_world_now[:3, 3] - T_world_last[:3, 3]))
    turned = float(np.degrees(rotation_angle_rad(T_world_last[:3, :3], T_world_now[:3, :3])))
    return moved > rule.moved_m or turned > rule.turned_deg


class ViewCounter:
    """Counts new views among a stream of camera poses.

    Args:
        rule: the thresholds.
    """

    def __init__(self, rule: NewViewRule = NewViewRule()) -> None:
        self.rule = rule
        self.count = 0
        self._last: tuple[Mat4, int] | None = None

    def accept(self, T_world_camera: Mat4, epoch: int = 0) -> bool:
        """True (and counted) for a new view, False for a repeat of the last new one in the same epoch."""
        if self._last is not None:
            T_last, epoch_last = self._last
            if epoch == epoch_last and not is_new_view(T_last, T_world_camera, self.rule):
                return False
        self._last = (np.array(T_world_camera, dtype=float), epoch)
        self.count += 1
        return True

    def reset(self) -> None:
        """Forget the views seen so far."""
        self.count = 0
        self._last = None
