"""RT-UMGF: the buffer of fused grasps and its per-frame update (paper §IV-D, Eqs. 8-12).

Each frame's grasps are categorised against the buffer (Eqs. 8-10): a new grasp is *proximal* when the
nearest buffered contact lies within ``gamma_d`` AND that same buffered grasp's baseline is aligned
with it; proximal grasps are cross-fused into their match, the others are self-fused among themselves
and appended. Fusion: quality-weighted contacts (the unnumbered sum of "Contact-grasp Fusion"), the
conjugate vMF update of (mu, kappa) (Eq. 11) and summed approach bins (Eq. 12).

Deliberate differences from the public code, each covered by ``tests/test_fusion.py``:

* A far grasp is never dropped because its baseline resembles *some* buffered grasp: distance and
  angle are tested on the same nearest grasp.
* mu is renormalised after every update (the paper's Eq. 11 quotient is not a unit vector).
* A grasp is the unordered pair of contacts {c, c + w mu}. A new grasp is also compared in its flipped
  form (contact c + w mu, baseline -mu, bins re-indexed with :func:`flip_bins`), so the same grasp
  seen from its other contact fuses after sign alignment, while a baseline pointing the opposite way
  from the same contact (a different grasp) does not.
* Quality stays bounded and follows the views: each view moves ``quality`` a fraction
  ``quality_rate`` towards that view's mean q of the grasp (an exponential moving average, in
  [0, 1]); the evidence grows in ``kappa``, ``observations`` and ``views`` instead. q depends on the
  view (how much of the approach space it sees free), so a plain mean kept a grasp seen at 0.38-0.42
  from the first views and 0.58 from the next-best view under q_max = 0.5 (paper-3's can, seed 0).
  The quality-weighted contact sum uses the accumulated quality mass ``sum q``.

Ageing: a buffered grasp is removed when a frame sees through its contact (observed free space, the
object moved or was taken away), when its object is removed explicitly (:meth:`remove_object`) or when
it was not re-observed for ``max_age_s`` (:meth:`prune`). A grasp that failed when executed is
forbidden (:meth:`forbid`): grasps like it are removed and kept out of later updates, the object's
other grasps stay. Out of view, grasps persist: the camera moves
around the target and the early views stay valuable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from visograsp_bt.core.transforms import apply, invert
from visograsp_bt.core.types import GraspSet, RGBDFrame, SceneObject, flip_bins

CANONICAL_AXIS = np.array([0.8, 0.5, 0.33166248])
"""Unit axis fixing the sign of a baseline for self-fusion (no practical grasp is exactly ⊥ to it)."""

CELL_RANGE = 1 << 16
"""Contact cells per axis the self-fusion key can hold (+-327 m at 1 cm cells)."""
CELL_OFFSET = CELL_RANGE // 2
DIRECTION_RANGE = 64
"""Direction cells per axis the self-fusion key can hold (direction_cell >= 1/32)."""
DIRECTION_OFFSET = DIRECTION_RANGE // 2

UNATTRIBUTED = -1
"""Object id of a grasp that lies on no object of O'."""


