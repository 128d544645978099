"""Orbbec Femto Mega through ``pyorbbecsdk2`` (import name ``pyorbbecsdk``): colour + depth aligned to colour.

API used (pyorbbecsdk v2 stubs): ``Context().query_devices()`` and ``get_device_by_serial_number`` /
``get_device_by_index``; ``Pipeline(device)``; ``get_stream_profile_list(OBSensorType.COLOR_SENSOR)
.get_video_stream_profile(w, h, OBFormat.RGB, fps)`` and the depth sensor's default profile;
``Config.enable_stream``; ``enable_frame_sync``; ``start``; ``wait_for_frames(timeout_ms)`` (None on
timeout); ``AlignFilter(OBStreamType.COLOR_STREAM).process(frames).as_frame_set()``; the depth frame's
``get_depth_scale()`` (millimetres per unit); ``get_timestamp()`` (ms); the colour profile's
``get_intrinsic()`` (fx, fy, cx, cy, width, height).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drivers.cameras.streaming import RawFrame
from drivers.sdk_import import import_sdk
from visograsp_bt.core.types import CameraIntrinsics

MM_PER_M = 1000.0


class FemtoMegaSource:
    """An :class:`~drivers.cameras.streaming.RgbdSource` over a Femto Mega.

    Args:
        serial: the device's serial number; None takes the first device.
        width: colour width (px).
        height: colour height (px).
        fps: frame rate.
        sdk: the ``pyorbbecsdk`` module (default: imported; tests pass a fake).

    Raises:
        DriverUnavailableError: pyorbbecsdk2 is not installed.
        RuntimeError: no such device, or the SDK refused the stream settings.

    """

    def __init__(self, serial: str | None, width: int, height: int, fps: int, *, sdk: Any = None) -> None:
        ob = sdk or import_sdk("pyorbbecsdk", "pyorbbecsdk2")
        self._ob = ob
        devices = ob.Context().query_devices()
        if devices.get_count() == 0:
            raise RuntimeError("no Orbbec camera connected")
        device = (
            devices.get_device_by_index(0) if serial is None else devices.get_device_by_serial_number(serial)
        )
        self._pipeline = ob.Pipeline(device)
        color_profile = self._pipeline.get_stream_profile_list(
            ob.OBSensorType.COLOR_SENSOR
        ).get_video_stream_profile(width, height, ob.OBFormat.RGB, fps)
        depth_profile = self._pipeline.get_stream_profile_list(
            ob.OBSensorType.DEPTH_SENSOR
        ).get_default_video_stream_profile()
        config = ob.Config()
        config.enable_stream(color_profile)
        config.enable_stream(depth_profile)
        self._pipeline.enable_frame_sync()
        self._pipeline.start(config)
        self._align = ob.AlignFilter(ob.OBStreamType.COLOR_STREAM)
        k = color_profile.get_intrinsic()
        self._intrinsics = CameraIntrinsics(
            int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.cx), float(k.cy)
        )

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Return the colour intrinsics."""
        return self._intrinsics

    def read(self, timeout_s: float) -> RawFrame | None:
        """Return the next aligned frame, or None on a timeout or an incomplete frame set."""
        frames = self._pipeline.wait_for_frames(max(1, int(timeout_s * 1000)))
        if frames is None:
            return None
        aligned = self._align.process(frames)
        if aligned is None:
            return None
        frames = aligned.as_frame_set()
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if color is None or depth is None:
            return None
        if color.get_format() != self._ob.OBFormat.RGB:
            raise RuntimeError(f"colour frame format {color.get_format()} is not RGB")
        h, w = color.get_height(), color.get_width()
        rgb = np.asarray(color.get_data(), dtype=np.uint8).reshape(h, w, 3)
        units = np.frombuffer(np.asarray(depth.get_data(), dtype=np.uint8).tobytes(), dtype=np.uint16)
        depth_m = units.reshape(depth.get_height(), depth.get_width()).astype(np.float32)
        depth_m *= np.float32(depth.get_depth_scale() / MM_PER_M)
        return RawFrame(rgb, depth_m, float(color.get_timestamp()) / 1000.0)

    def close(self) -> None:
        """Stop the pipeline."""
        self._pipeline.stop()
