"""A robot's kinematic tree and primitive visuals read from its URDF, for the recording's TF and 3D model.

This is what a real robot's state publisher does: the link poses follow from the joint positions and
the URDF's joint origins and axes (no simulator state). Only primitive geometry (box, cylinder,
sphere) is drawn; mesh visuals are skipped (the recording carries no mesh files).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from visograsp_bt.core.transforms import Mat4

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
SUPPORTED_TYPES = (*MOVABLE_TYPES, "fixed")
DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class UrdfJoint:
    """One joint: ``T_parent_child = origin * motion(axis, q)``."""

    name: str
    type: str
    parent: str
    child: str
    T_parent_joint: Mat4
    axis: NDArray[np.float64]

    def transform(self, q: float) -> Mat4:
        """``T_parent_child`` at joint position ``q`` (rad or m; ignored by fixed joints)."""
        motion = np.eye(4)
        if self.type in ("revolute", "continuous"):
            motion[:3, :3] = Rotation.from_rotvec(self.axis * q).as_matrix()
        elif self.type == "prismatic":
            motion[:3, 3] = self.axis * q
        return self.T_parent_joint @ motion


@dataclass(frozen=True)
class LinkVisual:
    """A primitive drawn in a link's frame.

    Attributes:
        link: the link whose frame ``T_link_visual`` is expressed in.
        kind: "box", "cylinder" (along its z axis) or "sphere".
        T_link_visual: the primitive's pose in the link frame.
        size_m: box edge lengths; cylinder (2r, 2r, length); sphere (2r, 2r, 2r).
        rgba: colour.

    """

    link: str
    kind: str
    T_link_visual: Mat4
    size_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class RobotModel:
    """The kinematic tree and visuals of a URDF."""

    name: str
    urdf: str
    root_link: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    visuals: tuple[LinkVisual, ...]

    @property
    def movable_joints(self) -> tuple[str, ...]:
        """Names of the joints that need a position."""
        return tuple(j.name for j in self.joints if j.type in MOVABLE_TYPES)

    @classmethod
    def from_urdf(cls, text: str) -> RobotModel:
        """Parse a URDF.

        Raises:
            ValueError: not a URDF, an unsupported joint type, or not a single tree.

        """
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise ValueError(f"URDF is not valid XML ({exc})") from exc
        if root.tag != "robot":
            raise ValueError(f"URDF root element is <{root.tag}>, not <robot>")
        links = tuple(str(link.get("name")) for link in root.findall("link"))
        joints = tuple(_joint(j) for j in root.findall("joint"))
        children = {j.child for j in joints}
        roots = [link for link in links if link not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF must form one tree; root links: {roots}")
        visuals = tuple(v for link in root.findall("link") for v in _visuals(link))
        return cls(str(root.get("name", "")), text, roots[0], links, _tree_order(roots[0], joints), visuals)

    def link_transforms(
        self, positions: Mapping[str, float], overrides: Mapping[str, tuple[str, Mat4]] | None = None
    ) -> list[tuple[str, str, Mat4]]:
        """``(parent, child, T_parent_child)`` for every joint, root first.

        Args:
            positions: joint name -> position for every movable joint.
            overrides: child link -> (parent, T_parent_child) replacing that link's joint (e.g. a
                calibrated camera mount instead of the URDF's nominal one).

        Raises:
            KeyError: a movable joint without a position.

        """
        overrides = overrides or {}
        out = []
        for joint in self.joints:
            if joint.child in overrides:
                parent, T = overrides[joint.child]
                out.append((parent, joint.child, np.asarray(T, dtype=float)))
                continue
            q = float(positions[joint.name]) if joint.type in MOVABLE_TYPES else 0.0
            out.append((joint.parent, joint.child, joint.transform(q)))
        return out

    def world_poses(
        self,
        T_world_root: Mat4,
        positions: Mapping[str, float],
        overrides: Mapping[str, tuple[str, Mat4]] | None = None,
    ) -> dict[str, Mat4]:
        """World pose of every link."""
        poses = {self.root_link: np.asarray(T_world_root, dtype=float)}
        pending = self.link_transforms(positions, overrides)
        while pending:
            rest = []
            for parent, child, T in pending:
                if parent in poses:
                    poses[child] = poses[parent] @ T
                else:
                    rest.append((parent, child, T))
            if len(rest) == len(pending):
                raise ValueError(f"links not connected to {self.root_link}: {[c for _, c, _ in rest]}")
            pending = rest
        return poses


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if text is None:
        return [default] * n
    values = [float(v) for v in text.split()]
    if len(values) != n:
        raise ValueError(f"URDF: expected {n} numbers, got '{text}'")
    return values


def _origin(element: ET.Element | None) -> Mat4:
    T = np.eye(4)
    if element is None:
        return T
    T[:3, 3] = _floats(element.get("xyz"), 3)
    T[:3, :3] = Rotation.from_euler("xyz", _floats(element.get("rpy"), 3)).as_matrix()
    return T


def _joint(element: ET.Element) -> UrdfJoint:
    name, kind = str(element.get("name")), str(element.get("type"))
    if kind not in SUPPORTED_TYPES:
        raise ValueError(
            f"URDF joint '{name}': type '{kind}' is not supported ({', '.join(SUPPORTED_TYPES)})"
        )
    parent, child = element.find("parent"), element.find("child")
    if parent is None or child is None:
        raise ValueError(f"URDF joint '{name}': needs <parent> and <child>")
    axis_el = element.find("axis")
    axis = np.array(_floats(axis_el.get("xyz") if axis_el is not None else None, 3), dtype=float)
    if axis_el is None:
        axis = np.array([1.0, 0.0, 0.0])
    norm = float(np.linalg.norm(axis))
    if kind in MOVABLE_TYPES and norm < 1e-12:
        raise ValueError(f"URDF joint '{name}': zero axis")
    return UrdfJoint(
        name,
        kind,
        str(parent.get("link")),
        str(child.get("link")),
        _origin(element.find("origin")),
        axis / max(norm, 1e-12),
    )


def _tree_order(root: str, joints: tuple[UrdfJoint, ...]) -> tuple[UrdfJoint, ...]:
    by_parent: dict[str, list[UrdfJoint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    ordered: list[UrdfJoint] = []
    stack = [root]
    while stack:
        link = stack.pop(0)
        for j in by_parent.get(link, []):
            ordered.append(j)
            stack.append(j.child)
    if len(ordered) != len(joints):
        raise ValueError("URDF joints do not form one tree from the root link")
    return tuple(ordered)


def _visuals(link: ET.Element) -> list[LinkVisual]:
    out = []
    for visual in link.findall("visual"):
        geometry = visual.find("geometry")
        shape = geometry[0] if geometry is not None and len(geometry) else None
        if shape is None:
            continue
        size: tuple[float, float, float]
        if shape.tag == "box":
            x, y, z = _floats(shape.get("size"), 3)
            size = (x, y, z)
        elif shape.tag == "cylinder":
            r, length = float(shape.get("radius", 0)), float(shape.get("length", 0))
            size = (2 * r, 2 * r, length)
        elif shape.tag == "sphere":
            d = 2 * float(shape.get("radius", 0))
            size = (d, d, d)
        else:
            continue  # meshes: the recording carries no mesh files
        color = visual.find("material/color")
        rgba = tuple(_floats(color.get("rgba"), 4)) if color is not None else DEFAULT_RGBA
        out.append(
            LinkVisual(
                str(link.get("name")),
                shape.tag,
                _origin(visual.find("origin")),
                size,
                (rgba[0], rgba[1], rgba[2], rgba[3]),
            )
        )
    return out
