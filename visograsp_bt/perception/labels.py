"""Fuzzy matching of open-vocabulary labels ("red cup" vs a VLM's "red mug").

A label is split into colour words, the head noun (last non-colour word, mapped to a synonym group) and
the other words. :func:`label_similarity` scores two labels in [0, 1]:

* 1.0 – same words after normalisation;
* head nouns of the same synonym group (cup/mug): 0.8, minus 0.3 when both name different colours,
  minus 0.3 when both carry specific words (modifiers, or a head noun other than the group's generic
  first word) and these are disjoint ("tennis ball" vs "baseball", "jello box" vs "cereal box");
* one label generic ("red object", from the geometric backend) and the colours agree: 0.6;
* otherwise the Jaccard overlap of the content words, times 0.6 (e.g. "pringles can" vs "red can").
"""

from __future__ import annotations

import re
from functools import lru_cache

COLOR_WORDS: frozenset[str] = frozenset(
    {
        "red",
        "green",
        "blue",
        "yellow",
        "orange",
        "purple",
        "pink",
        "brown",
        "black",
        "white",
        "gray",
        "grey",
        "beige",
        "cyan",
        "magenta",
        "violet",
        "gold",
        "silver",
        "dark",
        "light",
    }
)
"""Words treated as colour attributes, not as part of the object's name."""

SYNONYM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("cup", "mug", "glass", "beaker"),
    ("bowl", "dish", "basin"),
    ("box", "package", "carton", "pack", "packet", "cuboid", "block", "brick"),
    ("can", "tin", "canister", "cylinder", "tube", "pringles", "container"),
    ("ball", "baseball", "sphere", "orb", "softball"),
    ("bottle", "flask", "jar"),
    ("cloth", "towel", "rag", "napkin"),
)
"""Head nouns that name the same kind of object; the first word of each group is the generic one."""

CONTAINER_NOUNS: frozenset[str] = frozenset(
    {"cup", "mug", "bowl", "dish", "basin", "basket", "bin", "pot", "jar", "bucket", "tray", "glass"}
)
"""Head nouns of open containers that could hold another object."""

SAME_GROUP_SCORE = 0.8
COLOR_CONFLICT_PENALTY = 0.3
SPECIFIC_CONFLICT_PENALTY = 0.3
MISSING_SPECIFIC_PENALTY = 0.3
WORD_OVERLAP_WEIGHT = 0.6
GENERIC_COLOR_SCORE = 0.6
SIMILARITY_CACHE_SIZE = 4096
"""Label pairs whose similarity is memoised (AMOV3D compares the same few labels in every frame)."""
STOP_WORDS: frozenset[str] = frozenset(
    {"a", "an", "the", "of", "object", "thing", "item", "small", "large", "big"}
)


def words(label: str) -> list[str]:
    """Lower-case alphanumeric words of ``label``, plural 's' dropped from words longer than 3 letters."""
    out = []
    for w in re.findall(r"[a-z0-9]+", label.lower()):
        if len(w) > 3 and w.endswith("s") and not w.endswith("ss") and w != "pringles":
            w = w[:-1]
        out.append(w)
    return out


def head_noun(label: str) -> str:
    """Last word that is neither a colour nor a stop word ("" when none)."""
    content = [w for w in words(label) if w not in COLOR_WORDS and w not in STOP_WORDS]
    return content[-1] if content else ""


def colors_of(label: str) -> set[str]:
    """Colour words in ``label``."""
    return {w for w in words(label) if w in COLOR_WORDS}


def specific_words(label: str) -> set[str]:
    """Modifiers of the head noun plus the head itself unless it is its group's generic word."""
    content = [w for w in words(label) if w not in COLOR_WORDS and w not in STOP_WORDS]
    if not content:
        return set()
    head = content[-1]
    g = _group(head)
    generic = g >= 0 and SYNONYM_GROUPS[g][0] == head
    return set(content[:-1]) | (set() if generic else {head})


def _group(noun: str) -> int:
    for i, g in enumerate(SYNONYM_GROUPS):
        if noun in g:
            return i
    return -1


@lru_cache(maxsize=SIMILARITY_CACHE_SIZE)
def label_similarity(a: str, b: str) -> float:
    """Similarity of two labels in [0, 1] (rules in the module docstring); memoised (pure)."""
    wa, wb = words(a), words(b)
    if not wa or not wb:
        return 0.0
    if wa == wb:
        return 1.0
    ca, cb = colors_of(a), colors_of(b)
    color_conflict = bool(ca) and bool(cb) and not (ca & cb)
    ha, hb = head_noun(a), head_noun(b)
    if ha and (ha == hb or (_group(ha) >= 0 and _group(ha) == _group(hb))):
        sa, sb = specific_words(a), specific_words(b)
        specific_conflict = bool(sa) and bool(sb) and not (sa & sb)
        return (
            SAME_GROUP_SCORE
            - (COLOR_CONFLICT_PENALTY if color_conflict else 0.0)
            - (SPECIFIC_CONFLICT_PENALTY if specific_conflict else 0.0)
        )
    if (not ha or not hb) and ca and cb and (ca & cb):
        return GENERIC_COLOR_SCORE
    sa = {w for w in wa if w not in STOP_WORDS}
    sb = {w for w in wb if w not in STOP_WORDS}
    union = sa | sb
    return WORD_OVERLAP_WEIGHT * len(sa & sb) / len(union) if union else 0.0


@lru_cache(maxsize=SIMILARITY_CACHE_SIZE)
def query_similarity(query: str, candidate: str) -> float:
    """How well ``candidate`` answers ``query`` (a target prompt or detector prompt), in [0, 1].

    :func:`label_similarity`, minus ``MISSING_SPECIFIC_PENALTY`` when the query names specific words
    that a generic candidate lacks: "pringles can" is not confirmed by a plain "red can" (0.5), while
    "red cup" is answered by "red mug" (0.8). Not symmetric.
    """
    score = label_similarity(query, candidate)
    sq, sc = specific_words(query), specific_words(candidate)
    if sq and not sc and head_noun(candidate):
        score -= MISSING_SPECIFIC_PENALTY
    return max(0.0, score)


def is_container_label(label: str) -> bool:
    """Whether the label names an open container (cup, bowl, basket ...)."""
    return head_noun(label) in CONTAINER_NOUNS
