"""Grasp execution criteria of RT-UMGF (paper §IV-D, termination criteria i-iii).

Criteria i and ii are hand-set thresholds on q* and kappa*; a calibrated map
(:class:`~visograsp_bt.grasping.learning.calibration.SuccessCalibration`, fitted by ``visograsp grasps
calibrate`` on executed grasps) may replace both by one threshold on the predicted success probability.
"""

from __future__ import annotations

from dataclasses import dataclass

from visograsp_bt.grasping.learning.calibration import SuccessCalibration


@dataclass(frozen=True)
class ExecutionCriteria:
    """Thresholds of the execution criteria (the public code has no values; ours were measured).

    Attributes:
        q_max: the best grasp's quality q* must exceed this (criterion i). In ``visograsp grasps eval``
            (8 classes x alone/pair x 8 seeds) executed grasps succeeded at 93-100 % in every q* bucket
            from 0.5 up (n = 25-53 per bucket), so 0.5 rejects only grasps with little antipodality,
            depth or clearance left.
        kappa_max: its baseline precision kappa* must exceed this (criterion ii). In the same
            evaluation 30 lies at the 90th percentile of kappa* after one view (32) and near the 75th
            after three fused views (29); grasps above it succeeded 94 % after one view (n = 16) and
            100 % after two or three (n = 19, 30). Below it the tree keeps moving to better views.
        kappa_criterion: whether criterion ii applies at all; without it a grasp is executed only at a
            stagnation point (criterion iii; the *w/o GF* ablation, whose single-frame kappa means nothing).
        success_calibration: when given (and ``kappa_criterion`` holds), criteria i and ii become
            p(success | q*, kappa*) >= ``p_success_min``; criterion iii is unchanged.
        p_success_min: the smallest calibrated success probability worth executing before a final view.

    """

    q_max: float = 0.5
    kappa_max: float = 30.0
    kappa_criterion: bool = True
    success_calibration: SuccessCalibration | None = None
    p_success_min: float = 0.8


def should_execute(
    q_star: float,
    kappa_star: float,
    at_stagnation: bool,
    *,
    criteria: ExecutionCriteria = ExecutionCriteria(),
) -> bool:
    """Whether to execute the current best grasp now.

    Criteria i and ii: q* > q_max and kappa* > kappa_max, or with a calibration p(success | q*, kappa*)
    >= p_success_min. Criterion iii: at a stagnation point of the V-NBV field (||x_dot|| ~ 0) the grasp
    is executed if criterion i alone holds.

    Args:
        q_star: quality of the best fused grasp on the target.
        kappa_star: fused vMF precision of that grasp's baseline.
        at_stagnation: the view-planning field has stagnated (next-best view reached).
        criteria: the thresholds.

    Returns:
        True when the grasp should be executed.

    """
    good_quality = q_star > criteria.q_max
    if not criteria.kappa_criterion:
        return at_stagnation and good_quality
    if criteria.success_calibration is not None:
        p = float(criteria.success_calibration.probability(q_star, kappa_star))
        return p >= criteria.p_success_min or (at_stagnation and good_quality)
    precise = kappa_star > criteria.kappa_max
    return (good_quality and precise) or (at_stagnation and good_quality)
