"""PyBullet bodies for the table and for every scene shape (cup, bowl, box, cylinder, sphere, ellipsoid).

Each object body's base frame is the centre of its outer bounding box, axes along the scene file's
``size``, and its centre of mass lies there too (PyBullet reports and resets poses of the inertial
frame, so keeping the two equal makes every pose in the API the bounding-box pose).

Open containers are compounds of convex parts (a base disc plus wall segments) because PyBullet
collides a concave mesh as its convex hull, which would leave nothing able to rest inside
(shared/DESIGN.md, pitfalls).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from drivers.pybullet.patterns import apply_pattern
from visograsp_bt.scenes.schema import TABLE_SIZE_M, ObjectSpec


@dataclass(frozen=True)
class ContactSettings:
    """Friction and restitution given explicitly to every object (grasps depend on them).

    Attributes:
        lateral_friction: Coulomb friction coefficient of objects.
        spinning_friction: torsional friction about the contact normal (keeps pinched objects from spinning).
        rolling_friction: rolling resistance (lets balls and cans come to rest; with 0.0005 cans from
            random piles rolled off the table in 5 of 12 seeds, with 0.004 in none of 24).
        restitution: bounciness (0: none).
        table_lateral_friction: Coulomb friction coefficient of the table top.

    """

    lateral_friction: float = 0.9
    spinning_friction: float = 0.003
    rolling_friction: float = 0.004
    restitution: float = 0.0
    table_lateral_friction: float = 0.8


@dataclass(frozen=True)
class ShapeSettings:
    """Geometry and default masses of generated bodies.

    Attributes:
        table_thickness_m: thickness of the table slab below z = 0 (m).
        wall_thickness_m: wall thickness of cups and bowls (m).
        base_thickness_m: bottom thickness of cups and bowls (m).
        wall_segments: number of convex wall parts around a container (at most 15: pybullet 3.2.7 crashes on
            visual shape arrays of more than 16 parts, and the base disc is one).
        segment_overlap: chord length factor of wall parts (> 1 closes the gaps between them).
        bowl_base_ratio: bowl bottom radius over its rim radius (bowls flare outwards; cups are straight).
        solid_density_kg_m3: default density of solid objects (tennis ball ~ 370, fruit ~ 900).
        container_areal_density_kg_m2: default mass per wall area of cups and bowls (~2.5 mm plastic).
        mesh_resolution: points per circle of generated convex meshes.

    """

    table_thickness_m: float = 0.05
    wall_thickness_m: float = 0.004
    base_thickness_m: float = 0.006
    wall_segments: int = 15
    segment_overlap: float = 1.15
    bowl_base_ratio: float = 0.55
    solid_density_kg_m3: float = 450.0
    container_areal_density_kg_m2: float = 2.5
    mesh_resolution: int = 24


TABLE_RGBA = (0.72, 0.56, 0.40, 1.0)
"""Wooden table top colour."""


def create_table(client_id: int, *, contact: ContactSettings, shape: ShapeSettings) -> int:
    """A static box whose top face is the plane z = 0, centred on the origin.

    Returns:
        The table's body id.

    """
    half = [TABLE_SIZE_M[0] / 2.0, TABLE_SIZE_M[1] / 2.0, shape.table_thickness_m / 2.0]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_RGBA, physicsClientId=client_id)
    body = pb.createMultiBody(
        0.0, col, vis, basePosition=[0.0, 0.0, -shape.table_thickness_m / 2.0], physicsClientId=client_id
    )
    pb.changeDynamics(
        body,
        -1,
        lateralFriction=contact.table_lateral_friction,
        restitution=contact.restitution,
        physicsClientId=client_id,
    )
    return body


DROP_BOX_WALL_HEIGHT_M = 0.3
"""Height of the temporary walls of a pile's drop box (m)."""


def create_drop_box(client_id: int, side_m: float, *, shape: ShapeSettings) -> list[int]:
    """Four static walls around a square of ``side_m`` centred on the origin (VGN's pile box).

    Returns:
        The wall body ids (remove them with ``pybullet.removeBody`` once the pile has settled).

    """
    t, h = shape.table_thickness_m, DROP_BOX_WALL_HEIGHT_M
    walls = []
    for axis in (0, 1):
        for sign in (-1.0, 1.0):
            half = [t / 2.0, side_m / 2.0 + t, h / 2.0] if axis == 0 else [side_m / 2.0 + t, t / 2.0, h / 2.0]
            pos = [0.0, 0.0, h / 2.0]
            pos[axis] = sign * (side_m / 2.0 + t / 2.0)
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
            walls.append(pb.createMultiBody(0.0, col, -1, basePosition=pos, physicsClientId=client_id))
    return walls


def default_mass_kg(spec: ObjectSpec, shape: ShapeSettings) -> float:
    """Mass from the shape's volume (solids) or wall area (containers) when the file gives none."""
    sx, sy, sz = spec.size
    if spec.is_container:
        a, b = sx / 2.0, sy / 2.0
        perimeter = np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
        return float(shape.container_areal_density_kg_m2 * (np.pi * a * b + perimeter * sz))
    fill = {"box": 1.0, "cylinder": np.pi / 4.0, "sphere": np.pi / 6.0, "ellipsoid": np.pi / 6.0}[spec.shape]
    return float(shape.solid_density_kg_m3 * fill * sx * sy * sz)


