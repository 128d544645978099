"""URDF of a UR10e-like arm with a Robotiq 2F-85-like gripper and a wrist camera, generated from constants.

This module is the single source of truth for the robot's geometry: the URDF loaded into PyBullet and
the numpy forward kinematics in :mod:`drivers.pybullet.kinematics` both read the constants below.

The arm follows the published UR10e standard Denavit-Hartenberg parameters (Universal Robots,
"DH parameters for calculations of kinematics and dynamics"): link frame ``i`` is
``T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``. Each URDF joint ``i`` rotates about ``z`` of
DH frame ``i-1``; the constant part ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` is the origin of the next joint.
Link geometry is primitive (cylinders along the DH segments, boxes for the gripper).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DH_D_M = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
"""UR10e DH offsets d_i (m)."""
DH_A_M = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
"""UR10e DH lengths a_i (m)."""
DH_ALPHA_RAD = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
"""UR10e DH twists alpha_i (rad)."""

ARM_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
ARM_JOINT_LIMIT_RAD = (2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi)
"""Symmetric position limits (+-value); the elbow is limited to +-pi as on the real UR10e."""
ARM_MAX_VELOCITY_RADPS = (2.094, 2.094, 3.142, 3.142, 3.142, 3.142)
"""UR10e joint speed limits (120 deg/s base and shoulder, 180 deg/s elsewhere)."""
ARM_MAX_EFFORT_NM = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
"""UR10e rated joint torques (size 4 and size 3 joints)."""
ARM_LINK_MASS_KG = (7.369, 13.051, 3.989, 2.1, 1.98, 0.615)
"""UR10e link masses from the published dynamics parameters."""
BASE_RADIUS_M = 0.095
"""Radius (and height) of the base cylinder (m)."""
BASE_MASS_KG = 4.0
ARM_LINK_RADIUS_M = (0.075, 0.06, 0.05, 0.045, 0.045, 0.045)
"""Radii of the primitive link cylinders."""

GRIPPER_BODY_LENGTH_M = 0.10
"""Coupling plus gripper body: flange to the palm face, along the tool axis (m)."""
GRIPPER_BODY_HALF_EXTENTS_M = (0.06, 0.035, GRIPPER_BODY_LENGTH_M / 2)
"""Palm box half extents: x = closing direction, y, z = approach (m)."""
GRIPPER_BODY_MASS_KG = 0.925
"""Robotiq 2F-85 mass."""
FINGER_LENGTH_M = 0.06
"""Palm face to fingertip along the approach axis (m)."""
FINGER_DEPTH_M = 0.04
"""Depth of the finger pads, measured back from the fingertip (m); the TCP lies at the pads' middle."""
FINGER_THICKNESS_M = 0.012
"""Finger pad thickness along the closing direction (m)."""
FINGER_WIDTH_M = 0.022
"""Finger pad width across the closing direction (m)."""
FINGER_MASS_KG = 0.05
MAX_OPENING_M = 0.085
"""2F-85 stroke: largest distance between the finger pads (m)."""
FINGER_MAX_FORCE_N = 235.0
"""2F-85 maximum grip force."""
FINGER_MAX_VELOCITY_MPS = 0.075
"""Per-finger speed (the 2F-85 closes at up to 150 mm/s, i.e. 75 mm/s per finger)."""

FLANGE_TO_TCP_M = GRIPPER_BODY_LENGTH_M + FINGER_LENGTH_M - FINGER_DEPTH_M / 2
"""Tool flange to the TCP (middle of the finger pads) along the tool axis (m)."""

CAMERA_OFFSET_IN_TCP_M = (0.0, 0.075, -0.08)
"""Optical centre of the wrist camera in the TCP frame (m): beside the palm, behind the fingertips, so the
fingers stay outside the image. The optical axes are parallel to the TCP axes (x = closing, z = approach)."""
CAMERA_BODY_HALF_EXTENTS_M = (0.0575, 0.02, 0.0325)
"""Femto Mega-like housing half extents in the optical frame (m); it lies behind the optical centre."""
CAMERA_MASS_KG = 0.3
MARKER_MASS_KG = 1e-4
"""Mass of frame-only links such as the TCP (PyBullet gives a link without inertia 1 kg)."""

