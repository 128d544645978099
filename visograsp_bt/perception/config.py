"""Which AMOV3D backends to use, and :func:`build_amov3d` that wires them.

Backends per role (``PerceptionConfig``):

* vlm: ``simulated`` (segmentation buffer), ``geometric`` (colour-named clusters), ``http``
  (OpenAI-compatible server, :class:`~visograsp_bt.perception.vlm_http.OpenAICompatibleVLM`);
* detector: ``simulated``, ``geometric``, ``transformers`` (Grounding DINO from a local directory);
* segmenter: ``simulated``, ``geometric``, ``transformers`` (SAM2 from a local directory).

The ``http`` and ``transformers`` classes are imported only when chosen, so the default path never
imports ``transformers``. The HTTP VLM falls back to the geometric backend (some role is geometric) or
else the heuristic reasoner (reasoning only, no descriptions), also in simulation: never to the simulated
VLM, which reads the segmentation buffer. Roles that are ``geometric`` share one instance, which sees
each frame once.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal, get_args

from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.amov3d import Amov3D, Amov3DParams
from visograsp_bt.perception.geometric import GeometricParams, GeometricPerception
from visograsp_bt.perception.interfaces import Detector, Segmenter, VisionLanguageModel
from visograsp_bt.perception.occlusion_reasoning import HeuristicReasoner
from visograsp_bt.perception.simulated import (
    SegmentationSource,
    SimulatedDetector,
    SimulatedParams,
    SimulatedSegmenter,
    SimulatedVLM,
)

VlmBackend = Literal["simulated", "geometric", "http"]
ModelBackend = Literal["simulated", "geometric", "transformers"]


@dataclass(frozen=True)
class PerceptionConfig:
    """Backend choice and settings of AMOV3D.

    Attributes:
        vlm: "simulated" (default), "geometric" or "http".
        detector: "simulated" (default), "geometric" or "transformers".
        segmenter: "simulated" (default), "geometric" or "transformers".
        grounding_dino_dir: local model directory for the ``transformers`` detector.
        sam2_dir: local model directory for the ``transformers`` segmenter.
        http_vlm: keyword arguments of ``HttpVLMConfig`` (base_url, model, api_key_env, timeout_s, ...).
        simulated: visibility and degradations of the simulated backends.
        geometric: settings of the model-free backend.
        amov3d: pipeline tuning (lifting, object list).

    """

    vlm: VlmBackend = "simulated"
    detector: ModelBackend = "simulated"
    segmenter: ModelBackend = "simulated"
    grounding_dino_dir: str | None = None
    sam2_dir: str | None = None
    http_vlm: Mapping[str, Any] = field(default_factory=dict)
    simulated: SimulatedParams = field(default_factory=SimulatedParams)
    geometric: GeometricParams = field(default_factory=GeometricParams)
    amov3d: Amov3DParams = field(default_factory=Amov3DParams)

    def __post_init__(self) -> None:
        for name, allowed in (("vlm", VlmBackend), ("detector", ModelBackend), ("segmenter", ModelBackend)):
            value = getattr(self, name)
            if value not in get_args(allowed):
                raise UserInputError(
                    f"perception config: {name} {value!r} is not one of {', '.join(get_args(allowed))}"
                )
        if self.detector == "transformers" and not self.grounding_dino_dir:
            raise UserInputError("perception config: detector 'transformers' needs grounding_dino_dir")
        if self.segmenter == "transformers" and not self.sam2_dir:
            raise UserInputError("perception config: segmenter 'transformers' needs sam2_dir")

    @staticmethod
    def from_dict(data: Mapping[str, Any], *, where: str = "perception config") -> PerceptionConfig:
        """Build from plain data (e.g. YAML) with the top-level string and mapping fields.

        Raises:
            UserInputError: an unknown key (named with ``where``) or an invalid backend.

        """
        known = {"vlm", "detector", "segmenter", "grounding_dino_dir", "sam2_dir", "http_vlm"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise UserInputError(
                f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        for key in sorted((known - {"http_vlm"}) & set(data)):
            if not isinstance(data[key], str | None):
                raise UserInputError(f"{where}: {key} must be a string, got {data[key]!r}")
        try:
            config = PerceptionConfig(**dict(data))
            if "http_vlm" in data:
                _http_vlm_config(config)  # its errors name the file now, not at the first question
        except UserInputError as exc:
            raise UserInputError(f"{where}: {exc}") from exc
        return config

    def uses(self, backend: str) -> bool:
        """Whether any role uses ``backend``."""
        return backend in (self.vlm, self.detector, self.segmenter)


def _simulated_source(source: SegmentationSource | None, role: str) -> SegmentationSource:
    if source is None:
        raise UserInputError(
            f"perception config: {role} 'simulated' needs a segmentation source (simulation only)"
        )
    return source


def _http_vlm_config(config: PerceptionConfig) -> Any:
    """The validated ``HttpVLMConfig`` of ``config.http_vlm``."""
    module = importlib.import_module("visograsp_bt.perception.vlm_http")
    if not isinstance(config.http_vlm, Mapping):
        raise UserInputError(f"http_vlm must be a mapping of settings, got {config.http_vlm!r}")
    allowed = {f.name for f in fields(module.HttpVLMConfig)}
    unknown = sorted(str(k) for k in set(config.http_vlm) - allowed)
    if unknown:
        raise UserInputError(
            f"http_vlm has unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(allowed))}"
        )
    return module.HttpVLMConfig(**dict(config.http_vlm))


def _http_vlm(config: PerceptionConfig, fallback: VisionLanguageModel) -> VisionLanguageModel:
    module = importlib.import_module("visograsp_bt.perception.vlm_http")
    return module.OpenAICompatibleVLM(_http_vlm_config(config), fallback=fallback)


def build_amov3d(
    config: PerceptionConfig, *, segmentation_source: SegmentationSource | None = None
) -> Amov3D:
    """The AMOV3D pipeline with the configured backends.

    Args:
        config: backend choice and settings.
        segmentation_source: the sim camera's ``last_segmentation`` (needed by simulated backends).

    Returns:
        A ready :class:`~visograsp_bt.perception.amov3d.Amov3D`.

    Raises:
        UserInputError: a simulated backend without a source, a missing model directory, bad HTTP settings.

    """
    geometric = GeometricPerception(params=config.geometric) if config.uses("geometric") else None
    sim = config.simulated
    if config.vlm == "simulated":
        vlm: VisionLanguageModel = SimulatedVLM(_simulated_source(segmentation_source, "vlm"), params=sim)
    elif config.vlm == "geometric":
        vlm = geometric  # type: ignore[assignment]
    else:
        # Never the simulated VLM: it reads the segmentation buffer, which a real robot does not have.
        fallback: VisionLanguageModel = (
            geometric if geometric is not None else HeuristicReasoner(params=sim.reasoning)
        )
        vlm = _http_vlm(config, fallback)

    if config.detector == "simulated":
        detector: Detector = SimulatedDetector(_simulated_source(segmentation_source, "detector"), params=sim)
    elif config.detector == "geometric":
        detector = geometric  # type: ignore[assignment]
    else:
        detector = importlib.import_module("visograsp_bt.perception.hf_models").GroundingDinoDetector(
            config.grounding_dino_dir
        )

    if config.segmenter == "simulated":
        segmenter: Segmenter = SimulatedSegmenter(
            _simulated_source(segmentation_source, "segmenter"), params=sim
        )
    elif config.segmenter == "geometric":
        segmenter = geometric  # type: ignore[assignment]
    else:
        segmenter = importlib.import_module("visograsp_bt.perception.hf_models").Sam2Segmenter(
            config.sam2_dir
        )
    return Amov3D(vlm, detector, segmenter, config.amov3d)
