"""Grounding DINO / SAM2 adapters: post-processing on hand-made tensors, end to end on tiny random models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from transformers import (
    BertTokenizer,
    GroundingDinoConfig,
    GroundingDinoForObjectDetection,
    Sam2Config,
    Sam2HieraDetConfig,
    Sam2MaskDecoderConfig,
    Sam2Model,
    Sam2PromptEncoderConfig,
    Sam2VisionConfig,
    SwinConfig,
)

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.hf_models import GroundingDinoDetector, Sam2Segmenter
from visograsp_bt.perception.hf_postprocess import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    assign_boxes,
    best_masks,
    boxes_to_model_frame,
    clip_box,
    cxcywh_to_xyxy_px,
    detector_phrases,
    detector_prompt,
    normalised_pixels,
    phrase_token_spans,
    resized_hw_shortest_edge,
)
from visograsp_bt.perception.interfaces import Detection2D, ObjectDescription

CLS_ID, SEP_ID, PERIOD_ID = 101, 102, 1012  # Grounding DINO hard-codes BERT's ids of these tokens
WORDS = ["red", "striped", "pringles", "can", "white", "bowl", "mug", "blue"]
IMAGE_HW = (60, 90)
SAM2_INPUT_PX = 128
DESCRIPTIONS = [
    ObjectDescription("pringles can", "red", "striped"),
    ObjectDescription("bowl", "white"),
    ObjectDescription("mug", "blue"),
]


def write_bert_vocab(path: Path) -> Path:
    """A tiny WordPiece vocabulary whose special tokens sit at BERT's ids."""
    vocab = ["[PAD]"] + [f"[unused{i}]" for i in range(1, 100)] + ["[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    vocab += [f"[unused{i}]" for i in range(100, 100 + PERIOD_ID - len(vocab))]
    vocab += [".", "?", *WORDS]
    assert vocab.index("[CLS]") == CLS_ID and vocab.index(".") == PERIOD_ID
    path.write_text("\n".join(vocab) + "\n")
    return path


@pytest.fixture(scope="module")
def grounding_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("grounding_dino")
    swin = SwinConfig(
        window_size=7,
        embed_dim=8,
        depths=[1, 1, 1, 1],
        num_heads=[1, 1, 1, 1],
        image_size=96,
        out_features=["stage2", "stage3", "stage4"],
        out_indices=[2, 3, 4],
    )
    text = {
        "hidden_size": 8,
        "num_hidden_layers": 1,
        "num_attention_heads": 2,
        "intermediate_size": 8,
        "max_position_embeddings": 32,
        "model_type": "bert",
    }
    # decoder_layers >= 2: transformers ties bbox_embed.0 to the later layers' heads
    config = GroundingDinoConfig(
        d_model=32,
        encoder_layers=1,
        decoder_layers=2,
        encoder_attention_heads=4,
        decoder_attention_heads=4,
        encoder_ffn_dim=8,
        decoder_ffn_dim=8,
        num_queries=10,
        encoder_n_points=2,
        decoder_n_points=2,
        backbone_config=swin,
        text_config=text,
        max_text_len=32,
    )
    torch.manual_seed(0)
    GroundingDinoForObjectDetection(config).save_pretrained(directory)
    BertTokenizer(str(write_bert_vocab(directory / "vocab_src.txt"))).save_pretrained(directory)
    return directory


@pytest.fixture(scope="module")
def sam2_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("sam2")
    backbone = Sam2HieraDetConfig(
        hidden_size=12,
        image_size=SAM2_INPUT_PX,
        blocks_per_stage=[1, 2, 7, 2],
        embed_dim_per_stage=[12, 24, 48, 96],
    )
    vision = Sam2VisionConfig(
        backbone_config=backbone,
        backbone_channel_list=[96, 48, 24, 12],
        backbone_feature_sizes=[[32, 32], [16, 16], [8, 8]],
        fpn_hidden_size=32,
    )
    config = Sam2Config(
        vision_config=vision,
        prompt_encoder_config=Sam2PromptEncoderConfig(
            image_size=SAM2_INPUT_PX, patch_size=16, mask_input_channels=8, hidden_size=32
        ),
        mask_decoder_config=Sam2MaskDecoderConfig(
            hidden_size=32, mlp_dim=64, num_attention_heads=4, iou_head_hidden_dim=32
        ),
    )
    torch.manual_seed(0)
    Sam2Model(config).save_pretrained(directory)
    return directory


def random_image() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (*IMAGE_HW, 3), dtype=np.uint8)


# --- post-processing on hand-made tensors ---------------------------------------------------------------


def test_prompt_is_lower_case_and_period_separated() -> None:
    phrases = detector_phrases(
        [ObjectDescription("Pringles Can", "Red", "striped"), ObjectDescription("St. John's bowl?")]
    )
    assert phrases == ["red striped pringles can", "st john's bowl"]
    assert detector_prompt(phrases) == "red striped pringles can. st john's bowl."


