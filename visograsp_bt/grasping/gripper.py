"""The parallel-jaw gripper as grasp planning sees it: stroke and a box model of fingers and palm."""

from __future__ import annotations

from dataclasses import dataclass

ROBOTIQ_2F85_STROKE_M = 0.085
"""Largest opening of the Robotiq 2F-85 (m)."""


@dataclass(frozen=True)
class GripperModel:
    """Boxes of a Robotiq 2F-85-like gripper in the grasp frame (x = closing, z = approach).

    The tool centre point (TCP, the grasp frame's origin) lies between the fingertips. Each finger is a
    box outside the closing width, from the tips back to ``finger_length_m`` against the approach;
    the palm is a box behind the fingers.

    Attributes:
        stroke_m: largest opening (m).
        min_width_m: smallest object width worth grasping (m).
        width_margin_m: extra opening beyond the measured width when pre-shaping (m).
        finger_thickness_m: finger size along the closing direction (m).
        finger_width_m: finger size along the grasp frame's y (m).
        finger_length_m: finger length along the approach (m).
        palm_thickness_m: palm size along the approach (m).
        palm_width_m: palm size along the grasp frame's y (m).
        tip_past_contact_m: how far the fingertips go past the contact line along the approach, so the
            contacts lie on the pads rather than on the tip edge (m).
    """

    stroke_m: float = ROBOTIQ_2F85_STROKE_M
    min_width_m: float = 0.01
    width_margin_m: float = 0.02
    finger_thickness_m: float = 0.012
    finger_width_m: float = 0.022
    finger_length_m: float = 0.047
    palm_thickness_m: float = 0.04
    palm_width_m: float = 0.07
    tip_past_contact_m: float = 0.015

    def opening_m(self, width_m: float) -> float:
        """Pre-shape opening for an object of ``width_m``: the width plus margin, at most the stroke."""
        return min(self.stroke_m, width_m + self.width_margin_m)
