"""Heuristic occlusion reasoning: a Mixture-of-Reasoning-Experts over O' (paper §IV-B3).

Used by the simulated VLM and as the fallback of the HTTP VLM. It reasons only from perception: the
:class:`~visograsp_bt.perception.interfaces.KnownObject` list (boxes from AMOV3D, pixels visible now) and
the target prompt. Three experts each cast one vote for a candidate occluder (a visible object; when
nothing is visible, any known object):

* **spatial** – if the target was seen before (it is in the list but not visible now), the nearest
  candidate standing higher than the target, weighted by xy distance; otherwise an object resting on
  another one (covering stacks), else an object seen only well above the table with nothing known below
  it (a lid or a box lying on something unseen: its support-completed box reaches the table, its lowest
  seen point does not), else the tallest candidate (largest line-of-sight shadow).
* **material** – an open container (cup, bowl, basket ...) whose opening fits the target; soft covers
  (cloth, towel) fit anything.
* **geometric** – a candidate that could cover the target: both footprint sides at least the target's
  size and a height of at least ``cover_height_fraction`` of it (an upturned bowl, a box); the one with
  the largest footprint wins; if none fits, the largest object by volume.

Aggregation: most votes wins; ties go to the larger summed expert confidence, then to the label's
alphabetical order (deterministic). The target's size comes from its box if it was seen, else from
:data:`TYPICAL_SIZE_M` by head noun, else :data:`DEFAULT_TARGET_SIZE_M`.

Removal order, a ranking of every candidate: first, when the target is known, what stands on or over it
(top-most first); else, when it is known but hemmed in, the neighbour that leaves the fingers least room
across the target's narrow side (see :func:`crowding_neighbour`); else the objects resting on the
presumed occluder (xy footprints overlap and their bottom is above its top minus ``stack_tolerance_m``)
from the top-most down, then the occluder itself. The remaining candidates follow, nearest first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from visograsp_bt.perception.interfaces import KnownObject, ObjectDescription, OccluderAnswer, RemovalOrder
from visograsp_bt.perception.labels import head_noun, query_similarity

TYPICAL_SIZE_M: dict[str, float] = {
    "ball": 0.07,
    "baseball": 0.075,
    "cup": 0.09,
    "mug": 0.09,
    "box": 0.10,
    "can": 0.075,
    "pringles": 0.075,
    "block": 0.05,
    "bottle": 0.07,
    "banana": 0.05,
    "apple": 0.075,
    "lemon": 0.06,
    "marker": 0.02,
    "pen": 0.015,
    "spoon": 0.03,
    "fork": 0.03,
    "screwdriver": 0.03,
}
"""Typical smallest dimension (m) of common targets, by head noun, when the target was never seen."""

DEFAULT_TARGET_SIZE_M = 0.06
"""Target size (m) when neither a box nor a typical size is known."""

SOFT_COVER_NOUNS: frozenset[str] = frozenset({"cloth", "towel", "rag", "napkin", "paper", "bag", "sheet"})
"""Deformable objects that can cover a target of any size."""

EXPERTS: tuple[str, ...] = ("spatial", "material", "geometric")


@dataclass(frozen=True)
class ReasoningParams:
    """Thresholds of the experts.

    Attributes:
        target_match: label similarity at which a known object *is* the target.
        on_top_gap_m: an object whose bottom is higher than this above the table rests on something (m).
        stack_tolerance_m: vertical tolerance for "rests on" in the removal order (m).
        opening_fraction: a container holds the target if its smaller opening side >= this x target size.
        cover_height_fraction: an object covers the target if its height >= this x target size.
        crowding_gap_m: a neighbour nearer than this to the target's box leaves no room for a finger (m).

    """

    target_match: float = 0.75
    on_top_gap_m: float = 0.03
    stack_tolerance_m: float = 0.02
    opening_fraction: float = 1.0
    cover_height_fraction: float = 0.6
    crowding_gap_m: float = 0.03


@dataclass(frozen=True)
class ExpertVote:
    """One expert's vote: a candidate label (or None), a confidence in [0, 1] and a short reason."""

    label: str | None
    confidence: float
    reason: str