@dataclass(frozen=True)
class FusionParams:
    """Tuning of RT-UMGF.

    Attributes:
        gamma_d_m: contact distance limit of the proximal test, Eq. (8) (public code: 0.01 m).
        min_cos: baseline alignment of the proximal test, cos(mu_i, mu_j) after sign alignment
            (public code: |cos| > 0.86, about 31 deg).
        cell_m: contact cell size of the self-fusion grid clustering (m).
        direction_cell: cell size of the self-fusion grid on the unit baseline's components
            (0.25 groups baselines within roughly 15 deg).
        free_space_margin_m: a contact counts as seen through when the observed depth at its pixel
            (the nearest in a 3x3 window) lies this much behind it (m).
        max_age_s: grasps not re-observed for this long are dropped by :meth:`GraspBuffer.prune` (s).
        attribution_radius_m: a grasp belongs to the object whose points lie within this distance of
            either contact (m); objects without points use their box grown by this margin.
        failed_radius_m: a grasp is like a failed one when its centre lies this close to the failed
            grasp's centre and its baseline is aligned with it (``min_cos``, either sign) (m).
        quality_rate: weight of a new view's q in the fused quality, in (0, 1] (1: the latest view
            only; 1/n would be the plain mean over n views).
        initial_capacity: preallocated rows of the buffer (it doubles when full).

    """

    gamma_d_m: float = 0.01
    min_cos: float = 0.86
    cell_m: float = 0.01
    direction_cell: float = 0.25
    free_space_margin_m: float = 0.02
    max_age_s: float = 60.0
    attribution_radius_m: float = 0.015
    failed_radius_m: float = 0.02
    quality_rate: float = 0.5
    initial_capacity: int = 1024

    def __post_init__(self) -> None:
        """Reject a quality rate that would leave q outside [0, 1] or never update it."""
        if not 0.0 < self.quality_rate <= 1.0:
            raise ValueError(f"FusionParams.quality_rate must lie in (0, 1], got {self.quality_rate}")


@dataclass(frozen=True)
class FusionStats:
    """What one update did: grasps cross-fused, clusters appended, buffer size afterwards."""

    proximal: int
    appended: int
    size: int


@dataclass(frozen=True)
class BestGrasp:
    """The highest-quality fused grasp of an object (criterion i of §IV-D) and its evidence.

    Attributes:
        grasp: the grasp as a one-row set (approach scores are means per observation, in [0, 1]).
        quality: q*, the fused quality (moving average of the views' q, in [0, 1]).
        kappa: kappa*, fused vMF precision of the baseline.
        observations: raw grasps fused into it.
        views: updates (frames) that contributed to it.
        object_id: the object of O' it belongs to.

    """

    grasp: GraspSet
    quality: float
    kappa: float
    observations: int
    views: int
    object_id: int


