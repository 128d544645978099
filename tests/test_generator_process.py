"""The grasp generator in a child process: the same grasps as in the tree's process, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from visograsp_bt.core.types import CameraIntrinsics, GraspSet, OrientedBox, RGBDFrame
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.grasping.generator_process import GeneratorProcess
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.grasping.synthetic import Box, Cylinder, render_depth

INTR = CameraIntrinsics.femto_mega()
BOX = Box((0.0, 0.0), (0.05, 0.07, 0.06), yaw_rad=0.6)
CAN = Cylinder((0.02, 0.0), 0.03, 0.1)
FRAMES = [
    render_depth([BOX], INTR, view_on_sphere([0.0, 0.0, 0.03], 0.45, 45.0, 180.0)),
    render_depth([CAN], INTR, view_on_sphere([0.0, 0.0, 0.05], 0.4, 60.0, 90.0)),
]


class RaisingGenerator:
    """A generator whose second call raises (picklable: module level)."""

    num_bins = 19

    def __init__(self) -> None:
        self.calls = 0

    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        self.calls += 1
        if self.calls > 1:
            raise ValueError("depth image has no valid pixel")
        return GraspSet.empty(self.num_bins)


def test_the_child_gives_exactly_the_grasps_of_the_same_generator_in_this_process() -> None:
    inline = GeometricGraspGenerator()
    roi = OrientedBox(np.array([0.0, 0.0, 0.03]), np.eye(3), np.array([0.05, 0.05, 0.05]))
    with GeneratorProcess(GeometricGraspGenerator()) as remote:
        assert remote.num_bins == inline.num_bins
        for frame in FRAMES:
            for box in (None, roi):
                expected, got = inline.generate(frame, roi=box), remote.generate(frame, roi=box)
                assert len(got) > 0
                for name in ("contacts", "baseline_mu", "kappa", "approach_scores", "widths", "quality"):
                    assert np.array_equal(getattr(got, name), getattr(expected, name)), name


def test_an_error_in_the_child_is_raised_in_the_caller_with_its_traceback() -> None:
    with GeneratorProcess(RaisingGenerator()) as remote:
        assert len(remote.generate(FRAMES[0])) == 0
        with pytest.raises(RuntimeError) as info:
            remote.generate(FRAMES[0])
        assert "grasp generation failed in its process" in str(info.value)
        assert "ValueError: depth image has no valid pixel" in str(info.value)
        with pytest.raises(RuntimeError, match="no valid pixel"):  # the child lives on after a failure
            remote.generate(FRAMES[0])
        remote._process.kill()  # noqa: SLF001 - a child that dies (killed, out of memory)
        remote._process.join(10)  # noqa: SLF001
        with pytest.raises(RuntimeError, match=r"the grasp generator process has ended \(exit code -9\)"):
            remote.generate(FRAMES[0])


def test_close_ends_the_child_and_can_be_called_twice() -> None:
    remote = GeneratorProcess(GeometricGraspGenerator())
    remote.close()
    remote.close()
    assert remote._process.exitcode == 0  # noqa: SLF001 - it ended on its own, not terminated
    with pytest.raises(RuntimeError, match="has ended"):
        remote.generate(FRAMES[0])
