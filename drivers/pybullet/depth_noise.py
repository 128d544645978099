"""Depth noise of a structured-light / ToF sensor: VGN's ``apply_noise`` ("dex" model), with an explicit RNG.

Multiplicative gamma noise on the whole image (a scale error) plus spatially correlated Gaussian noise:
Gaussian samples on a coarse grid, upsampled bicubically to the image (Mahler et al., Dex-Net 2.0;
Breyer et al., VGN).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DepthNoiseParams:
    """Parameters of the depth noise model (VGN's values as defaults).

    Attributes:
        gamma_shape: shape k of the multiplicative gamma factor (mean k * theta = 1).
        gamma_scale: scale theta of the gamma factor.
        gp_sigma_m: standard deviation of the correlated Gaussian noise (m).
        gp_rescale_factor: the Gaussian field is sampled on a grid this many times coarser than the image.

    """

    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    gp_sigma_m: float = 0.005
    gp_rescale_factor: int = 4


def apply_depth_noise(
    depth_m: NDArray[np.float32], rng: np.random.Generator, *, params: DepthNoiseParams
) -> NDArray[np.float32]:
    """A noisy copy of a depth image; invalid pixels (0) stay invalid.

    Args:
        depth_m: (H, W) metric depth, 0 = invalid.
        rng: the random generator (seeded by the world for reproducibility).
        params: noise parameters.

    Returns:
        The noisy depth image (float32).

    """
    h, w = depth_m.shape
    valid = depth_m > 0
    noisy = depth_m.astype(np.float64) * rng.gamma(params.gamma_shape, params.gamma_scale)
    gh = max(1, h // params.gp_rescale_factor)
    gw = max(1, w // params.gp_rescale_factor)
    field = rng.normal(0.0, params.gp_sigma_m, size=(gh, gw))
    noisy += cv2.resize(field, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.where(valid & (noisy > 0), noisy, 0.0).astype(np.float32)
