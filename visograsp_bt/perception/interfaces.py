"""Interfaces of AMOV3D's model backends (paper §IV-B): VLM, open-vocabulary detector, segmenter.

Each has a simulated stand-in (embedded default), a model-free geometric variant where that makes
sense, and a real foundation-model backend; all are chosen by configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.types import RGBDFrame


@dataclass(frozen=True)
class ObjectDescription:
    """One entry of L = {(l_i, A_c, A_p, A_s)} (paper Eq. 1)."""

    label: str
    color: str = "unknown"
    pattern: str = "plain"
    relation: str = ""

    def prompt(self) -> str:
        """Text prompt for the open-vocabulary detector, e.g. "red striped cup"."""
        words = [
            self.color if self.color not in ("", "unknown") else "",
            self.pattern if self.pattern not in ("", "plain") else "",
            self.label,
        ]
        return " ".join(w for w in words if w)


@dataclass(frozen=True)
class Detection2D:
    """A detector box in pixel coordinates, with the description that prompted it.

    Attributes:
        box_xyxy: (x0, y0, x1, y1) in pixels, x right, y down, inside the image.
        score: detector confidence in [0, 1].
        description: the prompt entry this box answers.
    """

    box_xyxy: tuple[float, float, float, float]
    score: float
    description: ObjectDescription


@dataclass(frozen=True)
class InstanceMask:
    """A segmented instance: a detection and its (H, W) boolean mask."""

    detection: Detection2D
    mask: NDArray[np.bool_]


@dataclass(frozen=True)
class OccluderAnswer:
    """Answer to "which visible object most likely hides the target?" (VICL + MoRE, §IV-B3).

    Attributes:
        occluder_label: the chosen label (one of the candidates), or None when nobody knows.
        votes: label -> number of reasoning experts that voted for it.
        rationale: expert name -> short reason, for logs.
        source: which backend answered ("simulated", "http:<model>", "fallback: <why>").
    """

    occluder_label: str | None
    votes: dict[str, int] = field(default_factory=dict)
    rationale: dict[str, str] = field(default_factory=dict)
    source: str = ""


@dataclass(frozen=True)
class RemovalOrder:
    """Answer to "in which order should these be removed to reach the target?"."""

    labels: tuple[str, ...]
    rationale: str = ""
    source: str = ""


@dataclass(frozen=True)
class KnownObject:
    """What the VLM is told about an object of O' when reasoning (no ground truth: only perception).

    Attributes:
        label: the object's label in O'.
        color: colour attribute.
        center_world: estimated box centre (m).
        extent_m: estimated box side lengths (m).
        top_z_m: estimated highest point (m).
        visible_px: pixels of the object in the current image (0 if not in view now).
        is_container: whether its label/shape suggests an open container (cup, bowl, box ...).
        seen_bottom_z_m: lowest point seen of the object (m), before the box was extended down to its
            support; None when unknown. Well above the table with nothing known below, the object rests
            on something unseen.
    """

    label: str
    color: str
    center_world: tuple[float, float, float]
    extent_m: tuple[float, float, float]
    top_z_m: float
    visible_px: int
    is_container: bool = False
    seen_bottom_z_m: float | None = None


class VisionLanguageModel(Protocol):
    """The three questions AMOV3D asks a VLM."""

    def describe(self, image: NDArray[np.uint8], target: str) -> list[ObjectDescription]:
        """List the visible objects, the target first if it is visible."""
        ...

    def find_occluder(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> OccluderAnswer:
        """Which of ``objects`` most likely hides ``target`` (target not found in view)."""
        ...

    def removal_order(
        self, image: NDArray[np.uint8], target: str, objects: Sequence[KnownObject]
    ) -> RemovalOrder:
        """Order in which to remove ``objects`` to reach ``target``."""
        ...


class Detector(Protocol):
    """Open-vocabulary 2D detector (Grounding DINO or a stand-in)."""

    def detect(
        self, image: NDArray[np.uint8], descriptions: Sequence[ObjectDescription]
    ) -> list[Detection2D]:
        """Boxes for the described objects, at most one per description."""
        ...


class Segmenter(Protocol):
    """Box-prompted instance segmenter (SAM2 or a stand-in)."""

    def segment(self, image: NDArray[np.uint8], detections: Sequence[Detection2D]) -> list[InstanceMask]:
        """One mask per detection (empty masks are dropped, with the reason logged by the caller)."""
        ...


@runtime_checkable
class FrameObserver(Protocol):
    """Optional: a backend that needs the whole RGB-D frame (e.g. depth), not only the colour image.

    AMOV3D calls :meth:`observe` with each frame before it asks ``describe``/``detect``/``segment``.
    """

    def observe(self, frame: RGBDFrame) -> None:
        """Take the frame the next questions are about."""
        ...
