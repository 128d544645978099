"""``visograsp grasps train``: train the learned grasp generator on ``grasps data`` shards."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import torch

from visograsp_bt.cli.checks import seed_arg
from visograsp_bt.errors import UserInputError


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``grasps train``."""
    p = sub.add_parser("train", help="train VMFContactNet on physics-labelled shards (CPU)")
    p.add_argument("--data", required=True, help="folder written by `visograsp grasps data`")
    p.add_argument("--out", required=True, help="checkpoint to write (best validation epoch)")
    p.add_argument("--epochs", type=int, default=30, help="epochs (default 30)")
    p.add_argument("--batch", type=int, default=4, help="views per optimiser step (default 4)")
    p.add_argument("--lr", type=float, default=1e-3, help="initial learning rate (default 1e-3)")
    p.add_argument("--hidden", type=int, default=128, help="per-point feature width (default 128)")
    p.add_argument(
        "--gradients",
        choices=["balanced", "summed"],
        default="balanced",
        help="balanced: each loss term's gradient at the shared features normalised (default); "
        "summed: the weighted total, clipped as a whole (the first checkpoint)",
    )
    p.add_argument(
        "--graspness-weight", type=float, default=1.0, help="weight of the graspness term (default 1)"
    )
    p.add_argument(
        "--baseline-weight", type=float, default=1.0, help="weight of the baseline vMF NLL (default 1)"
    )
    p.add_argument(
        "--baseline",
        choices=["normal", "free"],
        default="normal",
        help="normal: the baseline head corrects the inward normal (default); free: it predicts the "
        "direction itself (the checkpoints before this option)",
    )
    p.add_argument("--log-kappa-min", type=float, default=-2.0, help="lower clamp of log kappa (default -2)")
    p.add_argument("--seed", type=seed_arg, default=0, help="seed (default 0)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--max-views", type=int, default=0, help="use only the first N views (0: all)")
    p.add_argument("--force", action="store_true", help="overwrite an existing checkpoint")
    p.set_defaults(func=run_train)


def run_train(args: argparse.Namespace) -> int:
    """``visograsp grasps train``."""
    from visograsp_bt.grasping.learned_generator import LossWeights, NetConfig
    from visograsp_bt.grasping.learning.shards import load_dataset
    from visograsp_bt.grasping.learning.train import TrainSettings, plot_history, print_progress, train

    out = Path(args.out)
    try:
        if args.epochs < 1 or args.batch < 1 or args.threads < 1 or args.hidden < 8 or args.lr <= 0:
            raise UserInputError("--epochs, --batch, --threads must be >= 1, --hidden >= 8, --lr > 0")
        if not (args.graspness_weight > 0 and args.baseline_weight > 0):
            raise UserInputError("--graspness-weight and --baseline-weight must be > 0")
        if out.exists() and not args.force:
            raise UserInputError(f"--out {out}: exists (pass --force to overwrite)")
        data = load_dataset(Path(args.data))
        if args.max_views > 0:
            data = data[: args.max_views]
        if not data:
            raise UserInputError(f"--data {args.data}: no views")
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    out.parent.mkdir(parents=True, exist_ok=True)
    settings = replace(
        TrainSettings(),
        epochs=args.epochs,
        batch=args.batch,
        lr=args.lr,
        seed=args.seed,
        gradients=args.gradients,
        loss=replace(LossWeights(), graspness=args.graspness_weight, baseline=args.baseline_weight),
        net=replace(
            NetConfig(),
            hidden=args.hidden,
            global_dim=2 * args.hidden,
            log_kappa_min=args.log_kappa_min,
            baseline_from_normal=args.baseline == "normal",
        ),
    )
    meta = {"data": str(args.data), "views": len(data), "command": " ".join(sys.argv[1:])}
    history = train(data, out, settings, progress=print_progress, meta=meta)
    plot = out.with_name(out.stem + ".loss.png")
    plot_history(history, plot)
    last = history["epochs"][-1]
    best = history["epochs"][history["best_epoch"] - 1]
    print(
        json.dumps(
            {
                "checkpoint": str(out),
                "loss_plot": str(plot),
                "train_views": history["train_views"],
                "val_views": history["val_views"],
                "best_epoch": history["best_epoch"],
                "best_val": best["val"],
                "last_train": last["train"],
                "wall_s": round(history["wall_s"], 1),
                "cpu_s": round(history["cpu_s"], 1),
            }
        )
    )
    return 0
