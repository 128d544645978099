"""Training loop of :class:`~visograsp_bt.grasping.learned_generator.VMFContactNet` on labelled views.

Views are split by shard (scene) into a fixed validation part (CRC32 of the shard's file name modulo
``val_every``), so no scene is in both. One step is one view (all its points, centred on their mean,
turned by a random angle about world z: the approach bins are defined from world "down", so such a
turn leaves the bin targets unchanged); gradients are accumulated over ``batch`` views. Adam with a
cosine learning-rate decay.

With ``gradients="balanced"`` (the default) graspness gets its own say in the shared backbone: its
gradient at the shared per-point features is rescaled to the norm of the other three terms' gradient
there (times its weight) before the two are summed; the heads get their own terms' gradients and the
whole gradient is clipped at norm 5. With ``"summed"`` (the first shipped checkpoint) the weighted
total is back-propagated as it is; the vMF NLL's gradients (kappa up to e^8) then set the shared
features and graspness stays flat (validation AUC 0.685, every point predicted graspable).
(Normalising all four terms to unit norm instead let the NLL learn nothing: validation NLL 2.5, about
log 4 pi, i.e. no direction.)

After every epoch the validation losses and the graspness figures
(accuracy at 0.5, ROC AUC, on the points with a graspness target: physics labels and background) are
recorded; the best epoch by validation loss is kept at the output path, the latest every
``save_every`` epochs beside it.
"""

from __future__ import annotations

import json
import math
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from visograsp_bt.grasping.learned_generator import (
    LossWeights,
    NetConfig,
    VMFContactNet,
    save_checkpoint,
    vmf_contact_loss,
)
from visograsp_bt.grasping.learning.shards import View
from visograsp_bt.grasping.learning.targets import TargetParams, Targets, view_targets


@dataclass(frozen=True)
class TrainSettings:
    """Settings of :func:`train`.

    Attributes:
        epochs: passes over the training views.
        batch: views per optimiser step (gradient accumulation).
        lr: initial learning rate (cosine decay to 5 % of it).
        weight_decay: Adam's L2 penalty.
        seed: seeds the initialisation, the order and the augmentation.
        val_every: a shard is in the validation split when CRC32(name) % val_every == 0.
        save_every: epochs between checkpoints of the latest weights.
        net: the architecture.
        targets: how labels spread to points.
        loss: weights of the loss terms.
        gradients: "balanced" (graspness rescaled to the other terms at the shared features) or "summed".

    """

    epochs: int = 30
    batch: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-5
    seed: int = 0
    val_every: int = 5
    save_every: int = 5
    net: NetConfig = field(default_factory=NetConfig)
    targets: TargetParams = field(default_factory=TargetParams)
    loss: LossWeights = field(default_factory=LossWeights)
    gradients: str = "balanced"


@dataclass
class Sample:
    """One view ready for the network."""

    shard: str
    points: torch.Tensor
    normals: torch.Tensor
    targets: dict[str, torch.Tensor]
    labelled: torch.Tensor
    """Points with a graspness target (physics-labelled, or background nothing came near)."""


def split(shards: list[str], val_every: int) -> tuple[set[str], set[str]]:
    """(train, validation) shard names; the validation part is never empty when there are 2+ shards."""
    names = sorted(set(shards))
    val = {n for n in names if zlib.crc32(n.encode()) % val_every == 0}
    if not val and len(names) > 1:
        val = {names[-1]}
    if val == set(names) and len(names) > 1:
        val = {names[-1]}
    return set(names) - val, val


def make_sample(shard: str, view: View, params: TargetParams) -> Sample:
    """Tensors of one view: centred points, normals, targets."""
    t: Targets = view_targets(view, params)
    pts = view["points"].astype(np.float32)
    return Sample(
        shard,
        torch.from_numpy(pts - pts.mean(axis=0)),
        torch.from_numpy(view["normals"].astype(np.float32)),
        {k: torch.from_numpy(v) for k, v in t.items()},
        torch.from_numpy(t["graspable_w"] > 0.0),
    )


def _turn(sample: Sample, angle: float) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
    c, s = math.cos(angle), math.sin(angle)
    R = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    targets = dict(sample.targets)
    targets["baseline"] = sample.targets["baseline"] @ R.T
    return sample.points @ R.T, sample.normals @ R.T, targets


def _batched(targets: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v[None] for k, v in targets.items()}


GRADIENT_MODES = ("balanced", "summed")


