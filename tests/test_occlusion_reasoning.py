"""Heuristic Mixture-of-Reasoning-Experts: each expert's vote, aggregation and the removal order."""

from __future__ import annotations

from visograsp_bt.perception.interfaces import KnownObject
from visograsp_bt.perception.occlusion_reasoning import (
    ExpertVote,
    HeuristicReasoner,
    aggregate,
    expert_votes,
    find_occluder,
    removal_order,
)


def obj(
    label: str,
    center: tuple[float, float, float],
    extent: tuple[float, float, float],
    *,
    visible_px: int = 500,
    container: bool = False,
    color: str = "unknown",
    seen_bottom: float | None = None,
) -> KnownObject:
    top = center[2] + extent[2] / 2
    return KnownObject(label, color, center, extent, top, visible_px, container, seen_bottom)


BOWL = obj("bowl", (0.0, 0.0, 0.03), (0.16, 0.16, 0.06), container=True)
BLOCK = obj("wooden block", (0.2, 0.1, 0.025), (0.05, 0.05, 0.05))
TALL = obj("cereal box", (-0.1, 0.2, 0.15), (0.06, 0.2, 0.3))
BALL_ON_BOWL = obj("tennis ball", (0.0, 0.0, 0.095), (0.067, 0.067, 0.067))


def test_material_expert_picks_a_container_that_fits_the_target() -> None:
    votes = expert_votes("baseball", [BOWL, BLOCK, TALL])
    assert votes["material"].label == "bowl"
    small_cup = obj("cup", (0.3, 0.0, 0.03), (0.05, 0.05, 0.06), container=True)
    assert expert_votes("baseball", [small_cup, BLOCK])["material"].label is None  # opening too small


def test_spatial_expert_uses_the_targets_last_known_place() -> None:
    target_seen = obj("red cup", (0.2, 0.12, 0.03), (0.08, 0.08, 0.06), visible_px=0, color="red")
    votes = expert_votes(
        "red cup", [target_seen, BOWL, TALL, obj("cracker box", (0.22, 0.2, 0.1), (0.05, 0.15, 0.2))]
    )
    assert votes["spatial"].label == "cracker box"  # higher than the cup and nearest to its last place


def test_spatial_expert_prefers_stacked_objects_without_a_known_target() -> None:
    assert expert_votes("baseball", [BOWL, BALL_ON_BOWL, TALL])["spatial"].label == "tennis ball"


def test_a_cover_seen_only_above_the_table_hides_what_lies_under_it() -> None:
    # occluded-under-1002: a sponge lies on a hidden box; support completion extends its box to the
    # table, but its lowest seen point is 3.7 cm up and nothing known lies below it
    sponge = obj("red sponge", (0.02, 0.0, 0.0275), (0.13, 0.064, 0.055), seen_bottom=0.037)
    big = obj("white box", (0.13, 0.11, 0.065), (0.05, 0.1, 0.13))
    on_table = obj("red box", (-0.1, 0.12, 0.06), (0.064, 0.062, 0.12), seen_bottom=0.002)
    answer = find_occluder("blue box", [sponge, big, on_table])
    assert answer.rationale["spatial"].startswith("red sponge: seen only from 0.04 m up")
    assert answer.occluder_label == "red sponge"  # 1 vote each: its confidence beats the largest box
    lying = obj("red sponge", (0.02, 0.0, 0.009), (0.13, 0.064, 0.018), seen_bottom=0.001)
    assert expert_votes("blue box", [lying, big, on_table])["spatial"].label == "white box"  # the tallest


def test_majority_vote_and_deterministic_ties() -> None:
    answer = find_occluder("baseball", [BOWL, BLOCK, TALL])
    assert answer.votes[answer.occluder_label] >= 2
    assert answer.occluder_label == "bowl"
    tie = aggregate(
        {
            "spatial": ExpertVote("b", 0.5, ""),
            "material": ExpertVote("a", 0.5, ""),
            "geometric": ExpertVote(None, 0.0, ""),
        },
        "test",
    )
    assert tie.occluder_label == "a"  # equal votes and confidence: alphabetical
    weighted = aggregate({"spatial": ExpertVote("b", 0.9, ""), "material": ExpertVote("a", 0.5, "")}, "test")
    assert weighted.occluder_label == "b"


