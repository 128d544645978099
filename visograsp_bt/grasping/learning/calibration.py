"""A calibrated map (q, kappa) -> probability that an executed grasp succeeds, and its reliability plot.

Fitted with scikit-learn's logistic regression on the features (q, log(1 + kappa)) of executed grasps
(``visograsp grasps eval --json`` records: the fused q* and kappa* of the grasp that was executed and
whether the referee saw a clean pick). Stored as plain JSON coefficients, so the run time needs numpy
only: p = sigmoid(b + w_q q + w_k log(1 + kappa)).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.errors import UserInputError

CALIBRATION_FORMAT = "visograsp-grasp-calibration/1"


@dataclass(frozen=True)
class SuccessCalibration:
    """p(success | q, kappa) = sigmoid(intercept + coef_q q + coef_log_kappa log(1 + kappa)).

    Attributes:
        intercept: b.
        coef_q: w_q.
        coef_log_kappa: w_k.
        n: grasps it was fitted on.
        successes: successes among them.
        source: where the records came from.

    """

    intercept: float
    coef_q: float
    coef_log_kappa: float
    n: int
    successes: int
    source: str = ""

    def probability(
        self, q: NDArray[np.float64] | float, kappa: NDArray[np.float64] | float
    ) -> NDArray[np.float64]:
        """Calibrated success probability of grasps with quality ``q`` and concentration ``kappa``."""
        z = (
            self.intercept
            + self.coef_q * np.asarray(q, float)
            + self.coef_log_kappa * np.log1p(np.asarray(kappa, float))
        )
        return np.asarray(1.0 / (1.0 + np.exp(-z)))

    def save(self, path: Path) -> None:
        """Write the JSON file."""
        path.write_text(json.dumps({"format": CALIBRATION_FORMAT, **asdict(self)}, indent=1))

    @staticmethod
    def load(path: Path) -> SuccessCalibration:
        """Read a file written by :meth:`save`.

        Raises:
            UserInputError: missing file, other format, or missing fields.

        """
        try:
            data = json.loads(Path(path).read_text())
            if data.pop("format", None) != CALIBRATION_FORMAT:
                raise ValueError(f"format is not {CALIBRATION_FORMAT}")
            return SuccessCalibration(**data)
        except (OSError, ValueError, TypeError) as err:
            raise UserInputError(f"grasp calibration '{path}': {err}") from err


def executed_records(
    records: list[dict[str, Any]],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """(q, kappa, success) of the records whose trial executed a grasp (``success`` not None)."""
    rows = [r for r in records if r.get("success") is not None]
    q = np.array([float(r["q"]) for r in rows])
    k = np.array([float(r["kappa"]) for r in rows])
    return q, k, np.array([bool(r["success"]) for r in rows])


def fit_calibration(
    q: NDArray[np.float64], kappa: NDArray[np.float64], success: NDArray[np.bool_], *, source: str = ""
) -> SuccessCalibration:
    """Logistic regression (L2, C = 1) of success on (q, log(1 + kappa)).

    Raises:
        UserInputError: fewer than 2 records of each outcome (nothing to separate).

    """
    from sklearn.linear_model import LogisticRegression

    n_pos = int(success.sum())
    if n_pos < 2 or len(success) - n_pos < 2:
        raise UserInputError(
            f"calibration needs at least 2 successes and 2 failures among executed grasps "
            f"(got {n_pos} of {len(success)})"
        )
    X = np.column_stack([q, np.log1p(kappa)])
    model = LogisticRegression(C=1.0).fit(X, success.astype(int))
    return SuccessCalibration(
        intercept=float(model.intercept_[0]),
        coef_q=float(model.coef_[0, 0]),
        coef_log_kappa=float(model.coef_[0, 1]),
        n=len(success),
        successes=n_pos,
        source=source,
    )


def kappa_bins(kappa: NDArray[np.float64], n_bins: int) -> NDArray[np.float64]:
    """Bin edges at quantiles of ``kappa`` (duplicates removed), first and last open."""
    edges = np.unique(np.quantile(kappa, np.linspace(0.0, 1.0, n_bins + 1)))
    edges[0], edges[-1] = -math.inf, math.inf
    return np.asarray(edges)


def reliability(
    q: NDArray[np.float64],
    kappa: NDArray[np.float64],
    success: NDArray[np.bool_],
    calibration: SuccessCalibration | None,
    n_bins: int = 5,
) -> list[dict[str, float]]:
    """Per predicted-kappa bin: range, count, success rate (Wilson 95 % interval), mean calibrated p."""
    edges = kappa_bins(kappa, n_bins) if len(kappa) else np.array([-math.inf, math.inf])
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (kappa >= lo) & (kappa < hi)
        n = int(sel.sum())
        if n == 0:
            continue
        rate = float(success[sel].mean())
        z = 1.96
        centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        out.append(
            {
                "kappa_lo": float(kappa[sel].min()),
                "kappa_hi": float(kappa[sel].max()),
                "n": n,
                "success_rate": rate,
                "ci_lo": max(0.0, centre - half),
                "ci_hi": min(1.0, centre + half),
                "predicted": float(calibration.probability(q[sel], kappa[sel]).mean())
                if calibration
                else math.nan,
            }
        )
    return out


def plot_reliability(rows: list[dict[str, float]], title: str, path: Path) -> None:
    """Success rate (with Wilson intervals) and mean calibrated probability per kappa bin, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    x = np.arange(len(rows))
    rate = np.array([r["success_rate"] for r in rows])
    err = np.array(  # clipped at 0: at a rate of 1 (or 0) rounding can put the bound a hair inside
        [[r["success_rate"] - r["ci_lo"] for r in rows], [r["ci_hi"] - r["success_rate"] for r in rows]]
    ).clip(min=0.0)
    ax.bar(x, rate, yerr=err, capsize=4, color="#7aa6d6", label="observed success (95 % CI)")
    ax.plot(
        x, [r["predicted"] for r in rows], "o-", color="#c0392b", label="calibrated p(success | q, kappa)"
    )
    ax.set_xticks(x, [f"{r['kappa_lo']:.1f}-{r['kappa_hi']:.1f}\nn={int(r['n'])}" for r in rows])
    ax.set_xlabel("predicted kappa* of the executed grasp (bin range)")
    ax.set_ylabel("success rate")
    ax.set_ylim(0.0, 1.05)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