BASE_LINK = "base_link"
TCP_LINK = "tcp"
CAMERA_LINK = "camera_optical"
FINGER_JOINTS = ("finger_left", "finger_right")
FINGER_LINKS = ("finger_left_pad", "finger_right_pad")
GRIPPER_LINKS = ("gripper_body", *FINGER_LINKS, CAMERA_LINK)

_ARM_COLOR = "0.65 0.7 0.75 1"
_DARK_COLOR = "0.15 0.15 0.15 1"


def _origin(
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0), rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> str:
    return (
        f'<origin xyz="{xyz[0]:.6f} {xyz[1]:.6f} {xyz[2]:.6f}" rpy="{rpy[0]:.6f} {rpy[1]:.6f} {rpy[2]:.6f}"/>'
    )


def _inertial(
    mass_kg: float, xyz: tuple[float, float, float], half_extents: tuple[float, float, float]
) -> str:
    hx, hy, hz = (2 * h for h in half_extents)
    ixx = mass_kg * (hy**2 + hz**2) / 12
    iyy = mass_kg * (hx**2 + hz**2) / 12
    izz = mass_kg * (hx**2 + hy**2) / 12
    return (
        f'<inertial>{_origin(xyz)}<mass value="{mass_kg}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>'
    )


def _shape(geometry: str, origin: str, color: str) -> str:
    return (
        f'<visual>{origin}<geometry>{geometry}</geometry><material name="{color}">'
        f'<color rgba="{color}"/></material></visual>'
        f"<collision>{origin}<geometry>{geometry}</geometry></collision>"
    )


def _box(half: tuple[float, float, float], xyz: tuple[float, float, float], color: str) -> str:
    return _shape(f'<box size="{2 * half[0]:.6f} {2 * half[1]:.6f} {2 * half[2]:.6f}"/>', _origin(xyz), color)


def _cylinder(
    radius: float, length: float, xyz: tuple[float, float, float], rpy: tuple[float, float, float]
) -> str:
    return _shape(f'<cylinder radius="{radius}" length="{length:.6f}"/>', _origin(xyz, rpy), _ARM_COLOR)


