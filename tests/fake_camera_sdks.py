"""Fakes of ``pyorbbecsdk`` (pyorbbecsdk2) and ``pyrealsense2`` at the SDK boundary, with a fake device.

Same names and call shapes as the SDKs (see drivers/cameras/femto.py and realsense.py); the fake device
produces ``fps`` frames a second: a colour gradient and a flat depth of ``depth_units`` (times the
SDK's depth scale). ``stalled`` makes reads time out, ``unplugged`` makes them raise as the SDKs do.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np


class FakeDevice:
    """The camera both fakes stream from."""

    def __init__(self, width: int = 64, height: int = 48, fps: int = 50, depth_units: int = 500) -> None:
        self.width, self.height, self.fps, self.depth_units = width, height, fps, depth_units
        self.stalled = False
        self.unplugged = False
        self.serial = "CL8F12345"
        self.frames_sent = 0
        self.wrong_depth_shape = False

    def next_frame(self, timeout_s: float) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Wait a frame period (the timeout when stalled); return colour, depth units, stamp (ms)."""
        if self.unplugged:
            raise RuntimeError("device disconnected")
        if self.stalled:
            time.sleep(timeout_s)
            return None
        time.sleep(1.0 / self.fps)
        self.frames_sent += 1
        color = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        color[..., 0] = np.arange(self.width, dtype=np.uint8)[None, :]
        shape = (self.height // 2, self.width) if self.wrong_depth_shape else (self.height, self.width)
        depth = np.full(shape, self.depth_units, dtype=np.uint16)
        return color, depth, 1000.0 * self.frames_sent / self.fps


def _intrinsic(device: FakeDevice) -> SimpleNamespace:
    return SimpleNamespace(
        width=device.width, height=device.height, fx=50.0, fy=51.0, cx=device.width / 2, cy=device.height / 2
    )


def orbbec_module(device: FakeDevice) -> SimpleNamespace:
    """Return a stand-in for the ``pyorbbecsdk`` module streaming ``device``."""
    fmt = SimpleNamespace(RGB="RGB", Y16="Y16")
    sensor = SimpleNamespace(COLOR_SENSOR="COLOR_SENSOR", DEPTH_SENSOR="DEPTH_SENSOR")
    stream = SimpleNamespace(COLOR_STREAM="COLOR_STREAM")
    calls: list[tuple[object, ...]] = []

    class Frame:
        def __init__(self, data: np.ndarray, stamp_ms: float, fmt_name: str) -> None:
            self._data, self._stamp, self._fmt = data, stamp_ms, fmt_name

        def get_data(self) -> np.ndarray:
            return np.frombuffer(self._data.tobytes(), dtype=np.uint8)

        def get_width(self) -> int:
            return int(self._data.shape[1])

        def get_height(self) -> int:
            return int(self._data.shape[0])

        def get_format(self) -> str:
            return self._fmt

        def get_timestamp(self) -> int:
            return int(self._stamp)

        def get_depth_scale(self) -> float:
            return 1.0  # millimetres per unit

    class FrameSet:
        def __init__(self, color: Frame, depth: Frame) -> None:
            self._color, self._depth = color, depth

        def as_frame_set(self) -> FrameSet:
            return self

        def get_color_frame(self) -> Frame:
            return self._color

        def get_depth_frame(self) -> Frame:
            return self._depth

    class Profile:
        def get_intrinsic(self) -> SimpleNamespace:
            return _intrinsic(device)

    class ProfileList:
        def __init__(self, sensor_type: str) -> None:
            self.sensor_type = sensor_type

        def get_video_stream_profile(self, w: int, h: int, f: str, fps: int) -> Profile:
            calls.append(("color_profile", w, h, f, fps))
            return Profile()

        def get_default_video_stream_profile(self) -> Profile:
            return Profile()

    class Pipeline:
        def __init__(self, dev: object) -> None:
            calls.append(("pipeline", dev))

        def get_stream_profile_list(self, sensor_type: str) -> ProfileList:
            return ProfileList(sensor_type)

        def enable_frame_sync(self) -> None:
            calls.append(("frame_sync",))

        def start(self, config: object) -> None:
            calls.append(("start",))

        def stop(self) -> None:
            calls.append(("stop",))

        def wait_for_frames(self, timeout_ms: int) -> FrameSet | None:
            got = device.next_frame(timeout_ms / 1000.0)
            if got is None:
                return None
            color, depth, stamp = got
            return FrameSet(Frame(color, stamp, "RGB"), Frame(depth, stamp, "Y16"))

    class DeviceList:
        def get_count(self) -> int:
            return 1

        def get_device_by_index(self, i: int) -> str:
            return device.serial

        def get_device_by_serial_number(self, serial: str) -> str:
            if serial != device.serial:
                raise RuntimeError(f"no device with serial {serial}")
            return serial

    class Config:
        def enable_stream(self, profile: object) -> None:
            calls.append(("enable_stream",))

    class AlignFilter:
        def __init__(self, to: str) -> None:
            calls.append(("align", to))

        def process(self, frames: FrameSet) -> FrameSet:
            return frames

    return SimpleNamespace(
        Context=lambda: SimpleNamespace(query_devices=DeviceList),
        Pipeline=Pipeline,
        Config=Config,
        AlignFilter=AlignFilter,
        OBFormat=fmt,
        OBSensorType=sensor,
        OBStreamType=stream,
        calls=calls,
    )


def realsense_module(device: FakeDevice) -> SimpleNamespace:
    """Return a stand-in for the ``pyrealsense2`` module streaming ``device``."""
    calls: list[tuple[object, ...]] = []

    class Frame:
        def __init__(self, data: np.ndarray, stamp_ms: float) -> None:
            self._data, self._stamp = data, stamp_ms

        def __bool__(self) -> bool:
            return True

        def get_data(self) -> np.ndarray:
            return self._data

        def get_timestamp(self) -> float:
            return self._stamp

    class Frames:
        def __init__(self, color: Frame, depth: Frame) -> None:
            self._color, self._depth = color, depth

        def get_color_frame(self) -> Frame:
            return self._color

        def get_depth_frame(self) -> Frame:
            return self._depth

    class Config:
        def enable_device(self, serial: str) -> None:
            calls.append(("enable_device", serial))

        def enable_stream(self, stream: str, w: int, h: int, fmt: str, fps: int) -> None:
            calls.append(("enable_stream", stream, w, h, fmt, fps))

    profile = SimpleNamespace(
        get_device=lambda: SimpleNamespace(
            first_depth_sensor=lambda: SimpleNamespace(get_depth_scale=lambda: 0.001)
        ),
        get_stream=lambda s: SimpleNamespace(
            as_video_stream_profile=lambda: SimpleNamespace(
                get_intrinsics=lambda: SimpleNamespace(
                    width=device.width,
                    height=device.height,
                    fx=50.0,
                    fy=51.0,
                    ppx=device.width / 2,
                    ppy=device.height / 2,
                )
            )
        ),
    )

    class Pipeline:
        def start(self, config: Config) -> SimpleNamespace:
            calls.append(("start",))
            return profile

        def stop(self) -> None:
            calls.append(("stop",))

        def try_wait_for_frames(self, timeout_ms: int) -> tuple[bool, Frames | None]:
            got = device.next_frame(timeout_ms / 1000.0)
            if got is None:
                return False, None
            color, depth, stamp = got
            return True, Frames(Frame(color, stamp), Frame(depth, stamp))

    return SimpleNamespace(
        pipeline=Pipeline,
        config=Config,
        align=lambda to: SimpleNamespace(process=lambda frames: frames),
        stream=SimpleNamespace(depth="depth", color="color"),
        format=SimpleNamespace(z16="z16", rgb8="rgb8"),
        calls=calls,
    )