def test_phrase_spans_skip_specials_and_truncated_phrases() -> None:
    ids = [CLS_ID, 2001, 2002, PERIOD_ID, 2003, PERIOD_ID, SEP_ID]
    assert phrase_token_spans(ids, separator_id=PERIOD_ID, special_ids=[CLS_ID, SEP_ID, 0]) == [
        (1, 3),
        (4, 5),
    ]
    truncated = [CLS_ID, 2001, PERIOD_ID, 2003, 2004, SEP_ID]
    assert phrase_token_spans(truncated, separator_id=PERIOD_ID, special_ids=[CLS_ID, SEP_ID]) == [(1, 2)]


def test_cxcywh_normalised_to_pixel_xyxy_clipped() -> None:
    boxes = torch.tensor([[0.5, 0.5, 0.5, 0.5], [0.95, 0.1, 0.2, 0.4]])
    xyxy = cxcywh_to_xyxy_px(boxes, (100, 200))  # H=100, W=200: x scales by 200, y by 100
    torch.testing.assert_close(xyxy[0], torch.tensor([50.0, 25.0, 150.0, 75.0]))
    torch.testing.assert_close(xyxy[1], torch.tensor([170.0, 0.0, 200.0, 30.0]))


def hand_made_logits(scores: list[list[float]]) -> torch.Tensor:
    probs = torch.tensor(scores).clamp(1e-6, 1 - 1e-6)
    return torch.logit(probs)