def _convex_mesh(points: NDArray[np.float64]) -> tuple[list[list[float]], list[int], list[list[float]]]:
    """Vertices, outward-wound triangle indices and smooth vertex normals of the convex hull of points."""
    hull = ConvexHull(points)
    verts = points[hull.vertices]
    remap = {int(old): new for new, old in enumerate(hull.vertices)}
    centroid = verts.mean(axis=0)
    tris = []
    normals = np.zeros_like(verts)
    for simplex in hull.simplices:
        i, j, k = (remap[int(s)] for s in simplex)
        n = np.cross(verts[j] - verts[i], verts[k] - verts[i])
        if np.dot(n, verts[i] - centroid) < 0:
            j, k = k, j
            n = -n
        tris.extend([i, j, k])
        for idx in (i, j, k):
            normals[idx] += n
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return verts.tolist(), tris, normals.tolist()


def _solid_points(spec: ObjectSpec, n: int) -> NDArray[np.float64]:
    """Surface points of an ellipsoid or elliptic cylinder with the spec's extents."""
    a, b, c = (s / 2.0 for s in spec.size)
    theta = 2.0 * np.pi * np.arange(n) / n
    if spec.shape == "ellipsoid":
        phi = np.linspace(0.0, np.pi, n // 2 + 1)
        t, p = np.meshgrid(theta, phi)
        pts = np.column_stack(
            [(np.sin(p) * np.cos(t)).ravel(), (np.sin(p) * np.sin(t)).ravel(), np.cos(p).ravel()]
        )
        return np.unique(np.round(pts * [a, b, c], 9), axis=0)
    ring = np.column_stack([a * np.cos(theta), b * np.sin(theta)])
    return np.vstack([np.column_stack([ring, np.full(n, -c)]), np.column_stack([ring, np.full(n, c)])])


def _solid_shapes(
    client_id: int, spec: ObjectSpec, rgba: list[float], shape: ShapeSettings
) -> tuple[int, int]:
    """Collision and visual shape ids of a solid object."""
    sx, sy, sz = spec.size
    circular = abs(sx - sy) < 1e-9
    kw = {"physicsClientId": client_id}
    if spec.shape == "box":
        half = [sx / 2.0, sy / 2.0, sz / 2.0]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, **kw)
        if spec.pattern == "plain":
            return col, pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, **kw)
        verts, tris, normals, uvs = _box_mesh(np.asarray(half))
        vis = pb.createVisualShape(
            pb.GEOM_MESH, vertices=verts, indices=tris, normals=normals, uvs=uvs, rgbaColor=rgba, **kw
        )
        return col, vis
    if spec.shape == "sphere":
        r = sx / 2.0
        return (
            pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, **kw),
            pb.createVisualShape(pb.GEOM_SPHERE, radius=r, rgbaColor=rgba, **kw),
        )
    if spec.shape == "cylinder" and circular:
        return (
            pb.createCollisionShape(pb.GEOM_CYLINDER, radius=sx / 2.0, height=sz, **kw),
            pb.createVisualShape(pb.GEOM_CYLINDER, radius=sx / 2.0, length=sz, rgbaColor=rgba, **kw),
        )
    verts, tris, normals = _convex_mesh(_solid_points(spec, shape.mesh_resolution))
    return (
        pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, **kw),
        pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=verts,
            indices=tris,
            normals=normals,
            uvs=_cylindrical_uvs(verts, spec),
            rgbaColor=rgba,
            **kw,
        ),
    )


def _box_mesh(
    half: NDArray[np.float64],
) -> tuple[list[list[float]], list[int], list[list[float]], list[list[float]]]:
    """A box as 6 quads with their own 0..1 texture coordinates (PyBullet's GEOM_BOX has no usable UVs)."""
    verts: list[list[float]] = []
    tris: list[int] = []
    normals: list[list[float]] = []
    uvs: list[list[float]] = []
    for axis in range(3):
        u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u_axis], p[v_axis] = sign, du, dv
                verts.append((p * half).tolist())
                normals.append([sign if i == axis else 0.0 for i in range(3)])
                uvs.append([(du + 1) / 2.0, (dv + 1) / 2.0])
            quad = [base, base + 1, base + 2, base, base + 2, base + 3]
            tris.extend(quad if sign > 0 else [quad[0], quad[2], quad[1], quad[3], quad[5], quad[4]])
    return verts, tris, normals, uvs


def _cylindrical_uvs(verts: list[list[float]], spec: ObjectSpec) -> list[list[float]]:
    """Texture coordinates of mesh vertices: u around the z axis, v along it (for pattern textures)."""
    p = np.asarray(verts) / (np.asarray(spec.size) / 2.0)
    u = np.arctan2(p[:, 1], p[:, 0]) / (2.0 * np.pi) + 0.5
    v = (np.clip(p[:, 2], -1.0, 1.0) + 1.0) / 2.0
    return np.column_stack([u, v]).tolist()


