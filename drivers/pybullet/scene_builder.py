"""Put a scene file into a PyBullet world: spawn the table and objects, settle them, measure visibility.

The initial view of every trial looks at the *workspace centre*: the mean xy of the objects' file
positions, at :data:`WORKSPACE_CENTER_HEIGHT_M` above the table. The experimenter sets the clutter up
there; it says nothing about where the target is, so the decision logic may use it like a real robot's
configured workspace.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from drivers.pybullet.objects import (
    ContactSettings,
    ShapeSettings,
    create_drop_box,
    create_object,
    create_table,
)
from drivers.pybullet.rendering import RenderSettings, render
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, INITIAL_ELEVATION_DEG, view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.schema import TABLE_SIZE_M, Scene

INITIAL_VIEW_RADIUS_M = 0.5
"""Distance of the initial 45 deg view from the workspace centre (m): a 0.4 m wide clutter fits the image."""

WORKSPACE_CENTER_HEIGHT_M = 0.05
"""Height of the workspace centre above the table top (m): about the middle of tabletop clutter."""

PARKING_POSITION_M = (0.0, 0.0, -50.0)
"""Where bodies are moved while another object's unoccluded silhouette is rendered (far below the table)."""

MAX_SPAWN_PENETRATION_M = 0.010
"""Deepest overlap of two solids (or a solid and the table) a scene file may have at spawn (m).

Physics pushes small overlaps apart in the first steps; deeper ones are two solids in the same place.
10 mm because the frozen paper scenes overlap by up to 9.7 mm (paper-4: tea box and yellow box;
paper-5: brown box and white bowl 6.5 mm). Generated scenes are held to :data:`GENERATED_PENETRATION_M`.
An object resting inside a container touches none of its convex parts, so it does not count."""

GENERATED_PENETRATION_M = 0.001
"""Deepest overlap at spawn that the scene generators accept for their own draws (m)."""

TABLE_LABEL = "table"
"""How the table is named in interpenetration messages."""


@dataclass(frozen=True)
class SpawnedScene:
    """The bodies of a spawned scene.

    Attributes:
        scene: the scene file they came from.
        table_id: body id of the table.
        body_ids: object label -> body id, in file order.

    """

    scene: Scene
    table_id: int
    body_ids: dict[str, int]

    def label_of(self, body_id: int) -> str | None:
        """The label of an object body (None for the table, the robot or anything else)."""
        for label, b in self.body_ids.items():
            if b == body_id:
                return label
        return None

    def instance_metadata(self) -> dict[int, dict[str, str]]:
        """Body id -> what a perfect detector would name (label, color, pattern, shape), for the camera."""
        out: dict[int, dict[str, str]] = {}
        for obj in self.scene.objects:
            out[self.body_ids[obj.label]] = {
                "label": obj.label,
                "color": obj.color_name,
                "pattern": obj.pattern,
                "shape": obj.shape,
            }
        return out

    @property
    def target_body_id(self) -> int:
        """Body id of the scene's target."""
        return self.body_ids[self.scene.target]


@dataclass(frozen=True)
class Penetration:
    """Two bodies that overlap at spawn.

    Attributes:
        first: label of one object.
        second: label of the other (or ``"table"``).
        depth_m: how deep they overlap (m, positive).

    """

    first: str
    second: str
    depth_m: float


def spawn_penetrations(
    client_id: int, spawned: SpawnedScene, *, min_depth_m: float = 1e-4
) -> list[Penetration]:
    """Pairs of spawned bodies (objects, table) overlapping by more than ``min_depth_m``, deepest first.

    Uses PyBullet's narrow phase (``getClosestPoints`` with zero distance) on the bodies as spawned,
    before any physics step; compounds (cups, bowls) are tested part by part.
    """
    bodies = [*spawned.body_ids.items(), (TABLE_LABEL, spawned.table_id)]
    out = []
    for i, (label_a, a) in enumerate(bodies):
        for label_b, b in bodies[i + 1 :]:
            points = pb.getClosestPoints(a, b, 0.0, physicsClientId=client_id)
            depth = -min((float(p[8]) for p in points), default=0.0)
            if depth > min_depth_m:
                out.append(Penetration(label_a, label_b, depth))
    return sorted(out, key=lambda p: -p.depth_m)


def check_spawn_penetration(client_id: int, spawned: SpawnedScene, tolerance_m: float) -> None:
    """Refuse a scene whose bodies overlap at spawn by more than ``tolerance_m``.

    Raises:
        UserInputError: naming the scene, both objects and the depth.

    """
    bad = [p for p in spawn_penetrations(client_id, spawned) if p.depth_m > tolerance_m]
    if bad:
        pairs = "; ".join(f"'{p.first}' and '{p.second}' by {1000.0 * p.depth_m:.1f} mm" for p in bad)
        raise UserInputError(
            f"scene '{spawned.scene.name}': objects interpenetrate at spawn ({pairs}; tolerance "
            f"{1000.0 * tolerance_m:.1f} mm); move them apart (field 'position' or 'size')"
        )