def balanced_backward(
    model: VMFContactNet,
    points: torch.Tensor,
    normals: torch.Tensor,
    targets: dict[str, torch.Tensor],
    weights: LossWeights,
    scale: float = 1.0,
) -> dict[str, torch.Tensor]:
    """Accumulate ``scale`` x the gradients of one view, graspness balanced at the shared features.

    The heads (disjoint rows of ``model.head``) receive the gradient of the weighted total, i.e. each
    its own term's; the backbone receives g_rest + w_q ||g_rest|| / ||g_q|| g_q, where g_q is the
    gradient of the graspness term and g_rest that of the other weighted terms with respect to the
    shared features z = ``model.encode(...)``, and w_q the graspness weight: the NLL's large
    gradients can no longer drown graspness there. A view without graspness targets adds g_rest only.

    Returns:
        The loss terms of the view (as :func:`vmf_contact_loss`).

    """
    z = model.encode(points, normals)
    z_head = z.detach().requires_grad_(True)
    losses = vmf_contact_loss(model.decode(z_head, normals), targets, weights=weights)
    rest = losses["total"] - weights.graspness * losses["graspness"]
    (g_rest,) = torch.autograd.grad(rest, z_head, retain_graph=True)
    grad_z = g_rest.clone()
    if losses["graspness"].requires_grad:
        (g_q,) = torch.autograd.grad(losses["graspness"], z_head, retain_graph=True)
        if float(g_q.norm()) > 0.0:
            grad_z += (weights.graspness * g_rest.norm() / g_q.norm()) * g_q
    (scale * losses["total"]).backward(inputs=list(model.head.parameters()))
    z.backward(scale * grad_z)
    return losses


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC as the Mann-Whitney U statistic (ties count half); NaN when a class is missing."""
    pos, neg = scores[labels >= 0.5], scores[labels < 0.5]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    order = np.sort(neg)
    below = np.searchsorted(order, pos, side="left")
    ties = np.searchsorted(order, pos, side="right") - below
    return float((below + 0.5 * ties).sum() / (len(pos) * len(neg)))


@torch.no_grad()
def evaluate(model: VMFContactNet, samples: list[Sample], loss: LossWeights) -> dict[str, float]:
    """Mean losses over ``samples`` and graspness accuracy/AUC on the points with a graspness target."""
    model.eval()
    sums: dict[str, float] = {}
    scores, labels = [], []
    for s in samples:
        out = model(s.points[None], s.normals[None])
        for k, v in vmf_contact_loss(out, _batched(s.targets), weights=loss).items():
            sums[k] = sums.get(k, 0.0) + float(v)
        m = s.labelled
        scores.append(torch.sigmoid(out["graspness_logit"][0][m]).numpy())
        labels.append(s.targets["graspable"][m].numpy())
    n = max(1, len(samples))
    res = {k: v / n for k, v in sums.items()}
    if scores:
        sc, lab = np.concatenate(scores), np.concatenate(labels)
        res["graspness_acc"] = float(((sc >= 0.5) == (lab >= 0.5)).mean()) if len(sc) else float("nan")
        res["graspness_auc"] = roc_auc(sc, lab)
    return res


def train(
    data: list[tuple[str, View]],
    out_path: Path,
    settings: TrainSettings = TrainSettings(),
    *,
    progress: Callable[[int, int, dict[str, float]], None] | None = None,
    meta: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train a fresh network on ``data``; write the best checkpoint to ``out_path``.

    Args:
        data: (shard name, view) pairs (see :func:`~visograsp_bt.grasping.learning.shards.load_dataset`).
        out_path: checkpoint of the best epoch by validation loss; ``<stem>.last.pt`` (latest, every
            ``save_every`` epochs) and ``<stem>.history.json`` go beside it.
        settings: the run.
        progress: called after every optimiser step with (step, total steps, running losses).
        meta: facts stored in the checkpoint (data folder, command).

    Returns:
        The history: per-epoch train and validation figures, the split, the best epoch, timings.

    """
    if settings.gradients not in GRADIENT_MODES:
        raise ValueError(f"gradients '{settings.gradients}': expected one of {GRADIENT_MODES}")
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    train_names, val_names = split([s for s, _ in data], settings.val_every)
    samples = [make_sample(s, v, settings.targets) for s, v in data]
    train_s = [s for s in samples if s.shard in train_names]
    val_s = [s for s in samples if s.shard in val_names]
    if not train_s:
        train_s = samples
    model = VMFContactNet(settings.net)
    balanced = settings.gradients == "balanced"
    opt = torch.optim.Adam(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    steps_per_epoch = math.ceil(len(train_s) / settings.batch)
    total = steps_per_epoch * settings.epochs
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(i, total) / max(1, total)))
    )
    history: dict[str, Any] = {
        "settings": asdict(settings),
        "train_shards": sorted(train_names),
        "val_shards": sorted(val_names),
        "train_views": len(train_s),
        "val_views": len(val_s),
        "epochs": [],
    }
    last_path = out_path.with_name(out_path.stem + ".last.pt")
    best = math.inf
    t0, c0 = time.time(), time.process_time()
    step = 0
    for epoch in range(1, settings.epochs + 1):
        model.train()
        running: dict[str, float] = {}
        order = rng.permutation(len(train_s))
        for b0 in range(0, len(order), settings.batch):
            opt.zero_grad()
            chunk = order[b0 : b0 + settings.batch]
            for i in chunk:
                pts, nrm, tg = _turn(train_s[int(i)], float(rng.uniform(0.0, 2.0 * math.pi)))
                if balanced:
                    losses = balanced_backward(
                        model, pts[None], nrm[None], _batched(tg), settings.loss, 1.0 / len(chunk)
                    )
                else:
                    losses = vmf_contact_loss(
                        model(pts[None], nrm[None]), _batched(tg), weights=settings.loss
                    )
                    (losses["total"] / len(chunk)).backward()
                for k, v in losses.items():
                    running[k] = running.get(k, 0.0) + float(v.detach())
            torch.nn.utils.clip_grad_norm_(list(model.parameters()), 5.0)
            opt.step()
            sched.step()
            step += 1
            if progress is not None:
                seen = min(b0 + settings.batch, len(order))
                progress(step, total, {k: v / seen for k, v in running.items()})
        train_fig = {k: v / max(1, len(order)) for k, v in running.items()}
        val_fig = evaluate(model, val_s, settings.loss) if val_s else {}
        history["epochs"].append(
            {"epoch": epoch, "train": train_fig, "val": val_fig, "lr": sched.get_last_lr()[0]}
        )
        score = val_fig.get("total", train_fig["total"])
        info = {**(meta or {}), "epoch": epoch, "val": val_fig, "train": train_fig}
        if score < best:
            best = score
            history["best_epoch"] = epoch
            save_checkpoint(model, out_path, info)
        if epoch % settings.save_every == 0 or epoch == settings.epochs:
            save_checkpoint(model, last_path, info)
    history["wall_s"] = time.time() - t0
    history["cpu_s"] = time.process_time() - c0
    out_path.with_name(out_path.stem + ".history.json").write_text(json.dumps(history, indent=1))
    return history


