"""``visograsp grasps calibrate``: fit (q, kappa) -> p(success) on ``grasps eval --json`` records."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from visograsp_bt.errors import UserInputError


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``grasps calibrate``."""
    p = sub.add_parser("calibrate", help="fit p(success | q, kappa) and plot success per kappa bin")
    p.add_argument("--fit", nargs="+", required=True, help="`grasps eval --json` outputs to fit on")
    p.add_argument(
        "--check", nargs="+", help="held-out `grasps eval --json` outputs for the plot (default: --fit)"
    )
    p.add_argument("--out", required=True, help="calibration JSON to write")
    p.add_argument("--plot", help="reliability plot PNG (default: beside --out)")
    p.add_argument("--bins", type=int, default=5, help="kappa bins (quantiles, default 5)")
    p.set_defaults(func=run_calibrate)


def _records(paths: list[str]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for p in paths:
        try:
            data = json.loads(Path(p).read_text())
            trials = data["trials"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise UserInputError(f"{p}: not a `grasps eval --json` output ({err})") from err
        out.extend(trials)
    return out


def run_calibrate(args: argparse.Namespace) -> int:
    """``visograsp grasps calibrate``."""
    from visograsp_bt.grasping.learning.calibration import (
        executed_records,
        fit_calibration,
        plot_reliability,
        reliability,
    )

    try:
        if args.bins < 1:
            raise UserInputError("--bins must be at least 1")
        q, k, s = executed_records(_records(args.fit))
        cal = fit_calibration(q, k, s, source=" ".join(args.fit))
        check = args.check or args.fit
        qc, kc, sc = executed_records(_records(check)) if args.check else (q, k, s)
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    cal.save(out)
    rows = reliability(qc, kc, sc, cal, args.bins)
    plot = Path(args.plot) if args.plot else out.with_suffix(".png")
    held = "held-out" if args.check else "in-sample"
    plot_reliability(
        rows, f"{held}: {len(sc)} executed grasps ({' '.join(Path(c).name for c in check)})", plot
    )
    auc = float("nan")
    if 0 < sc.sum() < len(sc):
        from visograsp_bt.grasping.learning.train import roc_auc

        auc = roc_auc(cal.probability(qc, kc), sc.astype(float))
    print(
        json.dumps(
            {
                "calibration": str(out),
                "plot": str(plot),
                "fit": {"n": cal.n, "successes": cal.successes},
                "coefficients": {
                    "intercept": cal.intercept,
                    "q": cal.coef_q,
                    "log1p_kappa": cal.coef_log_kappa,
                },
                "check": {
                    "n": int(len(sc)),
                    "success_rate": float(np.mean(sc)) if len(sc) else 0.0,
                    "auc": auc,
                },
                "bins": rows,
            }
        )
    )
    return 0