def test_only_visible_objects_are_candidates_when_any_is_visible() -> None:
    hidden_bowl = obj("bowl", (0.0, 0.0, 0.03), (0.16, 0.16, 0.06), container=True, visible_px=0)
    answer = find_occluder("baseball", [hidden_bowl, BLOCK])
    assert answer.occluder_label == "wooden block"
    assert find_occluder("baseball", []).occluder_label is None


def test_removal_order_clears_the_stack_then_the_occluder() -> None:
    order = removal_order("baseball", [BOWL, BALL_ON_BOWL, BLOCK])
    occluder = find_occluder("baseball", [BOWL, BALL_ON_BOWL, BLOCK]).occluder_label
    # what rests on the occluder, the occluder, then the rest: a ranking of every candidate
    assert occluder in order.labels
    assert sorted(order.labels) == sorted({BOWL.label, BALL_ON_BOWL.label, BLOCK.label})
    target = obj("red cup", (0.0, 0.0, 0.03), (0.08, 0.08, 0.06), color="red")
    on_cup = obj("tennis ball", (0.0, 0.0, 0.09), (0.067, 0.067, 0.067))
    top = obj("sponge", (0.0, 0.0, 0.14), (0.06, 0.06, 0.03))
    order = removal_order("red cup", [target, on_cup, top, BLOCK])
    assert order.labels == ("sponge", "tennis ball", BLOCK.label)


def test_heuristic_reasoner_cannot_describe_but_answers() -> None:
    r = HeuristicReasoner()
    assert r.describe(None, "baseball") == []  # type: ignore[arg-type]
    assert r.find_occluder(None, "baseball", [BOWL]).occluder_label == "bowl"  # type: ignore[arg-type]
    assert r.removal_order(None, "baseball", [BOWL]).labels == ("bowl",)  # type: ignore[arg-type]


def test_removal_order_frees_the_narrow_side_of_a_hemmed_in_target() -> None:
    # A pear lying along y: the fingers close along x, so the lemon beside its narrow side must go,
    # although the apple at its end is as near.
    pear = obj("green pear", (0.06, 0.0, 0.033), (0.065, 0.10, 0.065))
    lemon = obj("yellow lemon", (0.13, 0.0, 0.026), (0.07, 0.05, 0.05))
    apple = obj("red apple", (0.06, 0.09, 0.038), (0.075, 0.075, 0.075))
    far = obj("white bowl", (-0.04, 0.25, 0.03), (0.15, 0.15, 0.06), container=True)
    # the crowding lemon first, then the others nearest first
    ranking = removal_order("green pear", [pear, apple, lemon, far]).labels
    assert ranking == ("yellow lemon", "red apple", "white bowl")
    # What the target sits in is no neighbour: removing it would take the target along.
    cup = obj("green cup", (0.06, 0.0, 0.015), (0.064, 0.064, 0.03), container=True)
    assert removal_order("green pear", [pear, cup, apple, lemon, far]).labels[0] == "yellow lemon"
    # A neighbour at the pear's end is in no finger's way; nothing else within the gap: the occluder rule.
    occluder = find_occluder("green pear", [pear, apple, far]).occluder_label
    assert removal_order("green pear", [pear, apple, far]).labels[0] == occluder
    # Nothing within the crowding gap: the occluder rule answers.
    roomy = obj("yellow lemon", (0.20, 0.0, 0.026), (0.07, 0.05, 0.05))
    occluder = find_occluder("green pear", [pear, roomy, far]).occluder_label
    assert removal_order("green pear", [pear, roomy, far]).labels[0] == occluder