def test_assign_boxes_one_box_per_phrase_by_score() -> None:
    # tokens: 0 [CLS] | 1-2 phrase 0 | 3 "." | 4-5 phrase 1 | 6 "." | 7 [SEP]
    spans = [(1, 3), (4, 6)]
    logits = hand_made_logits(
        [
            [0.0, 0.1, 0.0, 0.0, 0.9, 0.2, 0.0, 0.0],  # query 0: phrase 1 (0.9)
            [0.0, 0.3, 0.8, 0.0, 0.1, 0.0, 0.0, 0.0],  # query 1: phrase 0 (0.8)
            [0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # query 2: phrase 0, weaker (0.6)
            [0.0, 0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0],  # query 3: below the box threshold
            [0.0, 0.99, 0.0, 0.0, 0.99, 0.0, 0.0, 0.0],  # query 4: strongest, but a degenerate box
        ]
    )
    boxes = torch.tensor(
        [
            [0.25, 0.25, 0.2, 0.2],
            [0.75, 0.5, 0.1, 0.4],
            [0.5, 0.5, 0.9, 0.9],
            [0.5, 0.5, 0.5, 0.5],
            [0.5, 0.5, 0.001, 0.5],
        ]
    )
    result = assign_boxes(
        logits, boxes, spans, (100, 200), box_threshold=0.35, text_threshold=0.25, min_box_side_px=2.0
    )
    assert [r.phrase_index for r in result] == [0, 1]
    assert result[0].box_xyxy == pytest.approx((140.0, 30.0, 160.0, 70.0))
    assert result[0].score == pytest.approx(0.8, abs=1e-5)
    assert result[1].box_xyxy == pytest.approx((30.0, 15.0, 70.0, 35.0))
    strict = assign_boxes(
        logits, boxes, spans, (100, 200), box_threshold=0.85, text_threshold=0.25, min_box_side_px=2.0
    )
    assert [r.phrase_index for r in strict] == [1]


def test_identical_phrases_get_different_boxes() -> None:
    spans = [(1, 2), (3, 4)]
    logits = hand_made_logits([[0.0, 0.9, 0.0, 0.9, 0.0], [0.0, 0.7, 0.0, 0.7, 0.0]])
    boxes = torch.tensor([[0.2, 0.5, 0.2, 0.2], [0.7, 0.5, 0.2, 0.2]])
    result = assign_boxes(
        logits, boxes, spans, (50, 50), box_threshold=0.3, text_threshold=0.3, min_box_side_px=1.0
    )
    assert len(result) == 2 and result[0].box_xyxy != result[1].box_xyxy


def test_best_mask_by_iou_upsampled_to_image() -> None:
    low_res = torch.full((2, 3, 4, 4), -5.0)
    low_res[0, 2, :, :2] = 5.0  # box 0, candidate 2: left half
    low_res[0, 0] = 5.0  # box 0, candidate 0: everything (lower predicted IoU)
    low_res[1, 1, :2, :] = 5.0  # box 1, candidate 1: top half
    iou = torch.tensor([[0.3, 0.1, 0.9], [0.2, 0.8, 0.1]])
    masks, chosen_iou = best_masks(low_res, iou, (8, 12), mask_threshold=0.0)
    assert masks.shape == (2, 8, 12) and masks.dtype == bool
    assert masks[0, :, :6].all() and not masks[0, :, 6:].any()
    assert masks[1, :4, :].all() and not masks[1, 4:, :].any()
    np.testing.assert_allclose(chosen_iou, [0.9, 0.8], rtol=1e-6)


def test_boxes_into_the_square_model_frame() -> None:
    boxes = boxes_to_model_frame(
        torch.tensor([[0.0, 0.0, 200.0, 100.0], [50.0, 25.0, 100.0, 50.0]]), (100, 200), 64
    )
    torch.testing.assert_close(boxes, torch.tensor([[0.0, 0.0, 64.0, 64.0], [16.0, 16.0, 32.0, 32.0]]))


def test_resize_and_normalisation() -> None:
    assert resized_hw_shortest_edge((480, 640), shortest_px=800, longest_px=1333) == (800, 1066)
    assert resized_hw_shortest_edge((100, 1000), shortest_px=800, longest_px=1333) == (133, 1330)
    white = np.full((4, 6, 3), 255, np.uint8)
    pixels = normalised_pixels(white, (8, 12))
    assert pixels.shape == (1, 3, 8, 12)
    expected = (1.0 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)
    np.testing.assert_allclose(pixels[0, :, 3, 5].numpy(), expected, rtol=1e-5)
    with pytest.raises(ValueError, match="uint8"):
        normalised_pixels(np.zeros((4, 6), np.uint8), (8, 12))


def test_clip_box() -> None:
    assert clip_box((-10.0, 5.0, 50.0, 200.0), (60, 90), min_side_px=2.0) == (0.0, 5.0, 50.0, 60.0)
    assert clip_box((100.0, 5.0, 120.0, 30.0), (60, 90), min_side_px=2.0) is None  # right of the image
    assert clip_box((10.0, 5.0, 11.0, 30.0), (60, 90), min_side_px=2.0) is None  # 1 px wide
    assert clip_box((float("nan"), 5.0, 20.0, 30.0), (60, 90), min_side_px=2.0) is None


# --- tiny random models end to end ----------------------------------------------------------------------


def test_grounding_dino_end_to_end(grounding_dir: Path) -> None:
    detector = GroundingDinoDetector(
        str(grounding_dir),
        box_threshold=0.0,
        text_threshold=0.0,
        shortest_edge_px=64,
        longest_edge_px=96,
        min_box_side_px=0.0,
    )
    detections = detector.detect(random_image(), DESCRIPTIONS)
    # Expect: zero thresholds and 10 queries -> every description gets exactly one box
    assert [d.description for d in detections] == DESCRIPTIONS
    for detection in detections:
        x0, y0, x1, y1 = detection.box_xyxy
        assert 0.0 <= x0 <= x1 <= IMAGE_HW[1] and 0.0 <= y0 <= y1 <= IMAGE_HW[0]
        assert 0.0 <= detection.score <= 1.0
    assert detector.detect(random_image(), []) == []
    many = [ObjectDescription(word, "red") for word in WORDS * 3]  # 24 phrases > max_text_len tokens
    truncated = detector.detect(random_image(), many)
    # Expect: the phrases that fit the 32-token prompt get boxes (a prefix), the rest are left out
    assert 0 < len(truncated) < len(many)
    assert [d.description for d in truncated] == many[: len(truncated)]
    detector.box_threshold = 1.0
    assert detector.detect(random_image(), DESCRIPTIONS) == []


def test_sam2_end_to_end(sam2_dir: Path) -> None:
    segmenter = Sam2Segmenter(str(sam2_dir), mask_threshold=float("-inf"))
    description = DESCRIPTIONS[0]
    detections = [
        Detection2D((10.0, 5.0, 50.0, 40.0), 0.9, description),
        Detection2D((-20.0, 10.0, 200.0, 30.0), 0.8, description),  # overhangs: clipped
        Detection2D((95.0, 5.0, 120.0, 30.0), 0.7, description),  # outside the image
        Detection2D((10.0, 5.0, 10.5, 30.0), 0.6, description),  # degenerate
    ]
    masks = segmenter.segment(random_image(), detections)
    assert len(masks) == 2 and len(segmenter.dropped) == 2
    assert all(m.mask.shape == IMAGE_HW and m.mask.dtype == bool for m in masks)
    assert masks[1].detection.box_xyxy == (0.0, 10.0, 90.0, 30.0)
    assert all("degenerate" in reason for _, reason in segmenter.dropped)
    segmenter.mask_threshold = float("inf")
    assert segmenter.segment(random_image(), detections[:1]) == []
    assert segmenter.dropped[0][1] == "empty mask"


def test_missing_model_dir_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_model"
    with pytest.raises(UserInputError, match="no_such_model"):
        GroundingDinoDetector(str(missing))
    with pytest.raises(UserInputError, match="no config.json"):
        Sam2Segmenter(str(tmp_path))


def test_unusable_device_is_a_user_error(sam2_dir: Path) -> None:
    with pytest.raises(UserInputError, match="cuda:99"):
        Sam2Segmenter(str(sam2_dir), device="cuda:99")
    with pytest.raises(UserInputError, match="not a torch device"):
        GroundingDinoDetector(str(sam2_dir), device="gpu")
