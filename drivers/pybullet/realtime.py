"""``RealtimeSimWorld``: the PyBullet world moving by itself in real time, as a robot does.

A physics thread steps a :class:`drivers.pybullet.world.SimWorld` paced to the wall clock and renders
the wrist camera at a fixed rate of sim time; the tree ticks on the wall clock in the main thread and
talks to the same asynchronous interfaces a hardware driver offers: motions start and are polled,
:meth:`LatestFrameCamera.capture` returns the latest frame the driver holds without rendering.

PyBullet is not thread-safe: every call into the client, from the physics thread or through this
world's devices, runs under one re-entrant lock (:attr:`RealtimeSimWorld.lock`). The physics thread
holds it for ``RealtimeSettings.substeps_per_lock`` physics steps at a time, so a device call waits at
most that long plus one frame render.

When the machine cannot step physics as fast as the wall clock runs, the world degrades honestly: sim
time falls behind wall time (the robot moves slower than commanded, in wall seconds) and the lag is
measured; a backlog beyond ``max_catch_up_s`` is dropped rather than made up in a burst.
:meth:`RealtimeSimWorld.stats` reports the real-time factor and the lag.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.protocols import DeviceFault, DeviceFaultError, FaultKind
from drivers.pybullet.camera import SimCamera
from drivers.pybullet.world import SimWorld
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import CameraIntrinsics, InstanceSegmentation, RGBDFrame

PACING_POLL_S = 0.002
"""Wall seconds the physics thread waits before checking again when it is ahead of the run's clock."""


@dataclass(frozen=True)
class RealtimeSettings:
    """Pacing of the real-time simulator.

    Attributes:
        frame_rate_hz: camera frames rendered per second of sim time while the tree takes them.
        idle_frame_rate_hz: frames per second of sim time while nobody takes them (during a grasp):
            rendering is most of the simulator's cost besides physics, and the latest frame stays at
            most this period old.
        substeps_per_lock: physics steps per hold of the lock (at 240 Hz, 4 steps = 16.7 ms of sim time).
        max_catch_up_s: sim time may trail wall time by this much and catch up by running faster; a
            larger backlog is dropped (counted in :attr:`RealtimeStats.dropped_s`) (s).

    """

    frame_rate_hz: float = 10.0
    idle_frame_rate_hz: float = 2.0
    substeps_per_lock: int = 4
    max_catch_up_s: float = 0.25


@dataclass(frozen=True)
class RealtimeStats:
    """How well the simulator kept up with the wall clock.

    Attributes:
        wall_s: time on the run's clock since the physics thread started (s): wall seconds, times the
            clock's rate when it is slowed.
        sim_s: sim time stepped meanwhile (s).
        real_time_factor: ``sim_s / wall_s`` (1.0 = kept up with the run's clock).
        lag_s: how far sim time trails the run's clock now (s): ``wall_s - sim_s``.
        dropped_s: backlog dropped instead of made up (s); ``lag_s`` minus this is the backlog.
        frames: camera frames rendered.
        physics_cpu_s: CPU time of the physics thread (stepping and rendering) (s): ``sim_s`` over it
            is the real-time factor this simulator reaches with a core to itself, whatever the
            machine's load.

    """

    wall_s: float
    sim_s: float
    real_time_factor: float
    lag_s: float
    dropped_s: float
    frames: int
    physics_cpu_s: float

    def to_dict(self) -> dict[str, float]:
        """Plain-JSON form, times rounded to 1 ms."""
        values = dataclasses.asdict(self).items()
        return {k: v if isinstance(v, int) else round(float(v), 3) for k, v in values}


