"""A vMF-Contact-style learned grasp generator: per-point baseline vMF, approach bins, width, graspness.

The network (a small PointNet++-style backbone in plain torch; paper §IV-D uses PointNeXt-B) predicts
for every point a contact grasp: mu from a normalised 3-vector, kappa = exp(.) clamped, K approach-bin
logits (each bin's chance that an approach along it works), width and graspness. It is trained on
physics-labelled simulation data (:mod:`visograsp_bt.grasping.learning`); a checkpoint is a local
file (``models/vmf_contact.pt`` is shipped, see ``models/MODEL_CARD.md``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from visograsp_bt import REPO_ROOT
from visograsp_bt.core.types import GraspSet, OrientedBox, RGBDFrame
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.approach_bins import ApproachCheck, free_approach_bins
from visograsp_bt.grasping.generator import NUM_APPROACH_BINS
from visograsp_bt.grasping.gripper import ROBOTIQ_2F85_STROKE_M, GripperModel
from visograsp_bt.grasping.pointcloud import CloudParams, in_roi, surface_cloud, voxel_subsample

LOG_4PI = math.log(4.0 * math.pi)

CHECKPOINT_FORMAT = "visograsp-vmf-contact/2"
"""Format tag of :func:`save_checkpoint` (version 2: kNN local features, per-bin logits)."""

DEFAULT_CHECKPOINT = REPO_ROOT / "models" / "vmf_contact.pt"
"""The shipped checkpoint, loaded by ``--generator learned`` without ``--grasp-checkpoint``."""


@dataclass(frozen=True)
class NetConfig:
    """Architecture of :class:`VMFContactNet` (stored in every checkpoint).

    Attributes:
        num_bins: K approach bins.
        hidden: width of the per-point features.
        global_dim: width of the max-pooled scene feature.
        local_k: neighbours of each point in the two set-abstraction stages.
        dilation: the second stage takes every ``dilation``-th of the ``local_k * dilation`` nearest
            points (a wider neighbourhood at the same cost).
        log_kappa_min: lower clamp of log kappa.
        log_kappa_max: upper clamp of log kappa.
        max_width_m: widths are predicted in (0, max_width_m).
        scale_m: point coordinates are divided by this before the network (m).
        baseline_from_normal: the baseline head predicts a correction r of the inward normal,
            mu = (-n + r) / ||-n + r||: an antipodal contact's baseline lies in the friction cone about
            -n, so the direction turns with the surface by construction instead of having to be learned
            from sparse labels under random turns. False (checkpoints trained before this option):
            mu = r / ||r||.

    """

    num_bins: int = NUM_APPROACH_BINS
    hidden: int = 128
    global_dim: int = 256
    local_k: int = 16
    dilation: int = 4
    log_kappa_min: float = -2.0
    log_kappa_max: float = 8.0
    max_width_m: float = ROBOTIQ_2F85_STROKE_M
    scale_m: float = 0.05
    baseline_from_normal: bool = False


def knn_indices(points: torch.Tensor, k: int, dilation: int = 1) -> torch.Tensor:
    """(B, N, k) indices of each point's nearest neighbours (itself first), every ``dilation``-th."""
    d = torch.cdist(points, points)
    n = min(points.shape[1], k * dilation)
    return d.topk(n, dim=-1, largest=False).indices[..., ::dilation][..., :k]


def gather(features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, N, k, C) features of the neighbours ``index`` (B, N, k) from ``features`` (B, N, C)."""
    B, N, k = index.shape
    flat = index.reshape(B, N * k, 1).expand(-1, -1, features.shape[-1])
    return features.gather(1, flat).reshape(B, N, k, features.shape[-1])


class SetAbstraction(nn.Module):
    """A PointNet++ grouping stage at full resolution: MLP on (relative position, own and neighbour
    features) over the kNN group, max-pooled (Qi et al. 2017, with kNN in place of ball query).
    """

    def __init__(self, in_dim: int, out_dim: int) -> None:
        """Layers from ``in_dim`` features per point to ``out_dim``."""
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(3 + 2 * in_dim, out_dim), nn.ReLU(), nn.Linear(out_dim, out_dim), nn.ReLU()
        )

    def forward(self, points: torch.Tensor, features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """(B, N, out_dim) features of each point's neighbourhood."""
        rel = gather(points, index) - points[:, :, None, :]
        own = features[:, :, None, :].expand(-1, -1, index.shape[-1], -1)
        return self.mlp(torch.cat([rel, own, gather(features, index)], dim=-1)).max(dim=2).values


