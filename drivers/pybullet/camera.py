"""``SimCamera``: the wrist RGB-D camera behind the :class:`drivers.protocols.Camera` protocol."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from drivers.protocols import DeviceFault
from drivers.pybullet.depth_noise import (
    DepthNoiseParams,
    EdgeArtifactParams,
    apply_depth_noise,
    edge_artifacts,
)
from drivers.pybullet.rendering import Renderer, RenderSettings, render
from visograsp_bt.core.transforms import Mat4, from_pos_quat
from visograsp_bt.core.types import CameraIntrinsics, InstanceSegmentation, RGBDFrame

NO_INSTANCE = -1
"""Instance id of pixels that show no registered scene object."""


@dataclass(frozen=True)
class SimCameraConfig:
    """Settings of the simulated wrist camera.

    Attributes:
        width_px: image width; the Femto Mega-like lens is scaled to it.
        height_px: image height.
        near_m: near clipping plane (m).
        far_m: far clipping plane (m); farther surfaces read as invalid depth.
        renderer: "tiny" (TinyRenderer) or "egl" (EGL plugin); measured by ``python -m benchmarks.sim_robot``.
            TinyRenderer is the default: about as fast as software EGL at 320x240, needs no system OpenGL
            library, and gives the same pixels on every machine.
        depth_noise: add the VGN-style depth noise (off by default for determinism of tests).
        noise: the noise parameters.
        edges: flying pixels and dropouts added after the noise (None: none; see
            :func:`drivers.pybullet.depth_noise.edge_artifacts`).

    """

    width_px: int = 320
    height_px: int = 240
    near_m: float = 0.05
    far_m: float = 3.0
    renderer: Renderer = "tiny"
    depth_noise: bool = False
    noise: DepthNoiseParams = field(default_factory=DepthNoiseParams)
    edges: EdgeArtifactParams | None = None


class SimCamera:
    """Renders the view of the camera link; satisfies :class:`drivers.protocols.Camera`."""

    def __init__(
        self,
        client_id: int,
        body_id: int,
        camera_link_id: int,
        *,
        config: SimCameraConfig,
        clock: Callable[[], float],
        rng: np.random.Generator,
    ) -> None:
        """Attach to the robot's camera link.

        Args:
            client_id: PyBullet client.
            body_id: the robot body.
            camera_link_id: link whose frame is the optical frame (OpenCV convention).
            config: resolution, renderer, noise.
            clock: sim time now (s), used as the frame stamp.
            rng: random generator for the depth noise.

        """
        self._client, self._body, self._link, self._clock, self._rng = (
            client_id,
            body_id,
            camera_link_id,
            clock,
            rng,
        )
        self._config = config
        self._intrinsics = CameraIntrinsics.femto_mega(config.width_px, config.height_px)
        self._settings = RenderSettings(near_m=config.near_m, far_m=config.far_m, renderer=config.renderer)
        self._metadata: dict[int, dict[str, str]] = {}
        self._seq = 0
        self._segmentation = InstanceSegmentation(
            np.full((config.height_px, config.width_px), NO_INSTANCE, dtype=np.int32), {}, seq=0
        )
        seed_seq = rng.bit_generator.seed_seq
        assert isinstance(seed_seq, np.random.SeedSequence)
        self._peek_rng = np.random.default_rng(seed_seq.spawn(1)[0])
        """A stream of its own for :meth:`peek`'s depth noise: spawning it draws nothing from ``rng``."""

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the aligned colour and depth images."""
        return self._intrinsics

    def pose(self) -> Mat4:
        """``T_world_camera`` of the optical frame now."""
        state = pb.getLinkState(
            self._body, self._link, computeForwardKinematics=True, physicsClientId=self._client
        )
        return from_pos_quat(state[4], state[5])

    def set_instance_metadata(self, metadata: dict[int, dict[str, str]]) -> None:
        """Register the scene objects: body id -> label, color, pattern, shape (set by the scene loader)."""
        self._metadata = {int(k): dict(v) for k, v in metadata.items()}

    def capture(self) -> RGBDFrame:
        """Render the current view; stamp = sim time, seq counts frames from 1."""
        T_world_camera = self.pose()
        color, depth_m, body_ids = render(self._client, T_world_camera, self._intrinsics, self._settings)
        if self._config.depth_noise:
            depth_m = apply_depth_noise(depth_m, self._rng, params=self._config.noise)
        if self._config.edges is not None:
            depth_m = edge_artifacts(depth_m, self._rng, params=self._config.edges)
        self._seq += 1
        known = np.isin(body_ids, np.fromiter(self._metadata, dtype=np.int32, count=len(self._metadata)))
        ids = np.where(known, body_ids, NO_INSTANCE).astype(np.int32, copy=False)
        present = {int(i) for i in np.flatnonzero(np.bincount(body_ids[known]))}
        self._segmentation = InstanceSegmentation(
            ids, {i: dict(self._metadata[i]) for i in present}, seq=self._seq
        )
        return RGBDFrame(color, depth_m, self._intrinsics, T_world_camera, self._clock(), self._seq)

    def peek(self) -> RGBDFrame:
        """Render the current view for an observer (the recording) without changing what the tree sees.

        A real camera streams and reading its latest frame changes nothing; rendering here would, so
        this neither counts the frame (``seq`` is that of the latest :meth:`capture`), nor replaces the
        segmentation buffer, nor draws depth noise from the world's random stream.
        """
        T_world_camera = self.pose()
        color, depth_m, _ = render(self._client, T_world_camera, self._intrinsics, self._settings)
        if self._config.depth_noise:
            depth_m = apply_depth_noise(depth_m, self._peek_rng, params=self._config.noise)
        return RGBDFrame(color, depth_m, self._intrinsics, T_world_camera, self._clock(), self._seq)

    def fault(self) -> DeviceFault | None:
        """Return None: the simulated camera never stalls."""
        return None

    def last_segmentation(self) -> InstanceSegmentation:
        """Instance ids of registered scene objects in the frame just captured (simulated detector only)."""
        return self._segmentation
