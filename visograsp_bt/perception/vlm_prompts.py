"""Prompts of the three AMOV3D questions (paper §IV-B) and the VICL few-shot examples.

The occluder question uses Visual-In-Context Learning: bundled text examples always, plus optional image
examples loaded from a directory, and Mixture-of-Reasoning-Experts structured prompting (spatial,
material, geometric experts each vote; the client counts the votes).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.interfaces import KnownObject
from visograsp_bt.perception.labels import label_similarity
from visograsp_bt.perception.vlm_answers import OccluderExperts

DESCRIBE_SYSTEM = (
    "You are the perception module of a robot that must grasp a target object on a cluttered table. "
    "Answer with one JSON object only, no prose."
)

REASON_SYSTEM = (
    "You are the occlusion-reasoning module of a robot that must grasp a target object on a cluttered table. "
    "The target is NOT visible now: some visible object hides it (covers it, contains it, or stands in "
    "front of it). Three experts reason independently:\n"
    "- spatial: where the target was last seen or could fit, what lies on or in front of what (an object "
    "whose seen_bottom_z_m is well above the table with nothing below it rests on something unseen);\n"
    "- material: opaque vs transparent, containers that can hold it, soft covers;\n"
    "- geometric: sizes and heights - only an object taller/larger than the target can hide it.\n"
    "Each expert names exactly one candidate label, spelled exactly as given (or null if none can hide it), "
    "with a one-sentence reason. Do not add a final answer. Answer with one JSON object only."
)

REMOVAL_SYSTEM = (
    "You are the planning module of a robot that must grasp a target object on a cluttered table and may "
    "first remove objects that hide or block it. Answer with one JSON object only, no prose."
)

TEXT_EXAMPLES: tuple[tuple[str, str, dict[str, Any]], ...] = (
    (
        "tennis ball",
        '[{"label": "bowl", "color": "white", "extent_m": [0.16, 0.16, 0.07], "top_z_m": 0.07, '
        '"is_container": true, "note": "upside down"}, {"label": "mug", "color": "blue", '
        '"extent_m": [0.09, 0.09, 0.10], "top_z_m": 0.10, "is_container": true}, {"label": "sponge", '
        '"color": "yellow", "extent_m": [0.10, 0.07, 0.03], "top_z_m": 0.03, "is_container": false}]',
        {
            "spatial": {
                "label": "bowl",
                "reason": "An upside-down bowl covers the table where the ball could lie.",
            },
            "material": {"label": "bowl", "reason": "The opaque bowl can enclose the ball completely."},
            "geometric": {
                "label": "mug",
                "reason": "The mug is tall and wide enough to hide a ball behind it.",
            },
        },
    ),
    (
        "banana",
        '[{"label": "cereal box", "color": "red", "extent_m": [0.20, 0.07, 0.28], "top_z_m": 0.28, '
        '"is_container": false}, {"label": "apple", "color": "green", "extent_m": [0.07, 0.07, 0.07], '
        '"top_z_m": 0.07, "is_container": false}]',
        {
            "spatial": {
                "label": "cereal box",
                "reason": "The box stands between the camera and the free space.",
            },
            "material": {
                "label": "cereal box",
                "reason": "The cardboard box is opaque; the apple is too small.",
            },
            "geometric": {
                "label": "cereal box",
                "reason": "Only the box is longer and taller than a banana.",
            },
        },
    ),
)
"""Bundled VICL examples: (target, candidate objects as JSON, expert answers)."""

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class ImageExample:
    """One VICL image example: the image, the question's target and candidates, the expected answer."""

    image: NDArray[np.uint8]
    target: str
    objects_json: str
    answer: dict[str, Any]