def plot_history(history: dict[str, Any], path: Path) -> None:
    """Loss curves (train and validation per term) and validation graspness AUC, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [e["epoch"] for e in history["epochs"]]
    terms = ["total", "baseline_nll", "approach_ce", "width", "graspness"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for ax, term in zip(axes.flat, terms, strict=False):
        ax.plot(epochs, [e["train"][term] for e in history["epochs"]], label="train")
        if history["epochs"] and history["epochs"][0]["val"]:
            ax.plot(epochs, [e["val"][term] for e in history["epochs"]], label="validation")
        ax.set_title(term)
        ax.set_xlabel("epoch")
        ax.legend()
    ax = axes.flat[-1]
    if history["epochs"] and history["epochs"][0]["val"]:
        ax.plot(epochs, [e["val"].get("graspness_auc", float("nan")) for e in history["epochs"]], label="AUC")
        ax.plot(
            epochs, [e["val"].get("graspness_acc", float("nan")) for e in history["epochs"]], label="accuracy"
        )
        ax.legend()
    ax.set_title("validation graspness (points with a target)")
    ax.set_xlabel("epoch")
    fig.suptitle(f"VMFContactNet: {history['train_views']} train / {history['val_views']} validation views")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def print_progress(step: int, total: int, running: dict[str, float]) -> None:
    """A one-line progress bar on stderr: steps done and the running training loss."""
    done = int(30 * step / max(1, total))
    sys.stderr.write(
        f"\r[{'#' * done}{'.' * (30 - done)}] {step}/{total} loss {running.get('total', 0.0):.3f}"
    )
    if step == total:
        sys.stderr.write("\n")
