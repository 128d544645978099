"""``SimWorld``: the PyBullet world behind the :class:`drivers.protocols.World` protocol.

One DIRECT PyBullet client with gravity and a fixed physics rate, the UR10e-like arm with its gripper
and wrist camera standing on the -x side of the table (the table and objects are added by the scene
loader through :attr:`SimWorld.client_id`). Only :meth:`SimWorld.step` advances time.
"""

from __future__ import annotations

import importlib.util
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from drivers.pybullet.assets.ur10e_2f85 import (
    ARM_JOINT_NAMES,
    CAMERA_LINK,
    FINGER_JOINTS,
    FINGER_LINKS,
    GRIPPER_LINKS,
    TCP_LINK,
    write_urdf,
)
from drivers.pybullet.camera import SimCamera, SimCameraConfig
from drivers.pybullet.gripper import SimGripper, SimGripperConfig
from drivers.pybullet.robot import HOME_JOINTS_RAD, SimArm, SimArmConfig
from visograsp_bt.core.transforms import Mat4, invert, make_transform, rpy_deg_to_matrix

PHYSICS_RATE_HZ = 240.0
"""Physics steps per simulated second."""
GRAVITY_MPS2 = 9.81
SOLVER_ITERATIONS = 150
"""Constraint solver iterations per physics step (grasps need more than PyBullet's default 50)."""


@dataclass(frozen=True)
class SimWorldConfig:
    """Settings of the simulated world.

    Attributes:
        base_position_world: position of the robot base (DH frame 0) in the world frame (m); the table
            top is z = 0, about 0.8 x 0.8 m, centred at the origin.
        base_yaw_deg: rotation of the base about world z (deg); 180 makes shoulder pan 0 reach toward +x
            (the DH zero pose stretches the arm along the base's -x).
        home_joints_rad: joint positions at start-up.
        arm: arm settings.
        gripper: gripper settings.
        camera: wrist camera settings.

    """

    base_position_world: tuple[float, float, float] = (-0.75, 0.0, 0.0)
    base_yaw_deg: float = 180.0
    home_joints_rad: tuple[float, ...] = HOME_JOINTS_RAD
    arm: SimArmConfig = field(default_factory=SimArmConfig)
    gripper: SimGripperConfig = field(default_factory=SimGripperConfig)
    camera: SimCameraConfig = field(default_factory=SimCameraConfig)


class SimWorld:
    """The simulated robot cell; satisfies :class:`drivers.protocols.World`."""

    def __init__(self, config: SimWorldConfig, seed: int) -> None:
        """Connect to PyBullet (DIRECT), load the robot and its devices.

        Args:
            config: world settings.
            seed: seeds the world's random generator (depth noise); the same seed and the same commands
                give the same run.

        """
        self.config = config
        self.rng = np.random.default_rng(seed)
        self.client_id = pb.connect(pb.DIRECT)
        self._substeps_done = 0
        self.physics_dt_s = 1.0 / PHYSICS_RATE_HZ
        pb.resetSimulation(physicsClientId=self.client_id)
        pb.setGravity(0.0, 0.0, -GRAVITY_MPS2, physicsClientId=self.client_id)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt_s,
            numSolverIterations=SOLVER_ITERATIONS,
            deterministicOverlappingPairs=1,
            physicsClientId=self.client_id,
        )
        if config.camera.renderer == "egl":
            self._load_egl_plugin()
        self.T_world_base = make_transform(
            rpy_deg_to_matrix([0.0, 0.0, config.base_yaw_deg]), config.base_position_world
        )
        self.robot_body_id = self._load_robot()
        links = {
            pb.getJointInfo(self.robot_body_id, j, physicsClientId=self.client_id)[12].decode(): j
            for j in range(pb.getNumJoints(self.robot_body_id, physicsClientId=self.client_id))
        }
        joints = {
            pb.getJointInfo(self.robot_body_id, j, physicsClientId=self.client_id)[1].decode(): j
            for j in range(pb.getNumJoints(self.robot_body_id, physicsClientId=self.client_id))
        }
        self.arm_joint_ids = tuple(joints[n] for n in ARM_JOINT_NAMES)
        self.tcp_link_id = links[TCP_LINK]
        self.camera_link_id = links[CAMERA_LINK]
        self.finger_link_ids = tuple(links[n] for n in FINGER_LINKS)
        self.gripper_link_ids = tuple(links[n] for n in GRIPPER_LINKS)
        finger_joints = (joints[FINGER_JOINTS[0]], joints[FINGER_JOINTS[1]])
        self.gripper = SimGripper(self.client_id, self.robot_body_id, finger_joints, config=config.gripper)
        finger_links = frozenset(self.finger_link_ids)
        self.arm = SimArm(
            self.client_id,
            self.robot_body_id,
            self.arm_joint_ids,
            self.tcp_link_id,
            self.T_world_base,
            config=config.arm,
            clock=self.now_s,
            exempt_links=lambda: finger_links if self.gripper.closing else frozenset(),
        )
        self.camera = SimCamera(
            self.client_id,
            self.robot_body_id,
            self.camera_link_id,
            config=config.camera,
            clock=self.now_s,
            rng=self.rng,
        )
        self.teleport_to_joints(np.asarray(config.home_joints_rad))

    def _load_egl_plugin(self) -> None:
        """Load PyBullet's EGL renderer plugin (hardware OpenGL, or software Mesa where no GPU is present)."""
        spec = importlib.util.find_spec("eglRenderer")
        plugin = -1
        if spec is not None and spec.origin is not None:
            plugin = pb.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=self.client_id)
        if plugin < 0:
            raise RuntimeError(
                "renderer 'egl' requested but PyBullet's eglRenderer plugin could not be loaded"
            )

    def _load_robot(self) -> int:
        with tempfile.TemporaryDirectory() as tmp:
            path = write_urdf(Path(tmp))
            return pb.loadURDF(
                str(path),
                basePosition=self.T_world_base[:3, 3].tolist(),
                baseOrientation=pb.getQuaternionFromEuler([0.0, 0.0, np.radians(self.config.base_yaw_deg)]),
                useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=self.client_id,
            )

    def now_s(self) -> float:
        """Sim time (s): physics steps taken times the physics period."""
        return self._substeps_done * self.physics_dt_s

    def step(self, dt_s: float) -> None:
        """Advance physics by ``round(dt_s / physics_dt_s)`` steps, updating set-points before every step."""
        for _ in range(int(round(dt_s / self.physics_dt_s))):
            self.arm.before_substep(self.physics_dt_s)
            pb.stepSimulation(physicsClientId=self.client_id)
            self._substeps_done += 1
            self.arm.after_substep()
            self.gripper.after_substep()

    def teleport_to_joints(self, q: NDArray[np.float64]) -> None:
        """Put the arm at ``q`` at rest, without simulating the motion (trial setup)."""
        self.arm.teleport(np.asarray(q, dtype=float))

    def camera_pose_to_tcp(self, T_world_camera: Mat4) -> Mat4:
        """The TCP pose that puts the wrist camera at ``T_world_camera``."""
        return T_world_camera @ invert(self.arm.T_tcp_camera)

    def close(self) -> None:
        """Disconnect from PyBullet (nothing moves once the simulation stops stepping)."""
        if pb.isConnected(physicsClientId=self.client_id):
            pb.disconnect(physicsClientId=self.client_id)
