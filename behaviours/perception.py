"""Perception leaves: capture a frame, update AMOV3D's object list O', ask the VLM about occlusion.

Services (``setup`` kwargs): ``world`` (camera), ``amov3d`` (:class:`visograsp_bt.perception.amov3d.Amov3D`),
``vlm_blocking`` (bool: ask the VLM inline instead of on a worker thread; True for simulated backends).
Every VLM question (the description inside the AMOV3D update included) runs off the tick thread unless
``vlm_blocking``; a pre-empted leaf or the tree's shutdown cancels it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.background import BackgroundCall
from behaviours.base import ErrorCode, Leaf, Port
from visograsp_bt.core.types import RGBDFrame, SceneObject
from visograsp_bt.perception.amov3d import Amov3D, PerceptionUpdate
from visograsp_bt.perception.interfaces import OccluderAnswer, RemovalOrder

VLM_LOG_SIZE = 50
"""VLM questions kept on the blackboard for the recorder (the newest)."""


def _object_id_by_label(amov3d: Amov3D, label: str | None) -> int | None:
    if not label:
        return None
    obj = amov3d.find_object(label)
    return None if obj is None else obj.object_id


def _append_log(log: list[dict[str, Any]], entry: dict[str, Any]) -> list[dict[str, Any]]:
    return [*log, entry][-VLM_LOG_SIZE:]


class CaptureFrame(Leaf):
    """Capture the wrist camera's RGB-D frame. SUCCESS, or FAILURE when the depth is mostly invalid.

    Usage in YAML: ``- CaptureFrame: {name: Capture, min_valid_fraction: 0.2}``
    """

    WRITES = {
        "frame": Port(RGBDFrame, "latest RGB-D frame with intrinsics and camera pose"),
        "T_world_tcp": Port("Mat4", "TCP pose when the frame was taken"),
    }

    @dataclass(frozen=True)
    class Params:
        """Parameters of CaptureFrame."""

        min_valid_fraction: float = 0.05
        """Smallest share of pixels with valid depth for a usable frame (0..1)."""

    def update(self) -> Status:
        """Capture and check the depth."""
        assert self.world is not None
        frame = self.world.camera.capture()
        valid = float(np.mean(np.isfinite(frame.depth_m) & (frame.depth_m > 0)))
        if valid < self.params.min_valid_fraction:
            return self.fail(ErrorCode.INVALID_INPUT, f"depth mostly invalid ({valid:.0%} valid pixels)")
        self.write("frame", frame)
        self.write("T_world_tcp", self.world.arm.tcp_pose())
        return self.succeed("frame captured")


class _CancelsBackgroundCall(Leaf):
    """A leaf whose work runs as ``self._call`` on the worker thread: cancelled when the leaf is
    pre-empted or the run ends, so no question or update outlives its leaf.
    """

    _call: BackgroundCall[Any] | None = None

    def terminate(self, new_status: Status) -> None:
        """Cancel the unfinished call when pre-empted."""
        if new_status == Status.INVALID and self._call is not None:
            self._call.cancel()
        super().terminate(new_status)

    def shutdown(self) -> None:
        """Cancel the unfinished call (the run ends; also when setup never ran)."""
        if self._call is not None:
            self._call.cancel()


class UpdateObjectList(_CancelsBackgroundCall):
    """AMOV3D on the latest frame: describe, detect, segment, lift and merge into O' (§IV-B). SUCCESS.

    RUNNING while the update (the VLM's description) runs off the tick thread. FAILURE
    (SERVICE_UNAVAILABLE) only when a backend raises; skipped detections are reported in
    ``perception`` with their reasons, and an empty result is a valid observation.
    Usage in YAML: ``- UpdateObjectList: {name: AMOV3D}``
    """

    READS = {
        "frame": Port(RGBDFrame, "latest RGB-D frame"),
        "target_label": Port(str, "the prompt: label of the object to fetch"),
    }
    WRITES = {
        "objects": Port(list, "the object list O' (list of SceneObject)"),
        "target_id": Port(object, "id in O' of the prompted target, or None when not found yet"),
        "target_visible": Port(bool, "the target was detected in this frame"),
        "perception": Port(dict, "summary of this update: added, merged, skipped with reasons, stage ms"),
    }

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``amov3d`` pipeline and ``vlm_blocking``."""
        super().setup(**kwargs)
        self.amov3d: Amov3D = self.require(kwargs, "amov3d")
        self.blocking = bool(kwargs.get("vlm_blocking", True))
        self._call: BackgroundCall[PerceptionUpdate] | None = None

    def initialise(self) -> None:
        """Start the update on the latest frame."""
        frame: RGBDFrame = self.read("frame")
        target = self.read("target_label")
        self._call = BackgroundCall(lambda: self.amov3d.update(frame, target), blocking=self.blocking)

    def update(self) -> Status:
        """Poll the update; publish O' when it is done."""
        assert self._call is not None
        if not self._call.done():
            return self.running("perceiving (waiting for the VLM's description)")
        try:
            result = self._call.result()
        except Exception as exc:  # noqa: BLE001 - any backend fault becomes an error port
            return self.fail(ErrorCode.SERVICE_UNAVAILABLE, f"perception failed: {type(exc).__name__}: {exc}")
        objects: list[SceneObject] = self.amov3d.objects.objects()
        self.write("objects", objects)
        self.write("target_id", result.target_id)
        self.write("target_visible", result.target_visible)
        self.write(
            "perception",
            {
                "seq": result.seq,
                "added": list(result.added),
                "merged": list(result.merged),
                "skipped": [f"{s.label}: {s.reason.value}" for s in result.skipped],
                "stage_ms": {k: round(v * 1e3, 2) for k, v in result.timings_s.items()},
            },
        )
        if result.target_visible:
            return self.succeed("target in view")
        return self.succeed(
            "target known, not in view" if result.target_id is not None else "target not found yet"
        )



class _AskVlm(_CancelsBackgroundCall):
    """Shared mechanics of the VLM questions: ask once per activation, RUNNING until answered."""

    READS = {"target_label": Port(str, "the prompt: label of the object to fetch")}

    def setup(self, **kwargs: Any) -> None:
        """Receive the ``amov3d`` pipeline and ``vlm_blocking``."""
        super().setup(**kwargs)
        self.amov3d: Amov3D = self.require(kwargs, "amov3d")
        self.blocking = bool(kwargs.get("vlm_blocking", True))
        self._call: BackgroundCall[Any] | None = None
        self._asked_s = 0.0

    def question(self, target: str) -> Any:
        """The VLM call (runs inline or on the worker thread)."""
        raise NotImplementedError

    def answered(self, answer: Any, latency_s: float) -> Status:
        """Write the answer's outputs and return the leaf's status."""
        raise NotImplementedError

    def initialise(self) -> None:
        """Start the question."""
        target = self.read("target_label")
        self._asked_s = self.now_s()
        self._call = BackgroundCall(lambda: self.question(target), blocking=self.blocking)

    def update(self) -> Status:
        """Poll the answer."""
        assert self._call is not None
        if not self._call.done():
            return self.running("waiting for the VLM")
        try:
            answer = self._call.result()
        except Exception as exc:  # noqa: BLE001 - a VLM fault is an error port, never a crash
            return self.fail(ErrorCode.SERVICE_UNAVAILABLE, f"VLM failed: {type(exc).__name__}: {exc}")
        return self.answered(answer, self.now_s() - self._asked_s)

class FindOccluder(_AskVlm):
    """Ask which known object most likely hides the target (VICL + MoRE, §IV-B3); that object becomes
    the focus the planner works on. SUCCESS with ``occluder_id``; FAILURE (NO_OCCLUDER) when the VLM
    names nothing in O'. RUNNING while the VLM thinks.

    Usage in YAML: ``- FindOccluder: {name: AskWhatHidesTarget}``
    """

    READS = {**_AskVlm.READS, "vlm_log": Port(list, "VLM questions and answers so far")}
    WRITES = {
        "occluder_id": Port(object, "id in O' of the object presumed to hide the target"),
        "vlm_log": Port(list, "VLM questions and answers (newest last)"),
    }

    def question(self, target: str) -> OccluderAnswer:
        """Ask the VLM."""
        return self.amov3d.find_occluder(target)

    def answered(self, answer: OccluderAnswer, latency_s: float) -> Status:
        """Map the label to O' and log the exchange."""
        occluder_id = _object_id_by_label(self.amov3d, answer.occluder_label)
        entry = {
            "question": "find_occluder",
            "target": self.read("target_label"),
            "answer": answer.occluder_label,
            "votes": dict(answer.votes),
            "rationale": dict(answer.rationale),
            "source": answer.source,
            "latency_s": round(latency_s, 3),
        }
        self.write("vlm_log", _append_log(self.read("vlm_log", []), entry))
        if occluder_id is None:
            return self.fail(
                ErrorCode.NO_OCCLUDER, f"VLM named no known occluder ({answer.occluder_label!r})"
            )
        self.write("occluder_id", occluder_id)
        return self.succeed(f"presumed occluder: {answer.occluder_label}")


class AskRemovalOrder(_AskVlm):
    """Ask the VLM to rank the objects to remove to reach the target (§IV-D criterion iii). SUCCESS with
    ``removal_order``: the ranked objects still in O', the target left out; FAILURE (NO_OCCLUDER) with no
    usable answer. RUNNING while the VLM thinks. Which object goes next is ChooseNextRemoval's choice.

    Usage in YAML: ``- AskRemovalOrder: {name: AskRemovalOrder}``
    """

    READS = {**_AskVlm.READS, "vlm_log": Port(list, "VLM questions and answers so far")}
    WRITES = {
        "removal_order": Port(list, "ids in O' in the order the VLM ranked them, first to remove first"),
        "vlm_log": Port(list, "VLM questions and answers (newest last)"),
    }

    def question(self, target: str) -> RemovalOrder:
        """Ask the VLM."""
        return self.amov3d.removal_order(target)

    def answered(self, answer: RemovalOrder, latency_s: float) -> Status:
        """Map the ranked labels to O'."""
        entry = {
            "question": "removal_order",
            "target": self.read("target_label"),
            "answer": list(answer.labels),
            "rationale": answer.rationale,
            "source": answer.source,
            "latency_s": round(latency_s, 3),
        }
        self.write("vlm_log", _append_log(self.read("vlm_log", []), entry))
        target_id = _object_id_by_label(self.amov3d, self.read("target_label"))
        order: list[int] = []
        for label in answer.labels:
            object_id = _object_id_by_label(self.amov3d, label)
            if object_id is not None and object_id != target_id and object_id not in order:
                order.append(object_id)
        self.write("removal_order", order)
        if not order:
            labels = list(answer.labels)
            return self.fail(ErrorCode.NO_OCCLUDER, f"no known object in the VLM's order {labels}")
        return self.succeed(f"removal order: {', '.join(answer.labels)}")


LEAVES: tuple[type[Leaf], ...] = (CaptureFrame, UpdateObjectList, FindOccluder, AskRemovalOrder)
"""Leaves registered by :func:`visograsp_bt.executive.registry.default_registry`."""
