"""Intel RealSense D4xx through ``pyrealsense2``: colour + depth aligned to colour.

API used: ``pipeline()``, ``config().enable_device(serial)`` and ``enable_stream(stream.depth, w, h,
format.z16, fps)`` / ``(stream.color, w, h, format.rgb8, fps)``; ``pipeline.start(config)`` returns the
profile; ``profile.get_device().first_depth_sensor().get_depth_scale()`` (metres per unit);
``align(stream.color).process(frames)``; ``try_wait_for_frames(timeout_ms)`` returns ``(ok, frames)``;
``get_timestamp()`` (ms); ``profile.get_stream(stream.color).as_video_stream_profile().get_intrinsics()``
(fx, fy, ppx, ppy, width, height).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drivers.cameras.streaming import RawFrame
from drivers.sdk_import import import_sdk
from visograsp_bt.core.types import CameraIntrinsics


class RealSenseSource:
    """An :class:`~drivers.cameras.streaming.RgbdSource` over a RealSense D4xx.

    Args:
        serial: the device's serial number; None takes the first device.
        width: colour and depth width (px).
        height: colour and depth height (px).
        fps: frame rate.
        sdk: the ``pyrealsense2`` module (default: imported; tests pass a fake).

    Raises:
        DriverUnavailableError: pyrealsense2 is not installed.
        RuntimeError: no such device, or the SDK refused the stream settings.

    """

    def __init__(self, serial: str | None, width: int, height: int, fps: int, *, sdk: Any = None) -> None:
        rs = sdk or import_sdk("pyrealsense2", "pyrealsense2")
        self._pipeline = rs.pipeline()
        config = rs.config()
        if serial is not None:
            config.enable_device(serial)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        profile = self._pipeline.start(config)
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align = rs.align(rs.stream.color)
        k = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self._intrinsics = CameraIntrinsics(
            int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.ppx), float(k.ppy)
        )

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Return the colour intrinsics."""
        return self._intrinsics

    @property
    def depth_scale_m(self) -> float:
        """Metres per depth unit."""
        return self._depth_scale

    def read(self, timeout_s: float) -> RawFrame | None:
        """Return the next aligned frame, or None on a timeout or an incomplete frame set."""
        ok, frames = self._pipeline.try_wait_for_frames(max(1, int(timeout_s * 1000)))
        if not ok:
            return None
        aligned = self._align.process(frames)
        color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
        if not color or not depth:
            return None
        rgb = np.asanyarray(color.get_data()).astype(np.uint8, copy=False)
        depth_m = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self._depth_scale)
        return RawFrame(rgb, depth_m, float(color.get_timestamp()) / 1000.0)

    def close(self) -> None:
        """Stop the pipeline."""
        self._pipeline.stop()
