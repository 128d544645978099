"""Per-point training targets of :class:`~visograsp_bt.grasping.learned_generator.VMFContactNet`.

From one labelled view (see :mod:`visograsp_bt.grasping.learning.shards`):

* graspness: 1 at points within ``radius_m`` of a candidate that succeeded in physics; 0 where a
  failed *geometric* candidate lies that close and no success (weight 1: the generator's own best guess
  failed there); 0 with weight ``background_weight`` at points that no candidate and no geometric grasp
  came near (the generator found no contact there); else none. A failed perturbed or random grasp
  says little about its point (another baseline, width or approach may work there): it labels only
  its approach bin. (Letting every failure mark its point 0, the first version, left graspness
  unlearnable: validation AUC 0.48 after 40 epochs.)
* baseline (vMF NLL) and width: from the nearest successful candidate within ``radius_m`` (weight 1),
  else from the geometric generator's nearest grasp within ``radius_m`` (weight ``teacher_weight``:
  a dense but unverified estimate).
* approach bins (per-bin logistic): the executed bin of every candidate within ``radius_m`` gets
  its physics label (weight 1); the other bins of points near a geometric grasp get its bin scores
  (the collision-free fraction, weight ``teacher_weight``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.grasping.learning.shards import SOURCE_NAMES, View

GEOMETRIC_SOURCE = SOURCE_NAMES.index("geometric")

Targets = dict[str, NDArray[np.float32]]


@dataclass(frozen=True)
class TargetParams:
    """How labels spread to points.

    Attributes:
        radius_m: a candidate's label holds for the points this close to its contact (m).
        background_weight: weight of the graspness 0 at points nothing came near.
        background_radius_m: "near" for the background rule (m).
        teacher_weight: weight of the geometric generator's baseline, width and bin estimates.

    """

    radius_m: float = 0.006
    background_weight: float = 0.2
    background_radius_m: float = 0.012
    teacher_weight: float = 0.25


def _near(points: NDArray[np.float32], anchors: NDArray[np.float32], radius: float) -> NDArray[np.float64]:
    """(N, A) distances, inf beyond ``radius``."""
    if len(anchors) == 0:
        return np.full((len(points), 0), np.inf)
    d = np.linalg.norm(points[:, None, :].astype(np.float64) - anchors[None, :, :], axis=2)
    d[d > radius] = np.inf
    return d


def view_targets(view: View, params: TargetParams = TargetParams()) -> Targets:
    """Targets of every point of ``view`` (arrays over its N points; see the module docstring)."""
    pts = view["points"]
    N, K = len(pts), view["geo_approach"].shape[1] if view["geo_approach"].ndim == 2 else 0
    K = K or 19
    success = view["success"].astype(bool)
    cand = pts[view["point_index"]] if len(view["point_index"]) else np.zeros((0, 3), np.float32)
    geo = pts[view["geo_point_index"]] if len(view["geo_point_index"]) else np.zeros((0, 3), np.float32)
    d = _near(pts, cand, params.radius_m)
    dg = _near(pts, geo, params.radius_m)
    d_pos = np.where(success[None, :], d, np.inf)
    pos = np.isfinite(d_pos).any(axis=1)
    geo_failed = (~success) & (view["source"] == GEOMETRIC_SOURCE)
    near_any = pos | np.isfinite(np.where(geo_failed[None, :], d, np.inf)).any(axis=1)

    graspable = np.asarray(pos, dtype=np.float32)
    graspable_w = np.asarray(near_any, dtype=np.float32)
    far_c = ~np.isfinite(_near(pts, cand, params.background_radius_m)).any(axis=1)
    far_g = ~np.isfinite(_near(pts, geo, params.background_radius_m)).any(axis=1)
    graspable_w[far_c & far_g] = params.background_weight

    baseline = np.zeros((N, 3), np.float32)
    baseline[:, 2] = 1.0
    width = np.zeros(N, np.float32)
    grasp_w = np.zeros(N, np.float32)
    has_geo = np.isfinite(dg).any(axis=1)
    if has_geo.any():
        j = dg[has_geo].argmin(axis=1)
        baseline[has_geo] = view["geo_baseline"][j]
        width[has_geo] = view["geo_width"][j]
        grasp_w[has_geo] = params.teacher_weight
    if pos.any():
        j = d_pos[pos].argmin(axis=1)
        baseline[pos] = view["baseline"][j]
        width[pos] = view["width"][j]
        grasp_w[pos] = 1.0

    bins = np.zeros((N, K), np.float32)
    bins_w = np.zeros((N, K), np.float32)
    if has_geo.any():
        j = dg[has_geo].argmin(axis=1)
        bins[has_geo] = view["geo_approach"][j]
        bins_w[has_geo] = params.teacher_weight
    rows, cols = np.nonzero(np.isfinite(d))
    if len(rows):
        b = view["bin"][cols].astype(int)
        lab = success[cols].astype(np.float32)
        # A success wins over a failure of the same point and bin.
        order = np.argsort(lab, kind="stable")
        bins[rows[order], b[order]] = lab[order]
        bins_w[rows[order], b[order]] = 1.0
    return {
        "graspable": graspable,
        "graspable_w": graspable_w,
        "baseline": baseline,
        "width": width,
        "grasp_w": grasp_w,
        "bins": bins,
        "bins_w": bins_w,
    }