class Serialised:
    """Any driver object whose every attribute read and method call runs under ``lock``.

    Used for the simulator's devices and the referee (called from the tick thread while the physics
    thread steps); a fault of the physics thread is raised from every call.
    """

    def __init__(self, target: Any, lock: threading.RLock, fault: Callable[[], BaseException | None]) -> None:
        self._target, self._lock, self._fault = target, lock, fault

    def __getattr__(self, name: str) -> Any:
        self._raise_fault()
        with self._lock:
            value = getattr(self._target, name)
        if not callable(value):
            return value

        def call(*args: Any, **kwargs: Any) -> Any:
            self._raise_fault()
            with self._lock:
                return value(*args, **kwargs)

        return call

    def _raise_fault(self) -> None:
        error = self._fault()
        if error is not None:
            raise RuntimeError(f"the simulator thread failed: {type(error).__name__}: {error}") from error


class LatestFrameCamera:
    """The wrist camera as a streaming driver: frames are rendered by the physics thread.

    :meth:`capture` returns the latest rendered frame at once (the same frame again when no newer one
    exists; its ``seq`` tells). Frames are stamped with the wall clock of the run when rendered.
    """

    def __init__(
        self, camera: SimCamera, now_s: Callable[[], float], fault: Callable[[], BaseException | None]
    ) -> None:
        self._camera, self._now_s, self._fault = camera, now_s, fault
        self._latest: tuple[RGBDFrame, InstanceSegmentation] | None = None
        self._handed: InstanceSegmentation | None = None
        self._guard = threading.Lock()
        self.frames = 0
        self.taken = False
        self.rendered_at_s = 0.0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole model of the aligned colour and depth images."""
        return self._camera.intrinsics

    def render(self, sim_time_s: float) -> None:
        """Render a frame now (physics thread, under the world's lock) at sim time ``sim_time_s``."""
        frame = self._camera.capture()
        frame = dataclasses.replace(frame, stamp_s=self._now_s())
        with self._guard:
            self._latest = (frame, self._camera.last_segmentation())
            self.frames += 1
            self.taken = False
            self.rendered_at_s = sim_time_s

    def capture(self) -> RGBDFrame:
        """Return the latest frame the driver holds (never renders, never waits).

        Raises:
            DeviceFaultError: the physics thread failed (no frame will come any more).

        """
        fault = self.fault()
        if fault is not None:
            raise DeviceFaultError(fault)
        with self._guard:
            if self._latest is None:
                raise RuntimeError("the camera has delivered no frame yet (start the world first)")
            frame, self._handed = self._latest
            self.taken = True
        return frame

    def peek(self) -> RGBDFrame | None:
        """Return the latest frame without taking it (an observer such as the recording), or None."""
        with self._guard:
            return None if self._latest is None else self._latest[0]

    def fault(self) -> DeviceFault | None:
        """Return ``STALLED`` once the physics thread stopped rendering (it failed), else None."""
        error = self._fault()
        if error is None:
            return None
        return DeviceFault("camera", FaultKind.STALLED, f"the simulator thread failed: {error}")

    def last_segmentation(self) -> InstanceSegmentation:
        """Instance ids of the frame :meth:`capture` returned last (simulated detector only)."""
        with self._guard:
            if self._handed is None:
                raise RuntimeError("no frame has been captured yet")
            return self._handed


class RealtimeSimWorld:
    """A :class:`SimWorld` stepping itself in real time; satisfies :class:`drivers.protocols.World`.

    Args:
        world: the simulated cell, set up (scene settled, arm at its start pose) and not yet stepping.
        now_s: the run's wall clock (pacing and frame stamps), e.g. ``WallClock.now_s``; a slowed
            clock (``WallClock(rate=...)``) slows the world with it.
        settings: pacing.

    Attributes:
        arm: the arm, every call serialised with the physics thread.
        gripper: the gripper, likewise.
        camera: the streaming camera.
        lock: the lock every PyBullet call runs under.

    """

    def __init__(
        self, world: SimWorld, now_s: Callable[[], float], settings: RealtimeSettings | None = None
    ) -> None:
        self._world, self._now_s = world, now_s
        self._settings = settings or RealtimeSettings()
        self.lock = threading.RLock()
        self._fault: BaseException | None = None
        self.arm = Serialised(world.arm, self.lock, lambda: self._fault)
        self.gripper = Serialised(world.gripper, self.lock, lambda: self._fault)
        self.camera = LatestFrameCamera(world.camera, now_s, lambda: self._fault)
        self._hooks: list[Callable[[], None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wall0_s = self._sim0_s = 0.0
        self._dropped_s = 0.0
        self._physics_cpu_s = 0.0

    @property
    def T_world_base(self) -> Mat4:
        """Pose of the robot base in the world (a constant of the cell)."""
        return self._world.T_world_base.copy()

    @property
    def physics_dt_s(self) -> float:
        """Period of one physics step (s of sim time)."""
        return self._world.physics_dt_s

    def serialised(self, target: Any) -> Serialised:
        """``target`` (e.g. the referee) with every call serialised with the physics thread."""
        return Serialised(target, self.lock, lambda: self._fault)

    def add_substep_hook(self, hook: Callable[[], None]) -> None:
        """Call ``hook`` after every physics step, on the physics thread under the lock (the referee)."""
        self._hooks.append(hook)

    def start(self) -> None:
        """Render the first frame and start the physics thread."""
        with self.lock:
            self.camera.render(self._world.now_s())
        self._wall0_s, self._sim0_s = self._now_s(), self._world.now_s()
        self._thread = threading.Thread(target=self._run, name="realtime-physics", daemon=True)
        self._thread.start()

    def now_s(self) -> float:
        """Return the run's clock: wall time."""
        return self._now_s()

    def sim_time_s(self) -> float:
        """Sim time the physics has stepped (s)."""
        return self._world.now_s()

    def step(self, dt_s: float) -> None:
        """Wait ``dt_s`` on the run's clock (the world moves by itself, as on hardware)."""
        end_s = self._now_s() + dt_s
        while self._now_s() < end_s and self._fault is None:
            time.sleep(PACING_POLL_S)

    def stats(self) -> RealtimeStats:
        """Real-time factor and lag so far."""
        wall = max(self._now_s() - self._wall0_s, 1e-9)
        sim = self._world.now_s() - self._sim0_s
        return RealtimeStats(
            wall, sim, sim / wall, wall - sim, self._dropped_s, self.camera.frames, self._physics_cpu_s
        )

    def close(self) -> None:
        """Stop the physics thread, then the simulator (nothing moves once it stops stepping)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self.lock:
            self._world.close()

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # noqa: BLE001 - reported to the tick thread by every device call
            self._fault = exc

    def _loop(self) -> None:
        s, world, dt = self._settings, self._world, self._world.physics_dt_s
        frame_period_s, idle_period_s = 1.0 / s.frame_rate_hz, 1.0 / s.idle_frame_rate_hz
        next_frame_s = world.now_s() + frame_period_s
        cpu0_s = time.thread_time()
        while not self._stop.is_set():
            self._physics_cpu_s = time.thread_time() - cpu0_s
            ahead_s = (world.now_s() - self._sim0_s) - (self._now_s() - self._wall0_s - self._dropped_s)
            if ahead_s > 0.0:
                self._stop.wait(PACING_POLL_S)
                continue
            if -ahead_s > s.max_catch_up_s:
                self._dropped_s += -ahead_s - s.max_catch_up_s
            with self.lock:
                for _ in range(s.substeps_per_lock):
                    world.step(dt)
                    for hook in self._hooks:
                        hook()
                now_s = world.now_s()
                due = now_s >= next_frame_s - 1e-9 and self.camera.taken
                if due or now_s - self.camera.rendered_at_s >= idle_period_s - 1e-9:
                    self.camera.render(now_s)
                    next_frame_s = max(next_frame_s + frame_period_s, now_s)
            time.sleep(0)  # let the tick thread take the lock between bursts
