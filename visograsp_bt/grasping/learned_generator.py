"""A vMF-Contact-style learned grasp generator: per-point baseline vMF, approach bins, width, graspness.

The network (a PointNet-style backbone, paper §IV-D uses PointNeXt-B) predicts for every point a
contact grasp: mu from a normalised 3-vector, kappa = exp(.) clamped, K approach-bin logits, width
and graspness. Training data and weights are not shipped; a checkpoint is loaded from a local file.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.generator import NUM_APPROACH_BINS
from visograsp_bt.grasping.gripper import ROBOTIQ_2F85_STROKE_M
from visograsp_bt.grasping.pointcloud import CloudParams, in_roi, surface_cloud

LOG_4PI = math.log(4.0 * math.pi)


@dataclass(frozen=True)
class NetConfig:
    """Architecture of :class:`VMFContactNet` (stored in every checkpoint).

    Attributes:
        num_bins: K approach bins.
        hidden: width of the per-point features.
        global_dim: width of the max-pooled scene feature.
        log_kappa_min: lower clamp of log kappa.
        log_kappa_max: upper clamp of log kappa.
        max_width_m: widths are predicted in (0, max_width_m).

    """

    num_bins: int = NUM_APPROACH_BINS
    hidden: int = 128
    global_dim: int = 256
    log_kappa_min: float = -2.0
    log_kappa_max: float = 8.0
    max_width_m: float = ROBOTIQ_2F85_STROKE_M


class VMFContactNet(nn.Module):
    """PointNet-style backbone with vMF-Contact's per-point output heads."""

    def __init__(self, config: NetConfig = NetConfig()) -> None:
        """Build the layers for ``config``."""
        super().__init__()
        self.config = config
        h, g = config.hidden, config.global_dim
        self.local = nn.Sequential(nn.Linear(6, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU())
        self.globl = nn.Sequential(nn.Linear(h, g), nn.ReLU())
        self.fuse = nn.Sequential(nn.Linear(h + g, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU())
        self.head = nn.Linear(h, 3 + 1 + config.num_bins + 1 + 1)

    def forward(self, points: torch.Tensor, normals: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-point predictions.

        Args:
            points: (B, N, 3) points, centred on the cloud's mean (m).
            normals: (B, N, 3) unit normals.

        Returns:
            ``mu`` (B, N, 3) unit, ``kappa`` (B, N), ``bin_logits`` (B, N, K), ``width`` (B, N) in m,
            ``graspness_logit`` (B, N).

        """
        c = self.config
        f = self.local(torch.cat([points, normals], dim=-1))
        gfeat = self.globl(f).max(dim=1, keepdim=True).values.expand(-1, f.shape[1], -1)
        out = self.head(self.fuse(torch.cat([f, gfeat], dim=-1)))
        K = c.num_bins
        return {
            "mu": F.normalize(out[..., 0:3], dim=-1),
            "kappa": torch.exp(out[..., 3].clamp(c.log_kappa_min, c.log_kappa_max)),
            "bin_logits": out[..., 4 : 4 + K],
            "width": c.max_width_m * torch.sigmoid(out[..., 4 + K]),
            "graspness_logit": out[..., 5 + K],
        }


def log_vmf_normalizer(kappa: torch.Tensor) -> torch.Tensor:
    """Log C_3(kappa) = log kappa - log(4 pi sinh kappa), stable for small and large kappa.

    Uses log sinh k = k + log(-expm1(-2k)) - log 2, which neither overflows for large k nor loses
    precision for small k.
    """
    log_sinh = kappa + torch.log(-torch.expm1(-2.0 * kappa)) - math.log(2.0)
    return torch.log(kappa) - LOG_4PI - log_sinh


def vmf_nll(mu: torch.Tensor, kappa: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Negative log-likelihood of unit vectors ``target`` under vMF(mu, kappa) on S^2 (per element)."""
    return -log_vmf_normalizer(kappa) - kappa * (mu * target).sum(dim=-1)


@dataclass(frozen=True)
class LossWeights:
    """Weights of the terms of :func:`vmf_contact_loss`."""

    baseline: float = 1.0
    approach: float = 1.0
    width: float = 10.0
    graspness: float = 1.0


def vmf_contact_loss(
    outputs: dict[str, torch.Tensor],
    targets: dict[str, torch.Tensor],
    *,
    weights: LossWeights = LossWeights(),
) -> dict[str, torch.Tensor]:
    """vMF-Contact's training loss.

    Args:
        outputs: the network's outputs (see :meth:`VMFContactNet.forward`).
        targets: ``baseline`` (B, N, 3) unit, ``bin`` (B, N) long, ``width`` (B, N) m,
            ``graspable`` (B, N) float in {0, 1}; baseline, bin and width only count where graspable.
        weights: weights of the terms in the total.

    Returns:
        The terms and their weighted ``total``.

    """
    pos = targets["graspable"] > 0.5
    n_pos = pos.sum().clamp(min=1)
    nll = (vmf_nll(outputs["mu"], outputs["kappa"], targets["baseline"]) * pos).sum() / n_pos
    ce = F.cross_entropy(outputs["bin_logits"][pos], targets["bin"][pos], reduction="sum") / n_pos
    wl = (F.smooth_l1_loss(outputs["width"], targets["width"], reduction="none") * pos).sum() / n_pos
    gl = F.binary_cross_entropy_with_logits(outputs["graspness_logit"], targets["graspable"])
    total = weights.baseline * nll + weights.approach * ce + weights.width * wl + weights.graspness * gl
    return {"baseline_nll": nll, "approach_ce": ce, "width": wl, "graspness": gl, "total": total}


def save_checkpoint(model: VMFContactNet, path: str | Path) -> None:
    """Write the model's configuration and state dict to ``path``."""
    torch.save({"config": asdict(model.config), "state_dict": model.state_dict()}, Path(path))


def load_checkpoint(path: str | Path, device: str = "cpu") -> VMFContactNet:
    """Read a checkpoint written by :func:`save_checkpoint` from a local file.

    Raises:
        UserInputError: the file is missing or is not such a checkpoint.

    """
    p = Path(path)
    if not p.is_file():
        raise UserInputError(f"grasp model checkpoint '{p}': file not found")
    try:
        data = torch.load(p, map_location=device, weights_only=True)
        model = VMFContactNet(NetConfig(**data["config"]))
        model.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, RuntimeError, EOFError, ValueError) as err:
        raise UserInputError(f"grasp model checkpoint '{p}': not a VMFContactNet checkpoint ({err})") from err
    return model.to(device).eval()


@dataclass(frozen=True)
class LearnedParams:
    """Inference settings of :class:`LearnedGraspGenerator`.

    Attributes:
        max_points: points fed to the network per frame (random subset).
        min_graspness: points below this graspness yield no grasp.
        max_grasps: most grasps returned per frame (highest graspness first).
        roi_margin_m: growth of a region of interest (m).
        seed: seed of the point subsampling.
        cloud: depth-image to cloud settings.

    """

    max_points: int = 4096
    min_graspness: float = 0.5
    max_grasps: int = 512
    roi_margin_m: float = 0.02
    seed: int = 0
    cloud: CloudParams = CloudParams()


class LearnedGraspGenerator:
    """A :class:`~visograsp_bt.grasping.generator.GraspGenerator` backed by a :class:`VMFContactNet`."""

    def __init__(
        self, checkpoint_path: str, device: str = "cpu", *, params: LearnedParams = LearnedParams()
    ) -> None:
        """Load the network from a local checkpoint (UserInputError if it is missing or malformed)."""
        self.device = device
        self.params = params
        self.model = load_checkpoint(checkpoint_path, device)

    @property
    def num_bins(self) -> int:
        """K approach bins."""
        return self.model.config.num_bins

    @torch.no_grad()
    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        """Grasps at the points the network finds graspable, see the generator protocol."""
        p = self.params
        cloud = surface_cloud(frame, params=p.cloud)
        if len(cloud) == 0:
            return GraspSet.empty(self.num_bins)
        rng = np.random.default_rng(p.seed)
        if len(cloud) > p.max_points:
            cloud = cloud.take(rng.choice(len(cloud), size=p.max_points, replace=False))
        mean = cloud.points.mean(axis=0)
        pts = torch.as_tensor(cloud.points - mean, dtype=torch.float32, device=self.device)[None]
        nrm = torch.as_tensor(cloud.normals, dtype=torch.float32, device=self.device)[None]
        out = {k: v[0].cpu().numpy().astype(np.float64) for k, v in self.model(pts, nrm).items()}
        graspness = 1.0 / (1.0 + np.exp(-out["graspness_logit"]))
        ok = (graspness >= p.min_graspness) & in_roi(cloud.points, roi, p.roi_margin_m)
        idx = np.flatnonzero(ok)
        idx = idx[np.argsort(-graspness[idx])[: p.max_grasps]]
        logits = out["bin_logits"][idx]
        bins = np.exp(logits - logits.max(axis=1, keepdims=True))
        return GraspSet(
            contacts=cloud.points[idx],
            baseline_mu=out["mu"][idx],
            kappa=out["kappa"][idx],
            approach_scores=bins / bins.sum(axis=1, keepdims=True),
            widths=out["width"][idx],
            quality=graspness[idx],
        )