def _bottom(o: KnownObject) -> float:
    return o.top_z_m - o.extent_m[2]


def _seen_bottom(o: KnownObject) -> float:
    """The lowest point seen of the object (its box bottom when that is unknown)."""
    return _bottom(o) if o.seen_bottom_z_m is None else o.seen_bottom_z_m


def _xy_overlap(a: KnownObject, b: KnownObject) -> bool:
    return all(
        abs(a.center_world[k] - b.center_world[k]) <= 0.5 * (a.extent_m[k] + b.extent_m[k]) for k in (0, 1)
    )


def split_target(
    target: str, objects: Sequence[KnownObject], params: ReasoningParams
) -> tuple[KnownObject | None, list[KnownObject]]:
    """The known object that is the target (best match above ``target_match``) and the candidates.

    Candidates are the other objects visible now, or all other objects when none is visible.
    """
    scored = [(query_similarity(target, f"{o.color} {o.label}"), i) for i, o in enumerate(objects)]
    best = max(scored, default=(0.0, -1))
    known_target = objects[best[1]] if best[0] >= params.target_match else None
    others = [o for o in objects if o is not known_target]
    visible = [o for o in others if o.visible_px > 0]
    return known_target, visible or others


def target_size_m(target: str, known_target: KnownObject | None) -> float:
    """Smallest horizontal side of the target's box if seen, else its typical size by head noun."""
    if known_target is not None:
        return float(min(known_target.extent_m[0], known_target.extent_m[1]))
    return TYPICAL_SIZE_M.get(head_noun(target), DEFAULT_TARGET_SIZE_M)


def spatial_expert(
    known_target: KnownObject | None, candidates: Sequence[KnownObject], params: ReasoningParams
) -> ExpertVote:
    """Objects standing higher near the target's last place; else stacked objects; else the tallest."""
    if not candidates:
        return ExpertVote(None, 0.0, "no candidates")
    if known_target is not None:
        higher = [o for o in candidates if o.top_z_m > known_target.top_z_m]
        if higher:
            t = np.asarray(known_target.center_world[:2])
            dist = [float(np.linalg.norm(np.asarray(o.center_world[:2]) - t)) for o in higher]
            i = int(np.argmin(dist))
            return ExpertVote(
                higher[i].label,
                1.0 / (1.0 + 10.0 * dist[i]),
                f"higher and {dist[i]:.2f} m from the target's last place",
            )
    stacked = [o for o in candidates if _bottom(o) > params.on_top_gap_m]
    if stacked:
        o = max(stacked, key=lambda c: (_bottom(c), c.label))
        return ExpertVote(o.label, 0.6, "rests on another object and may cover what lies below")
    raised = [o for o in candidates if _seen_bottom(o) > params.on_top_gap_m]
    if raised:
        o = max(raised, key=lambda c: (_seen_bottom(c), c.label))
        return ExpertVote(
            o.label, 0.6, f"seen only from {_seen_bottom(o):.2f} m up: rests on something unseen below it"
        )
    o = max(candidates, key=lambda c: (c.top_z_m, c.label))
    return ExpertVote(o.label, 0.4, "tallest object, largest line-of-sight shadow")


def material_expert(size_m: float, candidates: Sequence[KnownObject], params: ReasoningParams) -> ExpertVote:
    """Open containers whose opening fits the target, or soft covers."""
    soft = [o for o in candidates if head_noun(o.label) in SOFT_COVER_NOUNS]
    if soft:
        o = max(soft, key=lambda c: (c.extent_m[0] * c.extent_m[1], c.label))
        return ExpertVote(o.label, 0.9, "soft cover can hide objects of any size")
    fits = [
        o for o in candidates if o.is_container and min(o.extent_m[:2]) >= params.opening_fraction * size_m
    ]
    if fits:
        o = max(fits, key=lambda c: (min(c.extent_m[:2]), c.label))
        return ExpertVote(
            o.label,
            0.8,
            f"open container with an opening of {min(o.extent_m[:2]):.2f} m >= target {size_m:.2f} m",
        )
    return ExpertVote(None, 0.0, "no container or cover that fits the target")