@dataclass(frozen=True)
class SettleSettings:
    """When a settling scene counts as at rest.

    Attributes:
        max_time_s: give up after this much sim time (the scene is then reported as not at rest).
        linear_tol_mps: every object slower than this ...
        angular_tol_radps: ... and turning slower than this ...
        rest_time_s: ... for this long counts as at rest.
        off_table_margin_m: an object whose centre is below the table top by more than this, or outside
            the table's footprint, fell off.

    """

    max_time_s: float = 3.0
    linear_tol_mps: float = 0.005
    angular_tol_radps: float = 0.05
    rest_time_s: float = 0.1
    off_table_margin_m: float = 0.01


@dataclass(frozen=True)
class SettleReport:
    """Outcome of :func:`settle`.

    Attributes:
        sim_time_s: simulated time spent settling.
        at_rest: every object came to rest within ``max_time_s``.
        max_displacement_m: label -> distance from the file position to the settled position (m).

    """

    sim_time_s: float
    at_rest: bool
    max_displacement_m: dict[str, float] = field(default_factory=dict)


def spawn_scene(
    client_id: int,
    scene: Scene,
    *,
    contact: ContactSettings | None = None,
    shape: ShapeSettings | None = None,
    max_penetration_m: float | None = MAX_SPAWN_PENETRATION_M,
) -> SpawnedScene:
    """Create the table and every object of ``scene`` at its file pose (not yet settled).

    Args:
        client_id: PyBullet physics client (gravity set by the caller).
        scene: the validated scene.
        contact: friction settings (defaults of :class:`ContactSettings`).
        shape: geometry settings (defaults of :class:`ShapeSettings`).
        max_penetration_m: refuse overlaps deeper than this (see :func:`check_spawn_penetration`);
            None skips the check.

    Returns:
        The spawned bodies.

    Raises:
        UserInputError: two bodies interpenetrate beyond ``max_penetration_m``.

    """
    contact = contact or ContactSettings()
    shape = shape or ShapeSettings()
    table = create_table(client_id, contact=contact, shape=shape)
    bodies = {obj.label: create_object(client_id, obj, contact=contact, shape=shape) for obj in scene.objects}
    spawned = SpawnedScene(scene=scene, table_id=table, body_ids=bodies)
    if max_penetration_m is not None:
        check_spawn_penetration(client_id, spawned, max_penetration_m)
    return spawned


def off_table_labels(client_id: int, spawned: SpawnedScene, margin_m: float) -> list[str]:
    """Labels of objects whose centre left the table's footprint or dropped below its top by ``margin_m``."""
    half_x, half_y = TABLE_SIZE_M[0] / 2.0, TABLE_SIZE_M[1] / 2.0
    out = []
    for label, body in spawned.body_ids.items():
        x, y, z = pb.getBasePositionAndOrientation(body, physicsClientId=client_id)[0]
        if abs(x) > half_x or abs(y) > half_y or z < -margin_m:
            out.append(label)
    return out


def _all_at_rest(client_id: int, bodies: list[int], settings: SettleSettings) -> bool:
    for body in bodies:
        v, w = pb.getBaseVelocity(body, physicsClientId=client_id)
        if np.linalg.norm(v) > settings.linear_tol_mps or np.linalg.norm(w) > settings.angular_tol_radps:
            return False
    return True


def _step_until_rest(client_id: int, spawned: SpawnedScene, settings: SettleSettings) -> tuple[float, bool]:
    """Step until all objects rest for ``rest_time_s`` or ``max_time_s`` passes: (sim time, at rest)."""
    dt = float(pb.getPhysicsEngineParameters(physicsClientId=client_id)["fixedTimeStep"])
    bodies = list(spawned.body_ids.values())
    t, rest_s = 0.0, 0.0
    while t < settings.max_time_s and rest_s < settings.rest_time_s:
        pb.stepSimulation(physicsClientId=client_id)
        t += dt
        rest_s = rest_s + dt if _all_at_rest(client_id, bodies, settings) else 0.0
    return t, rest_s >= settings.rest_time_s


