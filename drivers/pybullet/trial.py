"""One simulated trial's setup: the world, the settled scene, the referee, the arm at the initial view.

The initial view looks at the cell's workspace centre (``SimWorldConfig.workspace_center_world``: the
simulated table's centre, never where the scene's objects are) from 45 deg elevation on the robot's
side, with a seeded jitter of elevation and azimuth so that trials with different seeds start from slightly
different views, as a real arm's start pose varies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from drivers.pybullet.referee import Referee, RefereeConfig
from drivers.pybullet.scene_builder import (
    INITIAL_VIEW_RADIUS_M,
    MAX_SPAWN_PENETRATION_M,
    SettleReport,
    SettleSettings,
    SpawnedScene,
    choose_hidden_target,
    settle,
    spawn_scene,
)
from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, INITIAL_ELEVATION_DEG, view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.schema import Scene


@dataclass(frozen=True)
class InitialViewSettings:
    """Where the wrist camera starts.

    Attributes:
        radius_m: distance from the workspace centre (m).
        elevation_deg: elevation above the horizontal (paper: 45 deg).
        azimuth_deg: azimuth about world z (180: from the robot's -x side).
        jitter_deg: uniform jitter (+-) of elevation and azimuth, drawn from the trial seed (deg).

    """

    radius_m: float = INITIAL_VIEW_RADIUS_M
    elevation_deg: float = INITIAL_ELEVATION_DEG
    azimuth_deg: float = INITIAL_AZIMUTH_DEG
    jitter_deg: float = 2.0


@dataclass(frozen=True)
class TrialSettings:
    """Everything :meth:`SimTrial.create` needs besides the scene and the seed.

    Attributes:
        view: the initial view.
        settle: when the scene counts as at rest.
        referee: the referee's thresholds.
        max_penetration_m: deepest overlap of two bodies at spawn before the scene is refused (m).

    """

    view: InitialViewSettings = field(default_factory=InitialViewSettings)
    settle: SettleSettings = field(default_factory=SettleSettings)
    referee: RefereeConfig = field(default_factory=RefereeConfig)
    max_penetration_m: float = MAX_SPAWN_PENETRATION_M


@dataclass
class SimTrial:
    """A ready trial: the arm at the initial view over a settled scene.

    Attributes:
        scene: the scene file.
        world: the simulated robot cell (what the decision logic may use: arm, gripper, camera, clock).
        spawned: the scene's bodies.
        referee: the ground-truth referee (for the trial runner and evaluation only).
        settle_report: how the scene settled.
        T_world_camera_initial: the initial camera pose.
        workspace_center_world: the point the views aim at (from the world's table configuration).

    """

    scene: Scene
    world: SimWorld
    spawned: SpawnedScene
    referee: Referee
    settle_report: SettleReport
    T_world_camera_initial: Mat4
    workspace_center_world: NDArray[np.float64]

    @staticmethod
    def create(
        scene: Scene,
        *,
        seed: int,
        world_config: SimWorldConfig | None = None,
        settings: TrialSettings | None = None,
        hidden_target: bool = False,
    ) -> SimTrial:
        """Build the world, spawn and settle the scene, put the camera at the initial view.

        Args:
            scene: the validated scene.
            seed: seeds the world (depth noise) and the initial-view jitter.
            world_config: world settings (defaults of :class:`SimWorldConfig`).
            settings: initial view, settling and referee settings.
            hidden_target: replace the scene's target by the object least visible from the initial view
                after settling (random scenes, whose generators leave the target as a placeholder).

        Returns:
            The trial; call ``trial.world.close()`` when done.

        Raises:
            UserInputError: objects interpenetrate at spawn, an object fell off the table while settling,
                or the initial view is out of reach.

        """
        settings = settings or TrialSettings()
        world_config = world_config or SimWorldConfig()
        world = SimWorld(world_config, seed)
        center = np.asarray(world_config.workspace_center_world, dtype=float)
        try:
            T_world_camera = initial_camera_pose(center, settings.view, np.random.default_rng(seed))
            q = world.arm.solve_ik(world.camera_pose_to_tcp(T_world_camera))
            if q is None:
                raise UserInputError(f"scene '{scene.name}': the initial view is out of the arm's reach")
            world.teleport_to_joints(q)
            spawned = spawn_scene(world.client_id, scene, max_penetration_m=settings.max_penetration_m)
            report = settle(world.client_id, spawned, settings=settings.settle)
            if hidden_target:
                label = choose_hidden_target(
                    world.client_id, spawned, world.camera.pose(), world.camera.intrinsics
                )
                scene = scene.with_target(label)
                spawned = SpawnedScene(scene=scene, table_id=spawned.table_id, body_ids=spawned.body_ids)
            world.camera.set_instance_metadata(spawned.instance_metadata())
            referee = Referee(
                world.client_id,
                spawned,
                robot_body_id=world.robot_body_id,
                finger_link_ids=world.finger_link_ids,
                gripper_link_ids=world.gripper_link_ids,
                config=settings.referee,
            )
        except BaseException:
            world.close()
            raise
        return SimTrial(scene, world, spawned, referee, report, world.camera.pose(), center)


def initial_camera_pose(
    workspace_center_world: NDArray[np.float64], view: InitialViewSettings, rng: np.random.Generator
) -> Mat4:
    """Return the jittered initial ``T_world_camera`` looking at the workspace centre."""
    d_el, d_az = rng.uniform(-view.jitter_deg, view.jitter_deg, size=2)
    return view_on_sphere(
        workspace_center_world, view.radius_m, view.elevation_deg + d_el, view.azimuth_deg + d_az
    )
