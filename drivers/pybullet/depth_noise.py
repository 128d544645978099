"""Depth errors of the simulated wrist camera: sensor noise and the artefacts at object edges.

* :func:`apply_depth_noise`: VGN's ``apply_noise`` ("dex" model) with an explicit RNG: multiplicative
  gamma noise on the whole image (a scale error) plus spatially correlated Gaussian noise, Gaussian
  samples on a coarse grid upsampled bicubically to the image (Mahler et al., Dex-Net 2.0; Breyer et
  al., VGN). :class:`DepthNoiseParams` holds VGN's values (``--depth-noise``);
  :data:`FEMTO_MEGA_NOISE` those of the realistic perception profile.
* :func:`add_edge_artifacts`: flying pixels where the depth jumps (a time-of-flight pixel that sees
  foreground and background reads a depth in between) and random dropouts; a renderer has neither.

:data:`FEMTO_MEGA_NOISE` is our reading of the class of sensor, not a measurement of one: the Orbbec
Femto Mega carries the Azure Kinect's time-of-flight depth module, whose data sheet bounds the
systematic error by 11 mm + 0.1 % of the distance and the random error by 17 mm (1 sigma) over its
whole range; at the 0.3-0.6 m of a wrist camera we take a 0.1 % scale error (sigma), 1.5 mm correlated
noise, flying pixels on half the edge pixels and 1 % dropouts. The constant offset of the systematic
error is left out (calibration removes it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from visograsp_bt.core.types import RGBDFrame


@dataclass(frozen=True)
class DepthNoiseParams:
    """Parameters of the depth noise model (VGN's values as defaults).

    Attributes:
        gamma_shape: shape k of the multiplicative gamma factor (mean k * theta = 1; sigma 1 / sqrt(k)).
        gamma_scale: scale theta of the gamma factor.
        gp_sigma_m: standard deviation of the correlated Gaussian noise (m).
        gp_rescale_factor: the Gaussian field is sampled on a grid this many times coarser than the image.

    """

    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    gp_sigma_m: float = 0.005
    gp_rescale_factor: int = 4


@dataclass(frozen=True)
class EdgeArtifactParams:
    """Depth artefacts at object edges that a renderer does not produce.

    Attributes:
        edge_jump_m: pixels whose 3x3 neighbourhood spans more depth than this are edge pixels (m).
        flying_pixel_probability: an edge pixel takes a random depth between its neighbours' min and max.
        dropout_probability: fraction of all valid pixels that read invalid (0).

    """

    edge_jump_m: float = 0.02
    flying_pixel_probability: float = 0.5
    dropout_probability: float = 0.01


FEMTO_MEGA_NOISE = DepthNoiseParams(gamma_shape=1.0e6, gamma_scale=1.0e-6, gp_sigma_m=0.0015)
"""Depth noise of the realistic profile (see the module docstring for where the figures come from)."""

FEMTO_MEGA_EDGES = EdgeArtifactParams()
"""Edge artefacts of the realistic profile: flying pixels on half the edge pixels, 1 % dropouts."""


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


def edge_artifacts(
    depth_m: NDArray[np.float32], rng: np.random.Generator, *, params: EdgeArtifactParams
) -> NDArray[np.float32]:
    """A copy of a depth image with flying pixels at depth edges and dropouts."""
    d = depth_m.astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    lo = ndimage.minimum_filter(np.where(valid, d, np.inf), size=3)
    hi = ndimage.maximum_filter(np.where(valid, d, 0.0), size=3)
    edge = valid & (hi - lo > params.edge_jump_m)
    fly = edge & (rng.random(d.shape) < params.flying_pixel_probability)
    out = d.copy()
    out[fly] = lo[fly] + rng.random(int(fly.sum())) * (hi[fly] - lo[fly])
    out[~valid | (rng.random(d.shape) < params.dropout_probability)] = 0.0
    return out.astype(np.float32)


def add_edge_artifacts(
    frame: RGBDFrame, *, params: EdgeArtifactParams, rng: np.random.Generator
) -> RGBDFrame:
    """A copy of ``frame`` with :func:`edge_artifacts` applied to its depth."""
    return replace(frame, depth_m=edge_artifacts(frame.depth_m, rng, params=params))