def settle(client_id: int, spawned: SpawnedScene, *, settings: SettleSettings | None = None) -> SettleReport:
    """Step physics until every object rests (or ``max_time_s`` passes) and check nothing fell off.

    A scene with ``drop_box_m`` first settles inside a temporary box, which is then removed and the
    scene settles again (VGN's pile procedure).

    Args:
        client_id: PyBullet physics client; its fixed time step is used.
        spawned: the spawned scene.
        settings: rest criteria.

    Returns:
        How long settling took and whether the scene came to rest.

    Raises:
        UserInputError: an object fell off the table (the scene file is unusable as written).

    """
    settings = settings or SettleSettings()
    start = {
        label: np.array(pb.getBasePositionAndOrientation(b, physicsClientId=client_id)[0])
        for label, b in spawned.body_ids.items()
    }
    t = 0.0
    if spawned.scene.drop_box_m is not None:
        walls = create_drop_box(client_id, spawned.scene.drop_box_m, shape=ShapeSettings())
        t, _ = _step_until_rest(client_id, spawned, settings)
        for wall in walls:
            pb.removeBody(wall, physicsClientId=client_id)
    t_free, at_rest = _step_until_rest(client_id, spawned, settings)
    fallen = off_table_labels(client_id, spawned, settings.off_table_margin_m)
    if fallen:
        raise UserInputError(
            f"scene '{spawned.scene.name}': object(s) {', '.join(repr(f) for f in fallen)} "
            "fell off the table while the scene settled; move them (field 'position') onto the table"
        )
    if at_rest:
        # At rest now, each body would fall asleep after Bullet's 2 s deactivation time anyway; putting it
        # to sleep at once saves those 2 s of solver work at every trial's start (about 4 ms per physics
        # step on paper-3, docs/performance.md). Touching a sleeping body wakes it as before.
        for b in spawned.body_ids.values():
            pb.changeDynamics(b, -1, activationState=pb.ACTIVATION_STATE_SLEEP, physicsClientId=client_id)
    moved = {
        label: float(
            np.linalg.norm(
                np.array(pb.getBasePositionAndOrientation(b, physicsClientId=client_id)[0]) - start[label]
            )
        )
        for label, b in spawned.body_ids.items()
    }
    return SettleReport(sim_time_s=t + t_free, at_rest=at_rest, max_displacement_m=moved)


def workspace_center(scene: Scene) -> np.ndarray:
    """The point every trial's initial view looks at: mean xy of the objects' file positions, fixed height."""
    xy = np.mean([obj.position[:2] for obj in scene.objects], axis=0)
    return np.array([xy[0], xy[1], WORKSPACE_CENTER_HEIGHT_M])


def initial_view_pose(scene: Scene, *, radius_m: float = INITIAL_VIEW_RADIUS_M) -> Mat4:
    """``T_world_camera`` of the paper's initial view: 45 deg elevation, from the robot's (-x) side."""
    return view_on_sphere(workspace_center(scene), radius_m, INITIAL_ELEVATION_DEG, INITIAL_AZIMUTH_DEG)


@dataclass(frozen=True)
class Visibility:
    """How much of one object a camera sees.

    Attributes:
        visible_px: pixels of the object in the full scene's segmentation.
        unoccluded_px: pixels it would cover with every other object removed.

    """

    visible_px: int
    unoccluded_px: int

    @property
    def fraction(self) -> float:
        """Visible / unoccluded (0 when it is outside the image altogether)."""
        return self.visible_px / self.unoccluded_px if self.unoccluded_px else 0.0


def visibility(
    client_id: int,
    spawned: SpawnedScene,
    T_world_camera: Mat4,
    intrinsics: CameraIntrinsics,
    render_settings: RenderSettings | None = None,
    labels: Collection[str] | None = None,
) -> dict[str, Visibility]:
    """Visible and unoccluded pixel counts of objects from one camera pose (ground truth).

    The unoccluded count is rendered with the other objects parked far away; every pose and velocity
    is restored afterwards, so the physics state is unchanged.

    Args:
        client_id: PyBullet physics client.
        spawned: the spawned scene.
        T_world_camera: optical-frame camera pose.
        intrinsics: camera model (a low resolution is enough).
        render_settings: renderer and clipping planes.
        labels: the objects to measure (one render each); None: every object.

    Returns:
        Label -> visibility.

    """
    settings = render_settings or RenderSettings()
    _, _, ids = render(client_id, T_world_camera, intrinsics, settings)
    states = {
        b: (
            pb.getBasePositionAndOrientation(b, physicsClientId=client_id),
            pb.getBaseVelocity(b, physicsClientId=client_id),
        )
        for b in spawned.body_ids.values()
    }
    out: dict[str, Visibility] = {}
    try:
        for b in states:
            pb.resetBasePositionAndOrientation(b, PARKING_POSITION_M, (0, 0, 0, 1), physicsClientId=client_id)
        for label, body in spawned.body_ids.items():
            if labels is not None and label not in labels:
                continue
            (pos, quat), _ = states[body]
            pb.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=client_id)
            _, _, alone = render(client_id, T_world_camera, intrinsics, settings)
            pb.resetBasePositionAndOrientation(
                body, PARKING_POSITION_M, (0, 0, 0, 1), physicsClientId=client_id
            )
            out[label] = Visibility(int(np.count_nonzero(ids == body)), int(np.count_nonzero(alone == body)))
    finally:
        for b, ((pos, quat), (v, w)) in states.items():
            pb.resetBasePositionAndOrientation(b, pos, quat, physicsClientId=client_id)
            pb.resetBaseVelocity(b, v, w, physicsClientId=client_id)
    return out


def choose_hidden_target(
    client_id: int,
    spawned: SpawnedScene,
    T_world_camera: Mat4,
    intrinsics: CameraIntrinsics,
    render_settings: RenderSettings | None = None,
) -> str:
    """The label of the object least visible from a view (smallest visible fraction; ties: fewest pixels).

    Used to pick the target of random scenes from the initial view (ground truth, scene generation only).
    """
    vis = visibility(client_id, spawned, T_world_camera, intrinsics, render_settings)
    return min(vis, key=lambda label: (vis[label].fraction, vis[label].visible_px, label))
