"""Pre- and post-processing for Grounding DINO and SAM2 (paper §IV-B1), as pure torch/numpy functions.

Written here instead of using the transformers image processors so that no torchvision is needed and so
that every coordinate convention is explicit and unit-tested: boxes leave as pixel ``(x0, y0, x1, y1)``
of the ORIGINAL image (x right, y down), masks at the original resolution.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray

from visograsp_bt.perception.interfaces import ObjectDescription

IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
"""Per-channel mean both models were trained with (on [0, 1] RGB)."""

IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)
"""Per-channel standard deviation both models were trained with."""

PHRASE_SEPARATOR = "."
"""Grounding DINO separates the phrases of its text prompt with periods."""


@dataclass(frozen=True)
class GroundedBox:
    """One detector box assigned to one prompt phrase.

    Attributes:
        phrase_index: index of the description (phrase) in prompt order.
        box_xyxy: pixel box in the original image, clipped to it.
        score: sigmoid confidence of the box for this phrase's tokens.

    """

    phrase_index: int
    box_xyxy: tuple[float, float, float, float]
    score: float


def detector_phrases(descriptions: Sequence[ObjectDescription]) -> list[str]:
    """One lower-case phrase per description, with characters that would split a phrase removed."""
    phrases = []
    for description in descriptions:
        phrase = description.prompt().lower().replace(PHRASE_SEPARATOR, " ").replace("?", " ")
        phrases.append(" ".join(phrase.split()))
    return phrases


def detector_prompt(phrases: Sequence[str]) -> str:
    """Grounding DINO's text prompt: ``"a. b. c."`` (every phrase ends with a period)."""
    return " ".join(f"{phrase}{PHRASE_SEPARATOR}" for phrase in phrases)


def phrase_token_spans(
    input_ids: Sequence[int], *, separator_id: int, special_ids: Sequence[int]
) -> list[tuple[int, int]]:
    """Token index ranges ``[start, end)`` of the period-terminated phrases, in prompt order.

    A phrase cut off by truncation (no period before the end) gets no span, so later descriptions
    simply receive no box.

    Args:
        input_ids: the tokenised prompt, special tokens included.
        separator_id: token id of the period.
        special_ids: ids that belong to no phrase ([CLS], [SEP], [PAD]).

    Returns:
        One span per complete phrase.

    """
    spans: list[tuple[int, int]] = []
    start: int | None = None
    for index, token in enumerate(input_ids):
        if token == separator_id:
            if start is not None:
                spans.append((start, index))
            start = None
        elif token in special_ids:
            start = None
        elif start is None:
            start = index
    return spans


def cxcywh_to_xyxy_px(boxes: torch.Tensor, image_hw: tuple[int, int]) -> torch.Tensor:
    """Normalised (cx, cy, w, h) boxes -> pixel (x0, y0, x1, y1), clipped to the image.

    Args:
        boxes: (N, 4) in [0, 1] relative to the image width/height.
        image_hw: (H, W) of the original image in pixels.

    Returns:
        (N, 4) float boxes inside ``[0, W] x [0, H]``.

    """
    height, width = image_hw
    cx, cy, w, h = boxes.unbind(-1)
    xyxy = torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=-1)
    size = torch.tensor([width, height, width, height], dtype=xyxy.dtype, device=xyxy.device)
    return torch.minimum(torch.clamp(xyxy * size, min=0.0), size)


def assign_boxes(
    logits: torch.Tensor,
    boxes_cxcywh: torch.Tensor,
    spans: Sequence[tuple[int, int]],
    image_hw: tuple[int, int],
    *,
    box_threshold: float,
    text_threshold: float,
    min_box_side_px: float,
) -> list[GroundedBox]:
    """Grounding DINO post-processing: thresholds, pixel boxes, at most one box per phrase.

    A query is a box candidate when its best token probability exceeds ``box_threshold`` and its clipped
    box is at least ``min_box_side_px`` on both sides. Its score for phrase k is the best probability over
    phrase k's tokens, which must exceed ``text_threshold``. Pairs are taken greedily by score, each query
    and each phrase at most once (two identical phrases get two different boxes).

    Args:
        logits: (Q, T) token logits of one image (padding positions may be -inf).
        boxes_cxcywh: (Q, 4) normalised boxes.
        spans: token span of each phrase (from :func:`phrase_token_spans`).
        image_hw: original (H, W).
        box_threshold: minimum box confidence.
        text_threshold: minimum phrase confidence.
        min_box_side_px: boxes thinner than this (after clipping) are dropped as degenerate.

    Returns:
        Assigned boxes, ordered by phrase index.

    """
    if not spans or logits.shape[0] == 0:
        return []
    probs = logits.float().sigmoid()
    xyxy = cxcywh_to_xyxy_px(boxes_cxcywh.float(), image_hw)
    sides = torch.minimum(xyxy[:, 2] - xyxy[:, 0], xyxy[:, 3] - xyxy[:, 1])
    usable = (probs.max(dim=1).values > box_threshold) & (sides >= min_box_side_px)
    phrase_scores = torch.stack([probs[:, start:end].max(dim=1).values for start, end in spans], dim=1)
    phrase_scores = torch.where(usable[:, None] & (phrase_scores > text_threshold), phrase_scores, -1.0)
    order = torch.argsort(phrase_scores.flatten(), descending=True, stable=True)
    used_queries: set[int] = set()
    result: dict[int, GroundedBox] = {}
    for flat in order.tolist():
        query, phrase = divmod(flat, len(spans))
        score = float(phrase_scores[query, phrase])
        if score < 0.0 or len(result) == len(spans):
            break
        if query in used_queries or phrase in result:
            continue
        used_queries.add(query)
        box = tuple(float(v) for v in xyxy[query].tolist())
        result[phrase] = GroundedBox(phrase, (box[0], box[1], box[2], box[3]), score)
    return [result[k] for k in sorted(result)]


