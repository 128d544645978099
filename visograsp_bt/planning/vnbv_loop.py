"""The V-NBV follow loop (§IV-C): build the field around the focus from O', step along it, command the arm.

One implementation for the ``MoveAlongField`` leaf and ``visograsp field eval``, so that the figures of
the evaluation come from the code the tree runs. Each control tick: :meth:`VnbvLoop.set_field` when O'
was refreshed, then :meth:`VnbvLoop.step`, which measures the camera, asks the
:class:`~visograsp_bt.planning.view_motion.FieldFollower` for the next view and sends the TCP twist that
reaches it in one tick (or stops the arm once the follower is done).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drivers.protocols import Arm
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import SceneObject
from visograsp_bt.planning.relations import RelationParams
from visograsp_bt.planning.rules import high_occluders
from visograsp_bt.planning.velocity_field import FieldParams, Hemisphere, VelocityField
from visograsp_bt.planning.view_motion import (
    FieldFollower,
    MotionParams,
    ViewStep,
    ik_reachability,
    tcp_twist,
)


def vnbv_field(
    objects: Sequence[SceneObject],
    focus_id: int | None,
    radius_m: float,
    *,
    relation_params: RelationParams | None = None,
    field_params: FieldParams | None = None,
) -> VelocityField | None:
    """The field on the hemisphere of radius ``radius_m`` around the focus, repelled by its High
    occluders (rule iv); None when the focus is not in O' or nothing is High relative to it.
    """
    by_id = {o.object_id: o for o in objects}
    if focus_id is None or focus_id not in by_id:
        return None
    occluders = [by_id[i].box for i in high_occluders(objects, focus_id, relation_params)]
    if not occluders:
        return None
    center = np.asarray(by_id[focus_id].box.center_world, dtype=float)
    return VelocityField.from_boxes(
        center,
        occluders,
        Hemisphere(center_world=center, radius_m=radius_m),
        params=field_params or FieldParams(),
    )


def camera_pose(arm: Arm) -> Mat4:
    """The wrist camera's pose in the world now."""
    return arm.tcp_pose() @ arm.T_tcp_camera


@dataclass
class VnbvLoop:
    """Field following through an arm, one :meth:`step` per control tick of ``dt_s``.

    Attributes:
        arm: the arm carrying the wrist camera.
        field: the current field (replace it with :meth:`set_field` when O' changes).
        motion: step and reachability parameters.
        dt_s: control period (s): the twist reaches the step's pose in one period.

    """

    arm: Arm
    field: VelocityField
    motion: MotionParams = MotionParams()
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        arm = self.arm
        reach = ik_reachability(
            arm.solve_ik, arm.T_tcp_camera, joint_positions=lambda: arm.joint_state().positions
        )
        self.follower = FieldFollower(self.field, is_reachable=reach, params=self.motion)
        self.motion_errors: set[str] = set()

    def set_field(self, field: VelocityField) -> None:
        """Follow a rebuilt field (the history of the follower is kept)."""
        self.field = self.follower.field = field

    def step(self) -> ViewStep:
        """Measure the camera, step along the field, and command the twist; stop the arm when done."""
        T_now = camera_pose(self.arm)
        step = self.follower.step(T_now[:3, 3], T_now)
        if step.done:
            self.arm.stop()
            return step
        state = self.arm.command_velocity(
            *tcp_twist(T_now, step.T_world_camera, self.arm.T_tcp_camera, self.dt_s)
        )
        if state.error:
            self.motion_errors.add(state.message)
        return step
