"""``StreamingCamera``: the latest aligned RGB-D frame of a vendor SDK, held by a background thread.

A :class:`RgbdSource` wraps one SDK (``drivers.cameras.femto``, ``drivers.cameras.realsense``): it
delivers colour and depth aligned to colour, in metres, with the device's timestamp, and the colour
intrinsics. :class:`StreamingCamera` reads it on its own thread, so :meth:`StreamingCamera.capture`
never waits on the device: it returns the latest frame with the camera pose now (arm pose composed with
the hand-eye transform; the frame is at most one frame period plus ``max_frame_age_s`` old). A latest
frame older than ``max_frame_age_s``, an SDK error or a frame that does not match the intrinsics is a
:class:`~drivers.protocols.DeviceFault` (the tree sees it through :meth:`StreamingCamera.fault`;
``capture`` raises :class:`~drivers.protocols.DeviceFaultError`), never a hang.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drivers.protocols import DeviceFault, DeviceFaultError, FaultKind
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, RGBDFrame


@dataclass(frozen=True)
class RawFrame:
    """One frame as a source delivers it.

    Attributes:
        color: (H, W, 3) uint8 RGB.
        depth_m: (H, W) float32 depth along the optical axis, aligned to colour (m; 0 = invalid).
        device_stamp_s: the device's timestamp of the colour frame (s, device clock).

    """

    color: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    device_stamp_s: float


class RgbdSource(Protocol):
    """One vendor SDK's colour + aligned depth stream."""

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Return the colour intrinsics (depth is aligned to colour)."""
        ...

    def read(self, timeout_s: float) -> RawFrame | None:
        """Return the next frame, or None when none came within ``timeout_s``."""
        ...

    def close(self) -> None:
        """Stop the stream and release the device."""
        ...


class StreamingCamera:
    """Satisfies :class:`drivers.protocols.Camera` over an :class:`RgbdSource`.

    Args:
        source: the SDK stream.
        pose: ``T_world_camera`` now (``T_world_tcp @ T_tcp_camera``).
        clock: the run's clock (s), used for frame stamps and the frame age.
        max_frame_age_s: a latest frame older than this is a stalled camera.
        read_timeout_s: the longest one SDK read may wait (s).

    """

    def __init__(
        self,
        source: RgbdSource,
        *,
        pose: Callable[[], Mat4],
        clock: Callable[[], float] = time.monotonic,
        max_frame_age_s: float = 0.5,
        read_timeout_s: float = 0.1,
    ) -> None:
        self._source, self._pose, self._clock = source, pose, clock
        self._max_age, self._read_timeout = max_frame_age_s, read_timeout_s
        self._intrinsics = source.intrinsics
        self._lock = threading.Lock()
        self._latest: tuple[RawFrame, float] | None = None
        self._error: DeviceFault | None = None
        self._seq = 0
        self._started_s = clock()
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="camera-grabber", daemon=True)
        self._thread.start()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the aligned colour and depth images."""
        return self._intrinsics

    @property
    def last_device_stamp_s(self) -> float | None:
        """The device timestamp of the latest frame (s, device clock), or None before the first."""
        with self._lock:
            return None if self._latest is None else self._latest[0].device_stamp_s

    def capture(self) -> RGBDFrame:
        """Return the latest frame with the camera pose now.

        Raises:
            DeviceFaultError: the camera is faulted (see :meth:`fault`).

        """
        fault = self.fault()
        if fault is not None:
            raise DeviceFaultError(fault)
        with self._lock:
            latest, seq = self._latest, self._seq
        if latest is None:
            raise DeviceFaultError(DeviceFault("camera", FaultKind.STALLED, "no frame received yet"))
        raw, stamp_s = latest
        return RGBDFrame(raw.color, raw.depth_m, self._intrinsics, self._pose(), stamp_s, seq)

    def fault(self) -> DeviceFault | None:
        """Return an SDK error, or a stall when the latest frame (or the first, after start) is overdue."""
        with self._lock:
            if self._error is not None:
                return self._error
            received_s = self._started_s if self._latest is None else self._latest[1]
            none_yet = self._latest is None
        age = self._clock() - received_s
        if age <= self._max_age:
            return None
        what = "no frame since the stream started" if none_yet else "no new frame"
        return DeviceFault("camera", FaultKind.STALLED, f"{what} for {age:.2f} s (limit {self._max_age} s)")

    def wait_for_frame(self, timeout_s: float) -> bool:
        """Block until a first frame arrived (bring-up only, never in a tree); True if one did."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._latest is not None or self._error is not None:
                    return self._latest is not None
            time.sleep(0.01)
        return False

    def close(self) -> None:
        """Stop the grabber thread and release the device."""
        self._running = False
        self._thread.join(timeout=2.0 * self._read_timeout + 1.0)
        self._source.close()

    def _loop(self) -> None:
        while self._running:
            try:
                raw = self._source.read(self._read_timeout)
            except Exception as exc:  # noqa: BLE001 - any SDK error is a device fault, the thread must not die silently
                with self._lock:
                    self._error = DeviceFault("camera", FaultKind.CONNECTION_LOST, f"camera SDK error: {exc}")
                return
            if raw is None:
                continue
            problem = self._mismatch(raw)
            with self._lock:
                if problem is not None:
                    self._error = DeviceFault("camera", FaultKind.DEVICE_ERROR, problem)
                    return
                self._seq += 1
                self._latest = (raw, self._clock())

    def _mismatch(self, raw: RawFrame) -> str | None:
        shape = (self._intrinsics.height, self._intrinsics.width)
        if raw.color.shape != (*shape, 3) or raw.depth_m.shape != shape:
            return (
                f"frame shapes colour {raw.color.shape}, depth {raw.depth_m.shape} do not match the "
                f"intrinsics {shape}: is depth aligned to colour?"
            )
        return None