def _arm_link(i: int) -> str:
    """Link i+1: a joint housing about its z axis plus cylinders along the DH segment Tz(d) Tx(a)."""
    r, d, a = ARM_LINK_RADIUS_M[i], DH_D_M[i], DH_A_M[i]
    parts = [_cylinder(r, 2 * r, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]
    if abs(d) > 1e-9:
        parts.append(_cylinder(0.8 * r, abs(d), (0.0, 0.0, d / 2), (0.0, 0.0, 0.0)))
    if abs(a) > 1e-9:
        parts.append(_cylinder(0.8 * r, abs(a), (a / 2, 0.0, d), (0.0, np.pi / 2, 0.0)))
    com = (a / 2, 0.0, d / 2)
    half = (max(abs(a) / 2, r), r, max(abs(d) / 2, r))
    return f'<link name="link_{i + 1}">{_inertial(ARM_LINK_MASS_KG[i], com, half)}{"".join(parts)}</link>'


def _arm_joint(i: int) -> str:
    parent = BASE_LINK if i == 0 else f"link_{i}"
    if i == 0:
        origin = _origin()
    else:
        origin = _origin((DH_A_M[i - 1], 0.0, DH_D_M[i - 1]), (DH_ALPHA_RAD[i - 1], 0.0, 0.0))
    lim = ARM_JOINT_LIMIT_RAD[i]
    return (
        f'<joint name="{ARM_JOINT_NAMES[i]}" type="revolute">'
        f'<parent link="{parent}"/><child link="link_{i + 1}"/>'
        f'{origin}<axis xyz="0 0 1"/><limit lower="{-lim:.6f}" upper="{lim:.6f}" '
        f'effort="{ARM_MAX_EFFORT_NM[i]}" velocity="{ARM_MAX_VELOCITY_RADPS[i]}"/></joint>'
    )


def _fixed(name: str, parent: str, child: str, xyz: tuple[float, float, float]) -> str:
    return (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
        f"{_origin(xyz)}</joint>"
    )


def _finger(sign: float, joint: str, link: str) -> str:
    """A prismatic finger; joint value = half the opening, so the pad's inner face lies at x = sign * q."""
    half = (FINGER_THICKNESS_M / 2, FINGER_WIDTH_M / 2, FINGER_LENGTH_M / 2)
    centre = (sign * FINGER_THICKNESS_M / 2, 0.0, FINGER_LENGTH_M / 2)
    return (
        f'<link name="{link}">{_inertial(FINGER_MASS_KG, centre, half)}'
        f"{_box(half, centre, _DARK_COLOR)}</link>"
        f'<joint name="{joint}" type="prismatic"><parent link="gripper_body"/><child link="{link}"/>'
        f'{_origin((0.0, 0.0, GRIPPER_BODY_LENGTH_M))}<axis xyz="{sign:.0f} 0 0"/>'
        f'<limit lower="0" upper="{MAX_OPENING_M / 2}" effort="{FINGER_MAX_FORCE_N}" '
        f'velocity="{FINGER_MAX_VELOCITY_MPS}"/></joint>'
    )


def urdf_text() -> str:
    """The robot's URDF as a string."""
    base = (
        f'<link name="{BASE_LINK}">{_inertial(BASE_MASS_KG, (0, 0, BASE_RADIUS_M / 2), (BASE_RADIUS_M,) * 3)}'
        f"{_cylinder(BASE_RADIUS_M, BASE_RADIUS_M, (0.0, 0.0, BASE_RADIUS_M / 2), (0.0, 0.0, 0.0))}</link>"
    )
    arm = "".join(_arm_link(i) + _arm_joint(i) for i in range(6))
    flange = (
        f'<link name="gripper_body">'
        f"{_inertial(GRIPPER_BODY_MASS_KG, (0, 0, GRIPPER_BODY_LENGTH_M / 2), GRIPPER_BODY_HALF_EXTENTS_M)}"
        f"{_box(GRIPPER_BODY_HALF_EXTENTS_M, (0.0, 0.0, GRIPPER_BODY_LENGTH_M / 2), _DARK_COLOR)}</link>"
        + _fixed("flange", "link_6", "gripper_body", (0.0, 0.0, DH_D_M[5]))
    )
    fingers = _finger(1.0, FINGER_JOINTS[0], FINGER_LINKS[0]) + _finger(
        -1.0, FINGER_JOINTS[1], FINGER_LINKS[1]
    )
    tcp = f'<link name="{TCP_LINK}">{_inertial(MARKER_MASS_KG, (0, 0, 0), (0.001,) * 3)}</link>'
    tcp += _fixed("tcp_joint", "gripper_body", TCP_LINK, (0.0, 0.0, FLANGE_TO_TCP_M))
    cam = CAMERA_OFFSET_IN_TCP_M
    housing = (0.0, 0.0, -CAMERA_BODY_HALF_EXTENTS_M[2])
    camera = (
        f'<link name="{CAMERA_LINK}">{_inertial(CAMERA_MASS_KG, housing, CAMERA_BODY_HALF_EXTENTS_M)}'
        f"{_box(CAMERA_BODY_HALF_EXTENTS_M, housing, _DARK_COLOR)}</link>"
        + _fixed("camera_mount", "gripper_body", CAMERA_LINK, (cam[0], cam[1], FLANGE_TO_TCP_M + cam[2]))
    )
    text = f'<?xml version="1.0"?><robot name="ur10e_2f85">{base}{arm}{flange}{fingers}{tcp}{camera}</robot>'
    return text.replace("><", ">\n<")


def write_urdf(directory: Path) -> Path:
    """Write the URDF into ``directory`` and return its path."""
    path = Path(directory) / "ur10e_2f85.urdf"
    path.write_text(urdf_text())
    return path
