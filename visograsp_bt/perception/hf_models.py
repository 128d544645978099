"""Grounding DINO detector and SAM2 segmenter through Hugging Face ``transformers`` (paper §IV-B1).

Both load ONLY from a local directory (``local_files_only=True``): nothing is downloaded at run time.
``transformers`` is an optional dependency (``pip install 'visograsp-bt[models]'``); it is imported when
an adapter is built. The image processors of transformers are not used (SAM2's needs torchvision):
pre- and post-processing live in :mod:`visograsp_bt.perception.hf_postprocess`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.hf_postprocess import (
    PHRASE_SEPARATOR,
    assign_boxes,
    best_masks,
    boxes_to_model_frame,
    clip_box,
    detector_phrases,
    detector_prompt,
    normalised_pixels,
    phrase_token_spans,
    resized_hw_shortest_edge,
)
from visograsp_bt.perception.interfaces import Detection2D, InstanceMask, ObjectDescription

DEFAULT_BOX_THRESHOLD = 0.35
"""Grounding DINO box confidence threshold (the authors' demo value)."""

DEFAULT_TEXT_THRESHOLD = 0.25
"""Grounding DINO phrase confidence threshold (the authors' demo value)."""

GROUNDING_SHORTEST_EDGE_PX = 800
"""Grounding DINO's training resize: shortest side (its preprocessor_config.json)."""

GROUNDING_LONGEST_EDGE_PX = 1333
"""Grounding DINO's training resize: cap on the longest side."""

MIN_BOX_SIDE_PX = 2.0
"""Boxes thinner than this after clipping to the image are degenerate and dropped."""


def _transformers() -> ModuleType:
    try:
        import transformers
    except ImportError as error:
        raise UserInputError(
            "the Grounding DINO / SAM2 backends need the optional dependency 'transformers' "
            "(pip install 'visograsp-bt[models]')"
        ) from error
    return transformers


def _checked_dir(model_dir: str, what: str) -> str:
    path = Path(model_dir).expanduser()
    if not path.is_dir():
        raise UserInputError(
            f"{what} model_dir {model_dir!r}: no such directory (models load only from a local folder; "
            "download the checkpoint beforehand, e.g. `huggingface-cli download <repo> --local-dir <dir>`)"
        )
    if not (path / "config.json").is_file():
        raise UserInputError(
            f"{what} model_dir {model_dir!r}: no config.json in it (not a transformers checkpoint)"
        )
    return str(path)


def _checked_device(device: str, what: str) -> torch.device:
    try:
        parsed = torch.device(device)
    except RuntimeError as error:
        raise UserInputError(f"{what} device {device!r}: not a torch device ({error})") from error
    if parsed.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if (parsed.index or 0) >= count:
            raise UserInputError(f"{what} device {device!r}: this machine has {count} CUDA device(s)")
    return parsed


def _load(loader: Any, model_dir: str, what: str) -> Any:
    try:
        return loader.from_pretrained(model_dir, local_files_only=True)
    except (OSError, ValueError, KeyError) as error:
        raise UserInputError(f"{what} model_dir {model_dir!r}: cannot load ({error})") from error


class GroundingDinoDetector:
    """Open-vocabulary detector: the VLM's descriptions as one period-separated text prompt."""

    def __init__(
        self,
        model_dir: str,
        *,
        box_threshold: float = DEFAULT_BOX_THRESHOLD,
        text_threshold: float = DEFAULT_TEXT_THRESHOLD,
        device: str = "cpu",
        shortest_edge_px: int = GROUNDING_SHORTEST_EDGE_PX,
        longest_edge_px: int = GROUNDING_LONGEST_EDGE_PX,
        min_box_side_px: float = MIN_BOX_SIDE_PX,
    ) -> None:
        """Load model and tokenizer from ``model_dir``.

        Args:
            model_dir: local folder holding config.json, the weights and the (BERT) tokenizer files.
            box_threshold: minimum box confidence.
            text_threshold: minimum confidence of the phrase a box is assigned to.
            device: torch device ("cpu", "cuda", "cuda:1").
            shortest_edge_px: resize target of the shorter image side.
            longest_edge_px: cap on the longer image side after resizing.
            min_box_side_px: boxes thinner than this after clipping are dropped.

        Raises:
            UserInputError: bad device, missing folder, missing config.json, unloadable checkpoint, no
                transformers.

        """
        self._device = _checked_device(device, "Grounding DINO")
        transformers = _transformers()
        directory = _checked_dir(model_dir, "Grounding DINO")
        self._model = _load(transformers.AutoModelForZeroShotObjectDetection, directory, "Grounding DINO")
        self._model.to(self._device).eval()
        self._tokenizer = _load(transformers.AutoTokenizer, directory, "Grounding DINO tokenizer")
        self._separator_id = int(self._tokenizer.convert_tokens_to_ids(PHRASE_SEPARATOR))
        self._special_ids = tuple(int(i) for i in self._tokenizer.all_special_ids)
        self._max_text_len = int(self._model.config.max_text_len)
        self.box_threshold = box_threshold
        self.text_threshold = text_threshold
        self.shortest_edge_px = shortest_edge_px
        self.longest_edge_px = longest_edge_px
        self.min_box_side_px = min_box_side_px

    def detect(
        self, image: NDArray[np.uint8], descriptions: Sequence[ObjectDescription]
    ) -> list[Detection2D]:
        """Boxes for the described objects, at most one per description, in pixel xyxy of ``image``.

        Args:
            image: (H, W, 3) uint8 RGB.
            descriptions: the VLM's list L (Eq. 1); each becomes one phrase of the prompt.

        Returns:
            Detections in description order (descriptions without a confident box are absent).

        """
        phrases = detector_phrases(descriptions)
        kept = [i for i, phrase in enumerate(phrases) if phrase]
        if not kept:
            return []
        encoded = self._tokenizer(
            detector_prompt([phrases[i] for i in kept]),
            return_tensors="pt",
            truncation=True,
            max_length=self._max_text_len,
        )
        spans = phrase_token_spans(
            encoded["input_ids"][0].tolist(), separator_id=self._separator_id, special_ids=self._special_ids
        )
        image_hw = (int(image.shape[0]), int(image.shape[1]))
        resized = resized_hw_shortest_edge(
            image_hw, shortest_px=self.shortest_edge_px, longest_px=self.longest_edge_px
        )
        pixel_values = normalised_pixels(image, resized).to(self._device)
        text_inputs = {
            key: value.to(self._device)
            for key, value in encoded.items()
            if key in ("input_ids", "attention_mask", "token_type_ids")
        }
        with torch.inference_mode():
            outputs = self._model(
                pixel_values=pixel_values,
                pixel_mask=torch.ones((1, *resized), dtype=torch.long, device=self._device),
                **text_inputs,
            )
        boxes = assign_boxes(
            outputs.logits[0].cpu(),
            outputs.pred_boxes[0].cpu(),
            spans,
            image_hw,
            box_threshold=self.box_threshold,
            text_threshold=self.text_threshold,
            min_box_side_px=self.min_box_side_px,
        )
        return [Detection2D(box.box_xyxy, box.score, descriptions[kept[box.phrase_index]]) for box in boxes]


class Sam2Segmenter:
    """Box-prompted segmenter: one mask per detection at the image's resolution."""

    def __init__(
        self,
        model_dir: str,
        *,
        device: str = "cpu",
        mask_threshold: float = 0.0,
        min_mask_px: int = 1,
        min_box_side_px: float = MIN_BOX_SIDE_PX,
    ) -> None:
        """Load the SAM2 image model from ``model_dir``.

        Args:
            model_dir: local folder holding config.json and the weights of a ``Sam2Model`` checkpoint.
            device: torch device.
            mask_threshold: logit threshold of a foreground pixel (SAM's 0.0).
            min_mask_px: masks with fewer pixels are dropped as empty.
            min_box_side_px: prompt boxes thinner than this after clipping are dropped as degenerate.

        Raises:
            UserInputError: bad device, missing folder, missing config.json, unloadable checkpoint, no
                transformers.

        """
        self._device = _checked_device(device, "SAM2")
        transformers = _transformers()
        directory = _checked_dir(model_dir, "SAM2")
        self._model = _load(transformers.Sam2Model, directory, "SAM2")
        self._model.to(self._device).eval()
        size = self._model.config.vision_config.backbone_config.image_size
        self._input_px = int(size[0] if isinstance(size, list | tuple) else size)
        self.mask_threshold = mask_threshold
        self.min_mask_px = min_mask_px
        self.min_box_side_px = min_box_side_px
        self.dropped: list[tuple[Detection2D, str]] = []
        """Detections of the last :meth:`segment` call that got no mask, with the reason."""

    def segment(self, image: NDArray[np.uint8], detections: Sequence[Detection2D]) -> list[InstanceMask]:
        """One (H, W) mask per detection; degenerate boxes and empty masks are dropped (see :attr:`dropped`).

        Args:
            image: (H, W, 3) uint8 RGB.
            detections: pixel boxes of ``image`` (clipped to it here).

        Returns:
            Instance masks in detection order, each with its detection's box clipped to the image.

        """
        self.dropped = []
        image_hw = (int(image.shape[0]), int(image.shape[1]))
        prompts: list[Detection2D] = []
        for detection in detections:
            box = clip_box(detection.box_xyxy, image_hw, min_side_px=self.min_box_side_px)
            if box is None:
                self.dropped.append((detection, f"degenerate or out-of-image box {detection.box_xyxy}"))
            else:
                prompts.append(replace(detection, box_xyxy=box))
        if not prompts:
            return []
        pixel_values = normalised_pixels(image, (self._input_px, self._input_px)).to(self._device)
        boxes = boxes_to_model_frame(torch.tensor([d.box_xyxy for d in prompts]), image_hw, self._input_px)
        with torch.inference_mode():
            outputs = self._model(
                pixel_values=pixel_values, input_boxes=boxes[None].to(self._device), multimask_output=True
            )
        masks, _ = best_masks(
            outputs.pred_masks[0].cpu(),
            outputs.iou_scores[0].cpu(),
            image_hw,
            mask_threshold=self.mask_threshold,
        )
        result = []
        for detection, mask in zip(prompts, masks, strict=True):
            if int(mask.sum()) < self.min_mask_px:
                self.dropped.append((detection, "empty mask"))
            else:
                result.append(InstanceMask(detection, mask))
        return result