def _group_sum(index: NDArray[np.int64], values: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    """Sum rows of ``values`` (N,) or (N, D) into ``size`` groups given by ``index``."""
    if values.ndim == 1:
        return np.bincount(index, weights=values, minlength=size).astype(np.float64)
    return np.column_stack(
        [np.bincount(index, weights=values[:, j], minlength=size) for j in range(values.shape[1])]
    )


def _flip(grasps: GraspSet, rows: NDArray[np.bool_]) -> GraspSet:
    """The same grasps with ``rows`` expressed from their other contact (c + w mu, -mu, flipped bins)."""
    c, mu, delta = grasps.contacts.copy(), grasps.baseline_mu.copy(), grasps.approach_scores.copy()
    c[rows] = c[rows] + grasps.widths[rows, None] * mu[rows]
    mu[rows] = -mu[rows]
    delta[rows] = flip_bins(delta[rows])
    return GraspSet(c, mu, grasps.kappa, delta, grasps.widths, grasps.quality)


def _normalized(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _normalized_or(v: NDArray[np.float64], fallback: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit rows of ``v``; rows that are (numerically) zero, e.g. all kappa = 0, take ``fallback``."""
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-12), _normalized(fallback))


@dataclass
class _ObjectNearness:
    """An object's point tree and the contact distances it gave, kept while its points are unchanged.

    Attributes:
        points: a private copy of the object's points the tree was built on.
        tree: k-d tree of ``points``.
        lower: per-axis minimum of ``points``.
        upper: per-axis maximum of ``points``.
        distances: (2N,) distance of every contact end to the points (inf beyond the attribution
            radius) for the buffer's ends of ``ends_version``; None before the first query.
        ends_version: which contact ends ``distances`` belong to.
    """

    points: NDArray[np.float64]
    tree: cKDTree
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    distances: NDArray[np.float64] | None = None
    ends_version: int = -1


class GraspBuffer:
    """The fused grasps G_{t-1} as preallocated structure-of-arrays (world frame)."""

    def __init__(self, num_bins: int, *, params: FusionParams = FusionParams()) -> None:
        """Create an empty buffer for grasps with ``num_bins`` approach bins."""
        self.params = params
        self.num_bins = num_bins
        self._n = 0
        self._alloc(params.initial_capacity)
        self._failed_centers = np.zeros((0, 3))
        self._failed_baselines = np.zeros((0, 3))
        self._ends = np.zeros((0, 3))
        self._ends_version = 0
        self._near: dict[int, _ObjectNearness] = {}

    def _alloc(self, capacity: int) -> None:
        old = {k: getattr(self, k) for k in self._fields()} if hasattr(self, "_c") else None
        self._c = np.zeros((capacity, 3))
        self._mu = np.zeros((capacity, 3))
        self._kappa = np.zeros(capacity)
        self._delta = np.zeros((capacity, self.num_bins))
        self._w = np.zeros(capacity)
        self._q = np.zeros(capacity)
        self._q_mass = np.zeros(capacity)
        self._obs = np.zeros(capacity, dtype=np.int64)
        self._views = np.zeros(capacity, dtype=np.int64)
        self._last_s = np.zeros(capacity)
        self._object = np.full(capacity, UNATTRIBUTED, dtype=np.int64)
        if old is not None:
            for k, arr in old.items():
                getattr(self, k)[: self._n] = arr[: self._n]

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return (
            "_c",
            "_mu",
            "_kappa",
            "_delta",
            "_w",
            "_q",
            "_q_mass",
            "_obs",
            "_views",
            "_last_s",
            "_object",
        )

    def __len__(self) -> int:
        return self._n

    @property
    def observations(self) -> NDArray[np.int64]:
        """(N,) number of raw grasps fused into every buffered grasp."""
        return self._obs[: self._n].copy()

    @property
    def views(self) -> NDArray[np.int64]:
        """(N,) number of updates (frames) that contributed to every buffered grasp."""
        return self._views[: self._n].copy()

    def grasps(self) -> GraspSet:
        """A copy of the fused grasps; approach scores are the mean per observation (in [0, 1])."""
        n = self._n
        return GraspSet(
            self._c[:n].copy(),
            self._mu[:n].copy(),
            self._kappa[:n].copy(),
            self._delta[:n] / np.maximum(self._obs[:n, None], 1),
            self._w[:n].copy(),
            self._q[:n].copy(),
        )

    def update(self, new: GraspSet, stamp_s: float) -> FusionStats:
        """Fuse one frame's grasps into the buffer (Eqs. 8-12).

        Args:
            new: the frame's grasps (world frame), quality in [0, 1].
            stamp_s: capture time of the frame (s).

        Returns:
            Counts of cross-fused grasps and appended clusters.

        """
        if new.approach_scores.shape[1] != self.num_bins:
            raise ValueError(
                f"grasps have {new.approach_scores.shape[1]} approach bins, buffer has {self.num_bins}"
            )
        if len(new) == 0:
            return FusionStats(0, 0, self._n)
        new = GraspSet(
            new.contacts,
            _normalized(new.baseline_mu),
            new.kappa,
            new.approach_scores,
            new.widths,
            np.clip(new.quality, 0.0, 1.0),
        )
        centers = new.contacts + 0.5 * new.widths[:, None] * new.baseline_mu
        new = new.take(~self._like_failed(centers, new.baseline_mu))
        if len(new) == 0:
            return FusionStats(0, 0, self._n)
        match = np.full(len(new), -1, dtype=np.int64)
        if self._n > 0:
            match, flipped = self._categorize(new)
            new = _flip(new, flipped)
        prox = match >= 0
        if np.any(prox):
            self._cross_fuse(new.take(prox), match[prox], stamp_s)
        appended = self._append_self_fused(new.take(~prox), stamp_s)
        return FusionStats(int(prox.sum()), appended, self._n)

    def _categorize(self, new: GraspSet) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Proximal match (or -1) of every new grasp, and whether it matched in its flipped form."""
        p = self.params
        tree = cKDTree(self._c[: self._n], balanced_tree=False, compact_nodes=False)
        mu_buf = self._mu[: self._n]
        far_contacts = new.contacts + new.widths[:, None] * new.baseline_mu
        d0, i0 = tree.query(new.contacts, k=1, distance_upper_bound=p.gamma_d_m)
        d1, i1 = tree.query(far_contacts, k=1, distance_upper_bound=p.gamma_d_m)
        ok0 = np.isfinite(d0)
        ok1 = np.isfinite(d1)
        i0c, i1c = np.minimum(i0, self._n - 1), np.minimum(i1, self._n - 1)
        ok0 &= np.einsum("ij,ij->i", new.baseline_mu, mu_buf[i0c]) > p.min_cos
        ok1 &= -np.einsum("ij,ij->i", new.baseline_mu, mu_buf[i1c]) > p.min_cos
        flipped = ok1 & (~ok0 | (d1 < d0))
        match = np.where(flipped, i1c, np.where(ok0, i0c, -1))
        return match, flipped

    def _cross_fuse(self, g: GraspSet, match: NDArray[np.int64], stamp_s: float) -> None:
        """Fuse aligned new grasps into their buffered matches (contact sum, Eqs. 11, 12)."""
        targets, inv = np.unique(match, return_inverse=True)
        m = len(targets)
        q_sum = _group_sum(inv, g.quality, m)
        n_sum = np.bincount(inv, minlength=m)
        qc_sum = _group_sum(inv, g.quality[:, None] * g.contacts, m)
        qw_sum = _group_sum(inv, g.quality * g.widths, m)
        km_sum = _group_sum(inv, g.kappa[:, None] * g.baseline_mu, m)
        k_sum = _group_sum(inv, g.kappa, m)
        d_sum = _group_sum(inv, g.approach_scores, m)
        t = targets
        mass = self._q_mass[t] + q_sum
        safe = np.maximum(mass, 1e-12)[:, None]
        self._c[t] = (self._q_mass[t, None] * self._c[t] + qc_sum) / safe
        self._w[t] = (self._q_mass[t] * self._w[t] + qw_sum) / safe[:, 0]
        self._mu[t] = _normalized_or(self._kappa[t, None] * self._mu[t] + km_sum, self._mu[t])
        self._kappa[t] += k_sum
        self._delta[t] += d_sum
        rate = self.params.quality_rate
        self._q[t] = (1.0 - rate) * self._q[t] + rate * q_sum / n_sum
        self._q_mass[t] = mass
        self._obs[t] += n_sum
        self._views[t] += 1
        self._last_s[t] = stamp_s

    def _append_self_fused(self, g: GraspSet, stamp_s: float) -> int:
        """Self-fuse new grasps by grid clustering of (contact, baseline) and append the clusters."""
        if len(g) == 0:
            return 0
        g = _flip(g, g.baseline_mu @ CANONICAL_AXIS < 0.0)
        p = self.params
        cells = np.floor(g.contacts / p.cell_m).astype(np.int64) + CELL_OFFSET
        dirs = np.floor(g.baseline_mu / p.direction_cell).astype(np.int64) + DIRECTION_OFFSET
        key = ((cells[:, 0] * CELL_RANGE + cells[:, 1]) * CELL_RANGE + cells[:, 2]) * DIRECTION_RANGE**3 + (
            (dirs[:, 0] * DIRECTION_RANGE + dirs[:, 1]) * DIRECTION_RANGE + dirs[:, 2]
        )
        _, inv = np.unique(key, return_inverse=True)
        m = int(inv.max()) + 1
        q_sum = _group_sum(inv, g.quality, m)
        n_sum = np.bincount(inv, minlength=m)
        # A cluster of zero-quality grasps falls back to the plain mean of its contacts.
        weight = np.where(q_sum[inv] > 0.0, g.quality, 1.0)
        w_sum = _group_sum(inv, weight, m)
        rows = slice(self._n, self._n + m)
        self._reserve(self._n + m)
        self._c[rows] = _group_sum(inv, weight[:, None] * g.contacts, m) / w_sum[:, None]
        self._w[rows] = _group_sum(inv, weight * g.widths, m) / w_sum
        self._mu[rows] = _normalized_or(
            _group_sum(inv, g.kappa[:, None] * g.baseline_mu, m), _group_sum(inv, g.baseline_mu, m)
        )
        self._kappa[rows] = _group_sum(inv, g.kappa, m)
        self._delta[rows] = _group_sum(inv, g.approach_scores, m)
        self._q[rows] = q_sum / n_sum
        self._q_mass[rows] = q_sum
        self._obs[rows] = n_sum
        self._views[rows] = 1
        self._last_s[rows] = stamp_s
        self._object[rows] = UNATTRIBUTED
        self._n += m
        return m

    def _reserve(self, size: int) -> None:
        capacity = self._c.shape[0]
        if size > capacity:
            while capacity < size:
                capacity *= 2
            self._alloc(capacity)

    def _keep(self, keep: NDArray[np.bool_]) -> int:
        """Compact the buffer to the rows in ``keep``; returns how many were removed."""
        removed = int(self._n - keep.sum())
        if removed:
            idx = np.flatnonzero(keep)
            for k in self._fields():
                arr = getattr(self, k)
                arr[: len(idx)] = arr[idx]
            self._n = len(idx)
        return removed

    def carve_free_space(self, frame: RGBDFrame) -> int:
        """Remove grasps whose contact the frame sees through (observed free space behind it).

        Returns:
            How many grasps were removed.

        """
        if self._n == 0:
            return 0
        k = frame.intrinsics
        p_cam = apply(invert(frame.T_world_camera), self._c[: self._n])
        z = p_cam[:, 2]
        u, v, in_image = k.pixels_of(p_cam)
        inside = in_image & (u >= 1) & (u < k.width - 1) & (v >= 1) & (v < k.height - 1)
        depth = np.nan_to_num(frame.depth_m.astype(np.float64), nan=0.0)
        nearest = np.full(self._n, np.inf)
        for du in (-1, 0, 1):
            for dv in (-1, 0, 1):
                d = depth[np.clip(v + dv, 0, k.height - 1), np.clip(u + du, 0, k.width - 1)]
                nearest = np.minimum(nearest, np.where(d > 0.0, d, np.inf))
        seen_through = inside & np.isfinite(nearest) & (nearest > z + self.params.free_space_margin_m)
        return self._keep(~seen_through)

    def prune(self, now_s: float) -> int:
        """Remove grasps not re-observed for ``max_age_s``; returns how many were removed."""
        return self._keep(now_s - self._last_s[: self._n] <= self.params.max_age_s)

    def _like_failed(self, centers: NDArray[np.float64], baselines: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(N,) whether each grasp (centre, unit baseline) is like a forbidden one."""
        if len(self._failed_centers) == 0 or len(centers) == 0:
            return np.zeros(len(centers), dtype=bool)
        gap = np.linalg.norm(centers[:, None, :] - self._failed_centers[None], axis=2)
        near = gap <= self.params.failed_radius_m
        aligned = np.abs(baselines @ self._failed_baselines.T) > self.params.min_cos
        return np.any(near & aligned, axis=1)

    def forbid(self, center_m: NDArray[np.float64], baseline: NDArray[np.float64]) -> int:
        """Forbid a grasp that failed when executed: remove the grasps like it, keep them out from now on.

        Args:
            center_m: the failed grasp's centre c + (w/2) mu (world, m).
            baseline: its closing direction (either sign).

        Returns:
            How many buffered grasps were removed.

        """
        b = np.asarray(baseline, dtype=np.float64)
        self._failed_centers = np.vstack([self._failed_centers, np.asarray(center_m, dtype=np.float64)])
        self._failed_baselines = np.vstack([self._failed_baselines, b / np.linalg.norm(b)])
        n = self._n
        centers = self._c[:n] + 0.5 * self._w[:n, None] * self._mu[:n]
        return self._keep(~self._like_failed(centers, self._mu[:n]))

    def remove_object(self, object_id: int) -> int:
        """Remove every grasp attributed to an object (e.g. after it was grasped away)."""
        return self._keep(self._object[: self._n] != object_id)

    def attribute(self, objects: Sequence[SceneObject]) -> None:
        """Attribute every fused grasp to the nearest object of O' (by its points, else its box).

        A grasp belongs to the object with the smallest distance from either contact to its points,
        if that is below ``attribution_radius_m``; otherwise it stays unattributed. Each object's point
        tree, and the distances it gave, are reused while its points and the buffered contacts are
        exactly those of the previous call (the same view, an object that no view has changed).
        """
        n = self._n
        r = self.params.attribution_radius_m
        best = np.full(n, np.inf)
        ids = np.full(n, UNATTRIBUTED, dtype=np.int64)
        if n == 0:
            return
        ends = np.vstack([self._c[:n], self._c[:n] + self._w[:n, None] * self._mu[:n]])
        if not np.array_equal(ends, self._ends):
            self._ends, self._ends_version = ends, self._ends_version + 1
        near: dict[int, _ObjectNearness] = {}
        for obj in objects:
            if len(obj.points_world) > 0:
                d = self._point_distances(obj, near)
            else:
                d = np.where(obj.box.contains(ends, margin_m=r), 0.0, np.inf)
            d = np.minimum(d[:n], d[n:])
            better = d < best
            best[better] = d[better]
            ids[better] = obj.object_id
        self._near = near
        self._object[:n] = ids

    def _point_distances(self, obj: SceneObject, near: dict[int, _ObjectNearness]) -> NDArray[np.float64]:
        """Distances of the contact ends to ``obj``'s points (inf beyond the attribution radius).

        The tree and the distances of the previous :meth:`attribute` are reused while the points
        (compared exactly) and the ends did not change; only ends near the points are queried.
        """
        entry = self._near.get(obj.object_id)
        if entry is None or not np.array_equal(entry.points, obj.points_world):
            points = np.array(obj.points_world, dtype=float)
            # An unbalanced tree builds about 1.7x faster; the nearest distances do not depend on the tree.
            tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
            entry = _ObjectNearness(points, tree, points.min(axis=0), points.max(axis=0))
        if entry.distances is None or entry.ends_version != self._ends_version:
            # Only ends inside the points' bounding box grown by the radius can lie within it.
            r = self.params.attribution_radius_m
            ends = self._ends
            near_box = np.all((ends >= entry.lower - r) & (ends <= entry.upper + r), axis=1)
            entry.distances = np.full(len(ends), np.inf)
            entry.distances[near_box], _ = entry.tree.query(ends[near_box], k=1, distance_upper_bound=r)
            entry.ends_version = self._ends_version
        near[obj.object_id] = entry
        return entry.distances

    def ranked_indices(self, object_id: int | None = None, *, approachable: bool = True) -> NDArray[np.int64]:
        """Rows of :meth:`grasps` with an approachable bin, by quality (ties: higher kappa), best first.

        Args:
            object_id: restrict to this object of O'; None considers every grasp.
            approachable: False includes the grasps whose every bin is blocked.

        """
        n = self._n
        ok = self._delta[:n].max(axis=1, initial=0.0) > 0.0 if approachable else np.ones(n, dtype=bool)
        if object_id is not None:
            ok &= self._object[:n] == object_id
        idx = np.flatnonzero(ok)
        return idx[np.lexsort((-self._kappa[idx], -self._q[idx]))]

    def best_grasp(self, object_id: int | None = None) -> BestGrasp | None:
        """The highest-quality grasp (criterion i of §IV-D) with an approachable bin, on ``object_id``.

        Args:
            object_id: restrict to this object of O'; None considers every grasp.

        Returns:
            The grasp and its evidence, or None when the object has no approachable grasp.

        """
        ranked = self.ranked_indices(object_id)
        if len(ranked) == 0:
            return None
        i = int(ranked[0])
        return BestGrasp(
            grasp=self.grasps().take(np.array([i])),
            quality=float(self._q[i]),
            kappa=float(self._kappa[i]),
            observations=int(self._obs[i]),
            views=int(self._views[i]),
            object_id=int(self._object[i]),
        )
