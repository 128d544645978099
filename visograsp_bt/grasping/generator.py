"""The grasp generator interface: one RGB-D frame in, a batch of contact grasps out (paper §IV-D)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame

NUM_APPROACH_BINS = 19
"""K, the number of approach bins in the plane ⊥ baseline (vMF-Contact uses 19)."""


@runtime_checkable
class GraspGenerator(Protocol):
    """Infers contact grasps G_t = {(c, mu, kappa, Delta, w, q)_n} from one frame.

    Implementations: :class:`~visograsp_bt.grasping.geometric_generator.GeometricGraspGenerator`
    (embedded default, no weights) and
    :class:`~visograsp_bt.grasping.learned_generator.LearnedGraspGenerator` (vMF-Contact-style network).
    """

    @property
    def num_bins(self) -> int:
        """K, the number of approach bins of every grasp produced."""
        ...

    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        """Grasps on the frame's point cloud, in the world frame.

        Args:
            frame: depth (and colour) with intrinsics and camera pose.
            roi: when given, only contacts inside this box (grown by the generator's margin) are
                returned; collisions are still checked against the whole cloud.

        Returns:
            The batch of grasps (possibly empty), quality in [0, 1].

        """
        ...