def resized_hw_shortest_edge(
    image_hw: tuple[int, int], *, shortest_px: int, longest_px: int
) -> tuple[int, int]:
    """DETR-style resize target: shortest side to ``shortest_px``, longest side capped at ``longest_px``."""
    height, width = image_hw
    short, long = min(height, width), max(height, width)
    target = shortest_px
    if long / short * target > longest_px:
        target = int(round(longest_px * short / long))
    if height <= width:
        return target, int(target * width / height)
    return int(target * height / width), target


def normalised_pixels(image: NDArray[np.uint8], out_hw: tuple[int, int]) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (1, 3, h, w) float tensor, bilinear-resized, ImageNet-normalised.

    Raises:
        ValueError: when the array is not an (H, W, 3) uint8 image.

    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) == 0:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    pixels = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float() / 255.0
    if tuple(pixels.shape[-2:]) != tuple(out_hw):
        antialias = out_hw[0] < image.shape[0] or out_hw[1] < image.shape[1]
        pixels = F.interpolate(pixels, size=out_hw, mode="bilinear", align_corners=False, antialias=antialias)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (pixels - mean) / std


def boxes_to_model_frame(
    boxes_xyxy: torch.Tensor, image_hw: tuple[int, int], model_size_px: int
) -> torch.Tensor:
    """Pixel boxes of the original image -> boxes in SAM2's square input frame (the image is stretched)."""
    height, width = image_hw
    scale = torch.tensor([model_size_px / width, model_size_px / height] * 2, dtype=torch.float32)
    return boxes_xyxy.float() * scale


def best_masks(
    low_res_logits: torch.Tensor,
    iou_scores: torch.Tensor,
    image_hw: tuple[int, int],
    *,
    mask_threshold: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """SAM2 post-processing: best of the multimask outputs by predicted IoU, upsampled to the image.

    The low-resolution logits cover the whole (stretched) image, so a plain bilinear resize to (H, W)
    maps them back.

    Args:
        low_res_logits: (N, M, h, w) mask logits, M candidate masks per box.
        iou_scores: (N, M) predicted IoU of each candidate.
        image_hw: original (H, W).
        mask_threshold: logit threshold of a foreground pixel.

    Returns:
        (N, H, W) boolean masks and (N,) predicted IoU of the chosen candidates.

    """
    if low_res_logits.shape[0] == 0:
        return np.zeros((0, *image_hw), dtype=bool), np.zeros(0)
    best = iou_scores.argmax(dim=1)
    rows = torch.arange(low_res_logits.shape[0])
    chosen = low_res_logits[rows, best][:, None].float()
    upsampled = F.interpolate(chosen, size=image_hw, mode="bilinear", align_corners=False)[:, 0]
    masks = (upsampled > mask_threshold).cpu().numpy()
    return masks, iou_scores[rows, best].double().cpu().numpy()


def clip_box(
    box_xyxy: tuple[float, float, float, float], image_hw: tuple[int, int], *, min_side_px: float
) -> tuple[float, float, float, float] | None:
    """A pixel box clipped to the image, or None when it is degenerate (side < ``min_side_px``) or NaN."""
    height, width = image_hw
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    if not np.all(np.isfinite([x0, y0, x1, y1])):
        return None
    x0, x1 = sorted((min(max(x0, 0.0), width), min(max(x1, 0.0), width)))
    y0, y1 = sorted((min(max(y0, 0.0), height), min(max(y1, 0.0), height)))
    if x1 - x0 < min_side_px or y1 - y0 < min_side_px:
        return None
    return x0, y0, x1, y1