def geometric_expert(size_m: float, candidates: Sequence[KnownObject], params: ReasoningParams) -> ExpertVote:
    """Vote for the candidate whose footprint and height could cover the target, else the largest."""
    if not candidates:
        return ExpertVote(None, 0.0, "no candidates")
    fits = [
        o
        for o in candidates
        if min(o.extent_m[:2]) >= size_m and o.extent_m[2] >= params.cover_height_fraction * size_m
    ]
    if fits:
        o = max(fits, key=lambda c: (c.extent_m[0] * c.extent_m[1], c.label))
        return ExpertVote(
            o.label, 0.7, f"footprint {min(o.extent_m[:2]):.2f} m can cover a {size_m:.2f} m target"
        )
    o = max(candidates, key=lambda c: (c.extent_m[0] * c.extent_m[1] * c.extent_m[2], c.label))
    return ExpertVote(o.label, 0.3, "largest object (none can fully cover the target)")


def expert_votes(
    target: str, objects: Sequence[KnownObject], *, params: ReasoningParams | None = None
) -> dict[str, ExpertVote]:
    """Every expert's vote (expert name -> vote), in :data:`EXPERTS` order."""
    p = params or ReasoningParams()
    known_target, candidates = split_target(target, objects, p)
    size = target_size_m(target, known_target)
    return {
        "spatial": spatial_expert(known_target, candidates, p),
        "material": material_expert(size, candidates, p),
        "geometric": geometric_expert(size, candidates, p),
    }


def aggregate(votes: dict[str, ExpertVote], source: str) -> OccluderAnswer:
    """Majority vote; ties by summed confidence, then alphabetical label."""
    counts: dict[str, int] = {}
    conf: dict[str, float] = {}
    for v in votes.values():
        if v.label is not None:
            counts[v.label] = counts.get(v.label, 0) + 1
            conf[v.label] = conf.get(v.label, 0.0) + v.confidence
    rationale = {name: (f"{v.label}: {v.reason}" if v.label else v.reason) for name, v in votes.items()}
    if not counts:
        return OccluderAnswer(None, {}, rationale, source)
    winner = min(counts, key=lambda lbl: (-counts[lbl], -conf[lbl], lbl))
    return OccluderAnswer(winner, counts, rationale, source)


def find_occluder(
    target: str,
    objects: Sequence[KnownObject],
    *,
    params: ReasoningParams | None = None,
    source: str = "heuristic",
) -> OccluderAnswer:
    """MoRE answer to "which of ``objects`` most likely hides ``target``?"."""
    return aggregate(expert_votes(target, objects, params=params), source)


def crowding_neighbour(
    known_target: KnownObject, candidates: Sequence[KnownObject], params: ReasoningParams
) -> KnownObject | None:
    """The neighbour that most crowds the target where a gripper would close on it, or None.

    A parallel-jaw grasp closes across the target's narrower horizontal side, so only the neighbours
    that face that side (they overlap the target's span along the wider side) and stand within
    ``crowding_gap_m`` of it crowd the fingers; the nearest wins. A neighbour at either end of the
    wider side is in no finger's way.
    Objects whose footprint overlaps the target's (what it stands in or on) are not neighbours:
    removing them would take the target along.
    """
    t_c, t_e = np.asarray(known_target.center_world), np.asarray(known_target.extent_m)
    narrow = int(np.argmin(t_e[:2]))
    wide = 1 - narrow
    scored: list[tuple[float, str, KnownObject]] = []
    for o in candidates:
        c, e = np.asarray(o.center_world), np.asarray(o.extent_m)
        gaps = np.abs(c[:2] - t_c[:2]) - 0.5 * (e[:2] + t_e[:2])
        if np.all(gaps < 0.0):
            continue  # footprints overlap: it carries the target (or covers it, handled before)
        gap = float(np.linalg.norm(np.maximum(gaps, 0.0)))
        if gap > params.crowding_gap_m:
            continue
        if gaps[wide] < 0.0:  # faces the narrow side
            scored.append((gap, o.label, o))
    return min(scored, key=lambda s: s[:2])[2] if scored else None


