"""Named perception profiles (``--perception-profile ideal|realistic``): what simulated perception gets wrong.

* ``ideal`` — noise-free rendered depth, a perfect detector and segmenter, no naming errors (the
  simulated backends as configured; the default, and what every figure before the profiles used).
* ``realistic`` — at documented rates:

  - depth noise of the Femto Mega class on the wrist camera
    (:data:`drivers.pybullet.depth_noise.FEMTO_MEGA_NOISE`: 0.1 % scale error, 1.5 mm correlated noise)
    and flying pixels on half the depth-edge pixels plus 1 % dropouts
    (:data:`drivers.pybullet.depth_noise.FEMTO_MEGA_EDGES`);
  - missed small masks: the detector misses an instance under :attr:`PerceptionProfile.small_mask_px`
    pixels (at 320x240: about a 5 cm object half hidden at 0.5 m) with probability
    :attr:`PerceptionProfile.miss_small_probability` per frame;
  - eroded mask edges: every mask loses :attr:`PerceptionProfile.erode_px` pixels at its border;
  - label confusions: an instance is named as a visible look-alike (same noun, other colour) with
    probability :attr:`PerceptionProfile.lookalike_probability` per frame.

The rates are our choice for a plausible real system, not measured on a robot. The degradations act on
the ``simulated`` backends (the perception file's choice of backend stays as it is); the depth noise
acts on whatever sees the depth image. Every degradation is seeded by the trial seed, so trials repeat.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.config import PerceptionConfig


@dataclass(frozen=True)
class PerceptionProfile:
    """One named profile.

    Attributes:
        name: the profile's name.
        sensor_noise: the camera adds Femto Mega-class depth noise and edge artefacts.
        small_mask_px: instances under this many pixels may be missed by the detector.
        miss_small_probability: probability of missing such an instance in a frame.
        erode_px: erosion of every mask (px).
        lookalike_probability: probability that an instance is named as a visible look-alike in a frame.

    """

    name: str
    sensor_noise: bool = False
    small_mask_px: int = 0
    miss_small_probability: float = 0.0
    erode_px: int = 0
    lookalike_probability: float = 0.0


PROFILES: dict[str, PerceptionProfile] = {
    "ideal": PerceptionProfile("ideal"),
    "realistic": PerceptionProfile(
        "realistic",
        sensor_noise=True,
        small_mask_px=300,
        miss_small_probability=0.3,
        erode_px=1,
        lookalike_probability=0.1,
    ),
}
"""The profiles by name."""

DEFAULT_PROFILE = "ideal"


def perception_profile(name: str) -> PerceptionProfile:
    """The profile called ``name``.

    Raises:
        UserInputError: an unknown name.

    """
    if name not in PROFILES:
        raise UserInputError(f"--perception-profile '{name}': expected one of {', '.join(PROFILES)}")
    return PROFILES[name]


def apply_profile(config: PerceptionConfig, profile: PerceptionProfile, seed: int) -> PerceptionConfig:
    """``config`` with the profile's detector, segmenter and naming degradations, seeded by ``seed``.

    ``ideal`` returns ``config`` unchanged.
    """
    if profile == PROFILES["ideal"]:
        return config
    simulated = replace(
        config.simulated,
        small_mask_px=profile.small_mask_px,
        miss_small_probability=profile.miss_small_probability,
        erode_px=profile.erode_px,
        lookalike_probability=profile.lookalike_probability,
        seed=seed,
    )
    return replace(config, simulated=simulated)