@dataclass(frozen=True)
class _Part:
    """One convex part of a compound body, in the body frame."""

    half_extents: tuple[float, float, float]
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]


def container_parts(spec: ObjectSpec, shape: ShapeSettings) -> tuple[float, list[_Part]]:
    """The base disc radius and the wall boxes of a cup or bowl (body frame: bounding-box centre).

    Walls stand on an ellipse of the outer semi-axes minus half the wall thickness; a bowl's walls
    lean outwards from ``bowl_base_ratio`` times the rim radius at the bottom to the rim at the top.
    """
    a, b, h = spec.size[0] / 2.0, spec.size[1] / 2.0, spec.size[2]
    t = shape.wall_thickness_m
    ratio = shape.bowl_base_ratio if spec.shape == "bowl" else 1.0
    n = shape.wall_segments
    theta = 2.0 * np.pi * (np.arange(n) + 0.5) / n
    top = np.column_stack([(a - t / 2.0) * np.cos(theta), (b - t / 2.0) * np.sin(theta)])
    bottom = top * ratio
    chord = np.linalg.norm(top - np.roll(top, 1, axis=0), axis=1).max() * shape.segment_overlap
    parts = []
    for i in range(n):
        normal = np.array([np.cos(theta[i]) / a, np.sin(theta[i]) / b])
        yaw = float(np.arctan2(normal[1], normal[0]))
        lean = float(np.linalg.norm(top[i] - bottom[i]))
        slant = float(np.hypot(lean, h))
        tilt = float(np.arctan2(lean, h))
        mid = (top[i] + bottom[i]) / 2.0
        quat = Rotation.from_euler("ZY", [yaw, tilt]).as_quat()
        parts.append(
            _Part((t / 2.0, chord / 2.0, slant / 2.0), (float(mid[0]), float(mid[1]), 0.0), tuple(quat))
        )
    base_radius = float(min(a, b) * ratio)
    return base_radius, parts


def _container_shapes(
    client_id: int, spec: ObjectSpec, rgba: list[float], shape: ShapeSettings
) -> tuple[int, int]:
    """Collision and visual compound shapes of a cup or bowl."""
    base_radius, walls = container_parts(spec, shape)
    h = spec.size[2]
    base_z = -h / 2.0 + shape.base_thickness_m / 2.0
    types = [pb.GEOM_CYLINDER] + [pb.GEOM_BOX] * len(walls)
    radii = [base_radius] + [0.0] * len(walls)
    lengths = [shape.base_thickness_m] + [0.0] * len(walls)
    halves = [[0.0, 0.0, 0.0]] + [list(w.half_extents) for w in walls]
    positions = [[0.0, 0.0, base_z]] + [list(w.position) for w in walls]
    quats = [[0.0, 0.0, 0.0, 1.0]] + [list(w.quat_xyzw) for w in walls]
    # meshScales must be given even without meshes: pybullet 3.2.7 crashes in createVisualShapeArray
    # otherwise.
    kw = {"physicsClientId": client_id, "meshScales": [[1.0, 1.0, 1.0]] * len(types)}
    col = pb.createCollisionShapeArray(
        shapeTypes=types,
        radii=radii,
        halfExtents=halves,
        lengths=lengths,
        collisionFramePositions=positions,
        collisionFrameOrientations=quats,
        **kw,
    )
    vis = pb.createVisualShapeArray(
        shapeTypes=types,
        radii=radii,
        halfExtents=halves,
        lengths=lengths,
        rgbaColors=[rgba] * len(types),
        visualFramePositions=positions,
        visualFrameOrientations=quats,
        **kw,
    )
    return col, vis


def create_object(client_id: int, spec: ObjectSpec, *, contact: ContactSettings, shape: ShapeSettings) -> int:
    """Create the dynamic body of one scene object at its file pose.

    Args:
        client_id: PyBullet physics client.
        spec: the object from the scene file.
        contact: friction settings applied to the body.
        shape: geometry settings.

    Returns:
        The body id.

    """
    rgba = [*spec.rgb, 1.0]
    if spec.is_container:
        col, vis = _container_shapes(client_id, spec, rgba, shape)
    else:
        col, vis = _solid_shapes(client_id, spec, rgba, shape)
    quat = Rotation.from_euler("xyz", spec.rpy_deg, degrees=True).as_quat()
    mass = spec.mass if spec.mass is not None else default_mass_kg(spec, shape)
    body = pb.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=spec.position,
        baseOrientation=quat.tolist(),
        physicsClientId=client_id,
    )
    pb.changeDynamics(
        body,
        -1,
        lateralFriction=contact.lateral_friction,
        spinningFriction=contact.spinning_friction,
        rollingFriction=contact.rolling_friction,
        restitution=contact.restitution,
        # A body at rest for 2 s sleeps until something touches it: a settled scene then costs almost no
        # solver time, and resting contacts stop creeping (benchmarks.loop, docs/performance.md).
        activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING,
        physicsClientId=client_id,
    )
    apply_pattern(client_id, body, spec.pattern, spec.rgb)
    return body