def image_data_url(image: NDArray[np.uint8], *, max_side_px: int) -> str:
    """An RGB image as a base64 PNG data URL, downscaled so its longer side is at most ``max_side_px``.

    Args:
        image: (H, W, 3) uint8 RGB image.
        max_side_px: longest side sent to the model.

    Returns:
        ``data:image/png;base64,...``.

    Raises:
        ValueError: when the array is not an (H, W, 3) uint8 image.

    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) == 0:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    scale = max_side_px / max(image.shape[:2])
    if scale < 1.0:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ValueError("PNG encoding of the image failed")
    return "data:image/png;base64," + base64.b64encode(png.tobytes()).decode("ascii")


def objects_json(objects: Sequence[KnownObject]) -> str:
    """The candidates as compact JSON (perceived values only, rounded to millimetres)."""
    rows = [
        {
            "label": o.label,
            "color": o.color,
            "center_m": [round(v, 3) for v in o.center_world],
            "extent_m": [round(v, 3) for v in o.extent_m],
            "top_z_m": round(o.top_z_m, 3),
            "visible_px": o.visible_px,
            "is_container": o.is_container,
            **({} if o.seen_bottom_z_m is None else {"seen_bottom_z_m": round(o.seen_bottom_z_m, 3)}),
        }
        for o in objects
    ]
    return json.dumps(rows)


def split_known_target(
    target: str, objects: Sequence[KnownObject], *, target_match: float
) -> tuple[KnownObject | None, list[KnownObject]]:
    """The object of O' that is the target (seen earlier, hidden now), and the other objects (candidates).

    Args:
        target: the prompt-specified target.
        objects: O' as perceived.
        target_match: label similarity (of "colour label" to the target) from which an object is the target.

    Returns:
        (the known target or None, the candidates in the given order).

    """
    scored = [(label_similarity(target, f"{o.color} {o.label}"), i) for i, o in enumerate(objects)]
    score, index = max(scored, default=(0.0, -1))
    known = objects[index] if score >= target_match else None
    return known, [o for o in objects if o is not known]


def target_text(target: str, known: KnownObject | None) -> str:
    """How the questions name the target, with its last perceived box when it was seen before."""
    if known is None:
        return f"Target: {target!r} (not seen so far)."
    return f"Target: {target!r}, seen earlier, hidden now; last perceived as {objects_json([known])}."


def describe_question(target: str) -> str:
    """User text of the describe question (Eq. 1: label, colour, pattern, spatial relation)."""
    return (
        f"The robot's target is: {target!r}. List every object you can see on the table as "
        '{"objects": [{"label", "color", "pattern", "relation"}]}: label = short object name, '
        "color = dominant colour, pattern = texture or print ('plain' if none), relation = spatial relation "
        "to one neighbour. If the target is visible, list it FIRST."
    )


def occluder_question(target_line: str, candidates_json: str) -> str:
    """User text of the occluder question (VICL + MoRE); ``target_line`` from :func:`target_text`."""
    return (
        f"{target_line} Candidate objects (perceived): {candidates_json}. "
        'Answer as {"spatial": {"label", "reason"}, "material": {"label", "reason"}, '
        '"geometric": {"label", "reason"}}.'
    )


def removal_question(target_line: str, candidates_json: str) -> str:
    """User text of the removal-order question; ``target_line`` from :func:`target_text`."""
    return (
        f"{target_line} Candidate objects (perceived): {candidates_json}. In which order should the "
        "robot remove candidates to reach the target? Rank every candidate that could be in the way, the "
        "most important first, so the robot can go on with the next one when one cannot be grasped. "
        'Answer as {"order": [candidate labels, first to remove first], "reason": "one sentence"}.'
    )


def text_example_messages() -> list[dict[str, Any]]:
    """The bundled VICL examples as alternating user/assistant turns."""
    messages: list[dict[str, Any]] = []
    for target, candidates, answer in TEXT_EXAMPLES:
        messages.append({"role": "user", "content": occluder_question(target_text(target, None), candidates)})
        messages.append({"role": "assistant", "content": json.dumps(answer)})
    return messages


def image_example_messages(examples: Sequence[ImageExample], *, max_side_px: int) -> list[dict[str, Any]]:
    """The VICL image examples as user (text + image) / assistant turns."""
    messages: list[dict[str, Any]] = []
    for example in examples:
        url = image_data_url(example.image, max_side_px=max_side_px)
        question = occluder_question(target_text(example.target, None), example.objects_json)
        messages.append(user_message(question, url))
        messages.append({"role": "assistant", "content": json.dumps(example.answer)})
    return messages


def user_message(text: str, data_url: str) -> dict[str, Any]:
    """An OpenAI-style user turn with one text part and one image part."""
    return {
        "role": "user",
        "content": [{"type": "text", "text": text}, {"type": "image_url", "image_url": {"url": data_url}}],
    }


def _example_field(data: dict[str, Any], name: str, path: Path) -> Any:
    if name not in data:
        raise UserInputError(f"{path}: VICL example lacks the field {name!r}")
    return data[name]


def load_image_examples(directory: str) -> tuple[ImageExample, ...]:
    """VICL image examples: every ``*.json`` of ``directory``, sorted by name.

    Each file holds ``{"image": "<file next to it>", "target": str, "objects": [...], "answer":
    {"spatial": {"label", "reason"}, "material": {...}, "geometric": {...}}}``.

    Args:
        directory: the examples folder.

    Returns:
        The examples in file-name order.

    Raises:
        UserInputError: missing folder, unreadable image, missing field or invalid answer (names the file).

    """
    folder = Path(directory)
    if not folder.is_dir():
        raise UserInputError(f"few_shot_dir {directory!r}: no such directory")
    examples = []
    for path in sorted(folder.glob("*.json")):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise UserInputError(f"{path}: not a readable JSON file ({error})") from error
        if not isinstance(data, dict):
            raise UserInputError(f"{path}: expected a JSON object")
        image_path = path.parent / str(_example_field(data, "image", path))
        bgr = (
            cv2.imread(str(image_path), cv2.IMREAD_COLOR)
            if image_path.suffix.lower() in IMAGE_SUFFIXES
            else None
        )
        if bgr is None:
            raise UserInputError(f"{path}: field 'image': cannot read {image_path} as a PNG/JPEG image")
        answer = _example_field(data, "answer", path)
        try:
            OccluderExperts.model_validate(answer)
        except ValidationError as error:
            raise UserInputError(f"{path}: field 'answer' is not a valid expert answer ({error})") from error
        examples.append(
            ImageExample(
                image=np.ascontiguousarray(bgr[:, :, ::-1]),
                target=str(_example_field(data, "target", path)),
                objects_json=json.dumps(_example_field(data, "objects", path)),
                answer=answer,
            )
        )
    return tuple(examples)