class VMFContactNet(nn.Module):
    """PointNet++-style backbone (two kNN stages + global feature) with vMF-Contact's output heads."""

    def __init__(self, config: NetConfig = NetConfig()) -> None:
        """Build the layers for ``config``."""
        super().__init__()
        self.config = config
        h, g = config.hidden, config.global_dim
        self.embed = nn.Sequential(nn.Linear(6, h // 2), nn.ReLU())
        self.sa1 = SetAbstraction(h // 2, h)
        self.sa2 = SetAbstraction(h, h)
        self.globl = nn.Sequential(nn.Linear(2 * h, g), nn.ReLU())
        self.fuse = nn.Sequential(nn.Linear(2 * h + g, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU())
        self.head = nn.Linear(h, 3 + 1 + config.num_bins + 1 + 1)

    def encode(self, points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        """(B, N, hidden) per-point features shared by every head (the backbone's output).

        Args:
            points: (B, N, 3) points, centred on the cloud's mean (m).
            normals: (B, N, 3) unit normals.

        """
        c = self.config
        x = points / c.scale_m
        f0 = self.embed(torch.cat([x, normals], dim=-1))
        f1 = self.sa1(x, f0, knn_indices(x, c.local_k))
        f2 = self.sa2(x, f1, knn_indices(x, c.local_k, c.dilation))
        local = torch.cat([f1, f2], dim=-1)
        gfeat = self.globl(local).max(dim=1, keepdim=True).values.expand(-1, local.shape[1], -1)
        return self.fuse(torch.cat([local, gfeat], dim=-1))

    def decode(self, features: torch.Tensor, normals: torch.Tensor) -> dict[str, torch.Tensor]:
        """The heads on the shared features of :meth:`encode` (each head is its own rows of ``head``);
        ``normals`` (B, N, 3) as given to :meth:`encode` (see ``NetConfig.baseline_from_normal``).

        Returns:
            ``mu`` (B, N, 3) unit, ``kappa`` (B, N), ``bin_logits`` (B, N, K), ``width`` (B, N) in m,
            ``graspness_logit`` (B, N).

        """
        c = self.config
        out = self.head(features)
        K = c.num_bins
        r = out[..., 0:3]
        return {
            "mu": F.normalize(r - normals if c.baseline_from_normal else r, dim=-1),
            "kappa": torch.exp(out[..., 3].clamp(c.log_kappa_min, c.log_kappa_max)),
            "bin_logits": out[..., 4 : 4 + K],
            "width": c.max_width_m * torch.sigmoid(out[..., 4 + K]),
            "graspness_logit": out[..., 5 + K],
        }

    def forward(self, points: torch.Tensor, normals: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-point predictions: :meth:`decode` of :meth:`encode` (same arguments and outputs)."""
        return self.decode(self.encode(points, normals), normals)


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
    width: float = 1.0
    graspness: float = 1.0


def _weighted_mean(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    return (values * weights).sum() / weights.sum().clamp(min=1e-6)


def vmf_contact_loss(
    outputs: dict[str, torch.Tensor],
    targets: dict[str, torch.Tensor],
    *,
    weights: LossWeights = LossWeights(),
) -> dict[str, torch.Tensor]:
    """vMF-Contact's training loss: vMF NLL of the baseline, per-bin approach classification, width
    regression and graspness, each a weighted mean over the points that carry that target.

    Args:
        outputs: the network's outputs (see :meth:`VMFContactNet.forward`).
        targets: ``baseline`` (B, N, 3) unit and ``width`` (B, N) m with their weight ``grasp_w``
            (B, N); ``bins`` (B, N, K) in [0, 1] (does an approach along bin k work) with weight
            ``bins_w`` (B, N, K); ``graspable`` (B, N) in {0, 1} with weight ``graspable_w`` (B, N).
            A weight of 0 marks a point (or bin) without that target.
        weights: weights of the terms in the total.

    Returns:
        The terms and their weighted ``total``.

    """
    gw = targets["grasp_w"]
    nll = _weighted_mean(vmf_nll(outputs["mu"], outputs["kappa"], targets["baseline"]), gw)
    ce = _weighted_mean(
        F.binary_cross_entropy_with_logits(outputs["bin_logits"], targets["bins"], reduction="none"),
        targets["bins_w"],
    )
    wl = _weighted_mean(
        F.smooth_l1_loss(outputs["width"] / 0.01, targets["width"] / 0.01, reduction="none"), gw
    )
    gl = _weighted_mean(
        F.binary_cross_entropy_with_logits(
            outputs["graspness_logit"], targets["graspable"], reduction="none"
        ),
        targets["graspable_w"],
    )
    total = weights.baseline * nll + weights.approach * ce + weights.width * wl + weights.graspness * gl
    return {"baseline_nll": nll, "approach_ce": ce, "width": wl, "graspness": gl, "total": total}


def save_checkpoint(model: VMFContactNet, path: str | Path, meta: dict[str, Any] | None = None) -> None:
    """Write the format tag, the model's configuration, its state dict and ``meta`` (training facts)."""
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "config": asdict(model.config),
            "state_dict": model.state_dict(),
            "meta": meta or {},
        },
        Path(path),
    )


def load_checkpoint(path: str | Path, device: str = "cpu") -> VMFContactNet:
    """Read a checkpoint written by :func:`save_checkpoint` from a local file.

    Raises:
        UserInputError: the file is missing, is not such a checkpoint, has another format version or
            weights that do not fit the stored architecture.

    """
    p = Path(path)
    if not p.is_file():
        raise UserInputError(f"grasp model checkpoint '{p}': file not found")
    try:
        data = torch.load(p, map_location=device, weights_only=True)
    except Exception as err:  # torch raises pickle, zip and runtime errors for foreign files
        raise UserInputError(
            f"grasp model checkpoint '{p}': not a torch checkpoint ({type(err).__name__})"
        ) from err
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        got = data.get("format", "none") if isinstance(data, dict) else type(data).__name__
        raise UserInputError(
            f"grasp model checkpoint '{p}': format '{got}', expected '{CHECKPOINT_FORMAT}' "
            "(retrain with `visograsp grasps train`)"
        )
    try:
        model = VMFContactNet(NetConfig(**data["config"]))
        model.load_state_dict(data["state_dict"])
    except (KeyError, TypeError, RuntimeError, ValueError) as err:
        first = str(err).strip().splitlines()[0]
        raise UserInputError(
            f"grasp model checkpoint '{p}': weights do not fit the architecture ({first})"
        ) from err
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
        check_collisions: multiply each bin's predicted probability by the box-model test against the
            frame's whole cloud and the table (:func:`free_approach_bins`): the network learned its bins
            from objects alone and in pairs, and in clutter it sends fingers into neighbours.
        collision_cell_m: voxel size of the cloud that test uses (m).
        collision_margin_m: growth of the gripper boxes in that test (m).
        table_clearance_m: fingers and palm stay this high above the table (m).
        min_free_bins: free bins needed for the full quality; fewer scale the graspness down
            linearly (0 free bins: quality 0, as nothing can reach the grasp).
        cloud: depth-image to cloud settings.
        gripper: the gripper model of the collision test.

    """

    max_points: int = 2048
    min_graspness: float = 0.5
    max_grasps: int = 512
    roi_margin_m: float = 0.02
    seed: int = 0
    check_collisions: bool = True
    collision_cell_m: float = 0.007
    collision_margin_m: float = 0.005
    table_clearance_m: float = 0.003
    min_free_bins: int = 1
    cloud: CloudParams = field(default_factory=CloudParams)
    gripper: GripperModel = field(default_factory=GripperModel)


class LearnedGraspGenerator:
    """A :class:`~visograsp_bt.grasping.generator.GraspGenerator` backed by a :class:`VMFContactNet`."""

    def __init__(
        self, checkpoint_path: str, device: str = "cpu", *, params: LearnedParams = LearnedParams()
    ) -> None:
        """Load the network from a local checkpoint (UserInputError if it is missing or malformed)."""
        self.device = device
        self.params = params
        self.model = load_checkpoint(checkpoint_path, device)
        self.approach_check = ApproachCheck(
            num_bins=self.model.config.num_bins,
            margin_m=params.collision_margin_m,
            table_min_z_m=params.cloud.table_z_m + params.table_clearance_m,
            gripper=params.gripper,
        )

    @property
    def num_bins(self) -> int:
        """K approach bins."""
        return self.model.config.num_bins

    @torch.no_grad()
    def generate(self, frame: RGBDFrame, *, roi: OrientedBox | None = None) -> GraspSet:
        """Grasps at the points the network finds graspable, see the generator protocol."""
        p = self.params
        full = surface_cloud(frame, params=p.cloud)
        if len(full) == 0:
            return GraspSet.empty(self.num_bins)
        rng = np.random.default_rng(p.seed)
        cloud = full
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
        contacts, mu, widths = cloud.points[idx], out["mu"][idx], out["width"][idx]
        scores = 1.0 / (1.0 + np.exp(-out["bin_logits"][idx]))
        quality = graspness[idx]
        if p.check_collisions and len(idx):
            obstacles = full.points[voxel_subsample(full.points, p.collision_cell_m)]
            free = free_approach_bins(contacts, mu, widths, obstacles, self.approach_check)
            scores = scores * free
            quality = quality * np.minimum(1.0, free.sum(axis=1) / max(p.min_free_bins, 1))
        return GraspSet(
            contacts=contacts,
            baseline_mu=mu,
            kappa=out["kappa"][idx],
            approach_scores=scores,
            widths=widths,
            quality=quality,
        )
