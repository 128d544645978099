"""Camera adapters against fakes at the SDK boundary: aligned metric frames, intrinsics, stalls, unplugs."""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest
from fake_camera_sdks import FakeDevice, orbbec_module, realsense_module

from drivers.cameras.femto import FemtoMegaSource
from drivers.cameras.realsense import RealSenseSource
from drivers.cameras.streaming import StreamingCamera
from drivers.fake import FakeArm
from drivers.protocols import Camera, DeviceFaultError, FaultKind, MotionError
from drivers.safety import SafeArm, SafetyLimits
from drivers.sdk_import import DriverUnavailableError, import_sdk
from visograsp_bt.core.transforms import make_transform

T_WORLD_CAMERA = make_transform(t=[0.1, 0.2, 0.5])
MAX_AGE_S = 0.2


def _camera(source: FemtoMegaSource | RealSenseSource) -> StreamingCamera:
    camera = StreamingCamera(
        source, pose=lambda: T_WORLD_CAMERA, max_frame_age_s=MAX_AGE_S, read_timeout_s=0.05
    )
    assert camera.wait_for_frame(2.0)
    return camera


def _wait_for_fault(camera: StreamingCamera) -> None:
    deadline = time.monotonic() + 2.0
    while camera.fault() is None:
        assert time.monotonic() < deadline, "no fault reported"
        time.sleep(0.02)


def test_femto_frames_are_aligned_metric_and_posed() -> None:
    device = FakeDevice()
    sdk = orbbec_module(device)
    camera = _camera(FemtoMegaSource(device.serial, 64, 48, 30, sdk=sdk))
    try:
        assert isinstance(camera, Camera)
        assert ("color_profile", 64, 48, "RGB", 30) in sdk.calls and ("align", "COLOR_STREAM") in sdk.calls
        frame = camera.capture()
        assert frame.color.shape == (48, 64, 3) and frame.color.dtype == np.uint8
        assert frame.depth_m.dtype == np.float32 and np.allclose(frame.depth_m, 0.5)
        assert frame.intrinsics == camera.intrinsics and camera.intrinsics.fx == 50.0
        assert np.allclose(frame.T_world_camera, T_WORLD_CAMERA)
        assert abs(frame.stamp_s - time.monotonic()) < 0.5
        time.sleep(0.1)
        later = camera.capture()
        assert later.seq > frame.seq and later.stamp_s > frame.stamp_s
        assert camera.last_device_stamp_s is not None and camera.last_device_stamp_s > 0
    finally:
        camera.close()
    assert ("stop",) in sdk.calls


def test_stalled_camera_is_a_fault_and_capture_does_not_hang() -> None:
    device = FakeDevice()
    camera = _camera(FemtoMegaSource(None, 64, 48, 30, sdk=orbbec_module(device)))
    try:
        assert camera.fault() is None
        device.stalled = True
        _wait_for_fault(camera)
        fault = camera.fault()
        assert fault is not None and fault.kind is FaultKind.STALLED and "no new frame" in fault.message
        t0 = time.monotonic()
        with pytest.raises(DeviceFaultError):
            camera.capture()
        assert time.monotonic() - t0 < 0.05
        device.stalled = False
        assert camera.wait_for_frame(1.0)
        time.sleep(0.1)
        assert camera.fault() is None
    finally:
        camera.close()


def test_unplugged_camera_is_a_connection_fault() -> None:
    device = FakeDevice()
    camera = _camera(RealSenseSource(None, 64, 48, 30, sdk=realsense_module(device)))
    try:
        device.unplugged = True
        _wait_for_fault(camera)
        fault = camera.fault()
        assert (
            fault is not None and fault.kind is FaultKind.CONNECTION_LOST and "disconnected" in fault.message
        )
    finally:
        camera.close()


def test_realsense_depth_scale_serial_and_streams() -> None:
    device = FakeDevice(depth_units=731)
    sdk = realsense_module(device)
    source = RealSenseSource("123456789", 64, 48, 30, sdk=sdk)
    camera = _camera(source)
    try:
        assert ("enable_device", "123456789") in sdk.calls
        assert ("enable_stream", "depth", 64, 48, "z16", 30) in sdk.calls
        assert ("enable_stream", "color", 64, 48, "rgb8", 30) in sdk.calls
        assert source.depth_scale_m == 0.001
        frame = camera.capture()
        assert np.allclose(frame.depth_m, 0.731) and frame.color[0, 10, 0] == 10
        assert (camera.intrinsics.cx, camera.intrinsics.cy) == (32.0, 24.0)
    finally:
        camera.close()


def test_frames_not_aligned_to_colour_are_a_device_error() -> None:
    device = FakeDevice()
    device.wrong_depth_shape = True
    camera = StreamingCamera(
        FemtoMegaSource(None, 64, 48, 30, sdk=orbbec_module(device)), pose=lambda: np.eye(4)
    )
    try:
        _wait_for_fault(camera)
        fault = camera.fault()
        assert fault is not None and fault.kind is FaultKind.DEVICE_ERROR and "aligned" in fault.message
    finally:
        camera.close()


def test_a_stalled_camera_stops_the_arm_through_the_safety_layer() -> None:
    device = FakeDevice()
    camera = _camera(FemtoMegaSource(None, 64, 48, 30, sdk=orbbec_module(device)))
    arm = FakeArm()
    limits = SafetyLimits(np.full(3, -1.0), np.full(3, 1.0), np.full(6, -3.0), np.full(6, 3.0), 0.2, 0.5)
    safe = SafeArm(arm, limits, watch=(camera,))
    try:
        assert safe.command_velocity(np.array([0.01, 0.0, 0.0]), np.zeros(3)).error is MotionError.NONE
        device.stalled = True
        _wait_for_fault(camera)
        assert safe.poll() is not None and arm.stops == 1
        assert safe.motion_state().error is MotionError.DRIVER_FAULT
    finally:
        camera.close()


def test_missing_camera_sdk_names_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyorbbecsdk", None)
    with pytest.raises(DriverUnavailableError, match="pyorbbecsdk2"):
        FemtoMegaSource(None, 640, 480, 30)
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(DriverUnavailableError, match="pyrealsense2"):
        import_sdk("pyrealsense2", "pyrealsense2")
