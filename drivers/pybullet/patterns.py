"""Surface patterns (striped, dotted, checkered) as textures, so a camera sees what the metadata says.

PyBullet multiplies a texture with the body's colour: the textures are white with darker marks, so an
object keeps its colour and shows the pattern in a darker shade of it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb
from numpy.typing import NDArray


@dataclass(frozen=True)
class PatternSettings:
    """Look of the pattern textures.

    Attributes:
        size_px: side of the square texture image.
        cells: pattern periods across the texture (stripes, dot rows, checker squares).
        mark_gray: brightness of the marks in 0..1 (the texture multiplies the colour).
    """

    size_px: int = 64
    cells: int = 4
    mark_gray: float = 0.35


def pattern_image(pattern: str, settings: PatternSettings) -> NDArray[np.uint8]:
    """The (size, size, 3) texture of a pattern; "plain" is all white.

    Args:
        pattern: plain, striped, dotted or checkered.
        settings: texture look.

    Returns:
        The uint8 RGB image.
    """
    n, cells = settings.size_px, settings.cells
    period = n // cells
    v, u = np.mgrid[0:n, 0:n]
    if pattern == "striped":
        marks = (u % period) < period // 2
    elif pattern == "checkered":
        marks = ((u // period) + (v // period)) % 2 == 0
    elif pattern == "dotted":
        du, dv = (u % period) - period / 2.0, (v % period) - period / 2.0
        marks = du**2 + dv**2 < (period / 4.0) ** 2
    else:
        marks = np.zeros((n, n), dtype=bool)
    img = np.full((n, n, 3), 255, dtype=np.uint8)
    img[marks] = int(round(255 * settings.mark_gray))
    return img


def apply_pattern(
    client_id: int,
    body_id: int,
    pattern: str,
    rgb: tuple[float, float, float],
    *,
    settings: PatternSettings | None = None,
) -> None:
    """Put the pattern's texture on every visual shape of a body (nothing for "plain").

    Args:
        client_id: PyBullet physics client.
        body_id: the object body.
        pattern: the scene file's pattern.
        rgb: the body colour (re-applied: a texture change resets it otherwise).
        settings: texture look.
    """
    if pattern == "plain":
        return
    settings = settings or PatternSettings()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{pattern}.png"
        cv2.imwrite(str(path), pattern_image(pattern, settings))
        texture = pb.loadTexture(str(path), physicsClientId=client_id)
    shapes = pb.getVisualShapeData(body_id, physicsClientId=client_id)
    for index in range(len(shapes)):
        pb.changeVisualShape(
            body_id,
            -1,
            shapeIndex=index,
            textureUniqueId=texture,
            rgbaColor=[*rgb, 1.0],
            physicsClientId=client_id,
        )