def _ranked(
    primary: Sequence[KnownObject], candidates: Sequence[KnownObject], ref_xy: np.ndarray
) -> tuple[str, ...]:
    """``primary`` in its order, then every other candidate by xy distance to ``ref_xy`` (ties: label)."""
    first = [o.label for o in primary]
    rest = sorted(
        (o for o in candidates if o.label not in first),
        key=lambda o: (float(np.linalg.norm(np.asarray(o.center_world[:2]) - ref_xy)), o.label),
    )
    return tuple(first) + tuple(o.label for o in rest)


def removal_order(
    target: str,
    objects: Sequence[KnownObject],
    *,
    params: ReasoningParams | None = None,
    source: str = "heuristic",
) -> RemovalOrder:
    """A ranking of every candidate, first to remove first.

    It opens with what must go: when the target is known, the objects that stand on it or overlap its
    footprint and stand higher (top-most first), else the neighbour that crowds it
    (:func:`crowding_neighbour`); otherwise the objects resting on the presumed occluder, then the
    occluder. The other candidates follow, nearest to the target (or the occluder) first, so that the
    tree has a next object when the first ones cannot be grasped.
    """
    p = params or ReasoningParams()
    known_target, candidates = split_target(target, objects, p)
    if known_target is not None:
        ref_xy = np.asarray(known_target.center_world[:2], dtype=float)
        covering = [
            o for o in candidates if _xy_overlap(o, known_target) and o.top_z_m > known_target.top_z_m
        ]
        if covering:
            ordered = sorted(covering, key=lambda o: (-_bottom(o), o.label))
            return RemovalOrder(
                _ranked(ordered, candidates, ref_xy),
                "objects above the target, top-most first, then the nearest",
                source,
            )
        crowding = crowding_neighbour(known_target, candidates, p)
        if crowding is not None:
            return RemovalOrder(
                _ranked([crowding], candidates, ref_xy),
                "the neighbour that leaves the fingers no room beside the target, then the nearest",
                source,
            )
    answer = find_occluder(target, objects, params=p, source=source)
    if answer.occluder_label is None:
        return RemovalOrder((), "nothing to remove", source)
    occ = next(o for o in candidates if o.label == answer.occluder_label)
    on_top = [
        o
        for o in candidates
        if o is not occ and _xy_overlap(o, occ) and _bottom(o) >= occ.top_z_m - p.stack_tolerance_m
    ]
    ordered = sorted(on_top, key=lambda o: (-_bottom(o), o.label))
    ref_xy = np.asarray((known_target or occ).center_world[:2], dtype=float)
    return RemovalOrder(
        _ranked([*ordered, occ], candidates, ref_xy),
        f"clear what rests on the presumed occluder '{occ.label}', then remove it, then the nearest",
        source,
    )


class HeuristicReasoner:
    """A :class:`~visograsp_bt.perception.interfaces.VisionLanguageModel` that cannot see but can reason.

    ``describe`` returns nothing (no image understanding); the two reasoning questions are answered by
    :func:`find_occluder` and :func:`removal_order`. It is the last-resort fallback of the HTTP VLM.
    """

    def __init__(self, *, params: ReasoningParams | None = None, source: str = "heuristic") -> None:
        self.params = params or ReasoningParams()
        self.source = source

    def describe(self, image: np.ndarray, target: str) -> list[ObjectDescription]:
        """No descriptions: this reasoner has no vision."""
        return []

    def find_occluder(self, image: np.ndarray, target: str, objects: Sequence[KnownObject]) -> OccluderAnswer:
        """MoRE vote over ``objects``."""
        return find_occluder(target, objects, params=self.params, source=self.source)

    def removal_order(self, image: np.ndarray, target: str, objects: Sequence[KnownObject]) -> RemovalOrder:
        """Heuristic removal order over ``objects``."""
        return removal_order(target, objects, params=self.params, source=self.source)
