"""``visograsp field eval``: run V-NBV through the simulated arm from the initial 45° view and score it.

The decision geometry comes from the real pipeline: AMOV3D (simulated backends, which see only
rendered, visible pixels) builds O' from the wrist camera, the TGV rules pick the High occluders, the
field is built from their perceived boxes, and the arm follows it with TCP twists at 10 Hz (sim time)
while perception refreshes O' and the field every few ticks. Only the *score* (the target's visible
pixels) comes from the referee. ``boxes="ground_truth"`` replaces perception by the referee's boxes
for comparison and says so in the output.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.transforms import Mat4
from visograsp_bt.core.types import SceneObject
from visograsp_bt.perception.amov3d import Amov3D
from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
from visograsp_bt.planning.rules import decide
from visograsp_bt.planning.velocity_field import DEFAULT_RADIUS_M, Hemisphere, VelocityField
from visograsp_bt.planning.view_motion import MotionParams, StepOutcome
from visograsp_bt.planning.vnbv_loop import VnbvLoop, camera_pose, vnbv_field
from visograsp_bt.scenes.schema import Scene

BoxesSource = Literal["perception", "ground_truth"]


@dataclass(frozen=True)
class EvalSettings:
    """Settings of one evaluation run.

    Attributes:
        dt_s: control period on the sim clock (10 Hz).
        max_ticks: bound on the control ticks.
        perceive_every: ticks between AMOV3D updates (and field rebuilds) while moving.
        settle_ticks: ticks to let the arm come to rest before the final frame.
        radius_m: R_s (public code 0.3 m). The initial view is farther (0.5 m from the workspace
            centre), so the camera first moves onto the sphere, which alone enlarges the target in the
            image: the output's ``on_sphere_visible_px`` is the target's pixels when the camera first
            reaches the sphere, the fair baseline of the field's own gain.
        motion: field-following parameters.

    """

    dt_s: float = 0.1
    max_ticks: int = 300
    perceive_every: int = 5
    settle_ticks: int = 5
    radius_m: float = DEFAULT_RADIUS_M
    motion: MotionParams = MotionParams()


def _elevation_azimuth_deg(sphere: Hemisphere, x: np.ndarray) -> list[float]:
    d = x - sphere.center_world
    el = np.degrees(np.arcsin(d[2] / np.linalg.norm(d)))
    return [round(float(el), 1), round(float(np.degrees(np.arctan2(d[1], d[0]))), 1)]


class _Geometry:
    """O' and the target's id in it, from perception or from the referee.

    With perception, an object of O' whose label equals the prompt is preferred over AMOV3D's fuzzy
    target match, which scores e.g. "red can" as high as "pringles can" for the prompt "pringles can".
    """

    def __init__(self, trial: SimTrial, source: BoxesSource) -> None:
        self.trial, self.source = trial, source
        self.amov: Amov3D | None = None
        if source == "perception":
            self.amov = build_amov3d(
                PerceptionConfig(), segmentation_source=trial.world.camera.last_segmentation
            )

    def refresh(self) -> tuple[list[SceneObject], int | None]:
        target = self.trial.scene.target
        if self.amov is not None:
            upd = self.amov.update(self.trial.world.camera.capture(), target)
            objects = self.amov.objects.objects()
            exact = [o.object_id for o in objects if o.label == target]
            return objects, exact[0] if exact else upd.target_id
        boxes = self.trial.referee.ground_truth_boxes()
        objects = [
            SceneObject(i, label, "", "", "", box, np.zeros((0, 3)))
            for i, (label, box) in enumerate(boxes.items())
        ]
        return objects, next((o.object_id for o in objects if o.label == target), None)


def _target_px(trial: SimTrial) -> int:
    trial.world.camera.capture()
    ids = trial.world.camera.last_segmentation().instance_ids
    return int(trial.referee.visible_pixels(ids).get(trial.scene.target, 0))


def _field(objects: list[SceneObject], target_id: int | None, radius_m: float) -> VelocityField | None:
    """The field the MoveAlongField leaf would follow (same code: :func:`vnbv_field`)."""
    return vnbv_field(objects, target_id, radius_m)


def run_field_eval(scene: Scene, *, seed: int, boxes: BoxesSource, settings: EvalSettings) -> dict[str, Any]:
    """Evaluate V-NBV on one scene; returns the JSON-ready result (see ``visograsp field eval --help``)."""
    wall0 = time.perf_counter()
    trial = SimTrial.create(scene, seed=seed)
    try:
        result = _run(trial, seed=seed, boxes=boxes, settings=settings)
    finally:
        trial.world.close()
    result["wall_time_s"] = round(time.perf_counter() - wall0, 1)
    return result


def _run(trial: SimTrial, *, seed: int, boxes: BoxesSource, settings: EvalSettings) -> dict[str, Any]:
    geometry = _Geometry(trial, boxes)
    result: dict[str, Any] = {
        "scene": trial.scene.name,
        "target": trial.scene.target,
        "seed": seed,
        "boxes_source": "perception (AMOV3D, simulated backends)"
        if boxes == "perception"
        else "ground_truth",
        "initial_visible_px": _target_px(trial),
    }
    objects, target_id = geometry.refresh()
    decision = decide(objects, target_id)
    labels = {o.object_id: o.label for o in objects}
    result.update(
        perceived_target=labels.get(target_id) if target_id is not None else None,
        initial_decision=decision.kind.value,
        initial_reason=decision.reason,
        high_occluders=[labels[i] for i in decision.high_occluder_ids],
    )
    if target_id is None or not decision.high_occluder_ids:
        why = "target not perceived" if target_id is None else "no High occluder in O'"
        result.update(
            nbv_visible_px=result["initial_visible_px"],
            path_m=0.0,
            steps=0,
            time_s=0.0,
            reached_stagnation=False,
            outcome=f"not run: {why}",
        )
        return result
    result.update(_follow(trial, geometry, objects, target_id, settings))
    return result


def _follow(
    trial: SimTrial,
    geometry: _Geometry,
    objects: list[SceneObject],
    target_id: int,
    settings: EvalSettings,
) -> dict[str, Any]:
    """Move the camera along the field through the arm until the follower stops; score the end view.

    The loop is :class:`~visograsp_bt.planning.vnbv_loop.VnbvLoop`, the MoveAlongField leaf's own.
    """
    world, arm = trial.world, trial.world.arm
    T_now: Mat4 = camera_pose(arm)
    field = _field(objects, target_id, settings.radius_m)
    assert field is not None
    loop = VnbvLoop(arm, field, motion=settings.motion, dt_s=settings.dt_s)
    follower = loop.follower
    start, t0 = T_now[:3, 3].copy(), world.now_s()
    on_sphere_px: int | None = None
    outcome, ticks = "max_ticks", 0
    for ticks in range(1, settings.max_ticks + 1):
        if ticks % settings.perceive_every == 0:
            objects, tid = geometry.refresh()
            rebuilt = _field(objects, tid, settings.radius_m)
            if rebuilt is not None:
                loop.set_field(rebuilt)
                field = rebuilt
        off_m = abs(float(np.linalg.norm(T_now[:3, 3] - field.sphere.center_world)) - field.sphere.radius_m)
        if on_sphere_px is None and off_m <= settings.motion.sphere_tolerance_m:
            on_sphere_px = _target_px(trial)
        step = loop.step()
        if step.done:
            outcome = step.outcome.value
            break
        world.step(settings.dt_s)
        T_now = camera_pose(arm)
    motion_errors = loop.motion_errors
    time_s = world.now_s() - t0
    arm.stop()
    for _ in range(settings.settle_ticks):
        world.step(settings.dt_s)
    T_end = camera_pose(arm)
    return {
        "on_sphere_visible_px": on_sphere_px,
        "nbv_visible_px": _target_px(trial),
        "path_m": round(follower.path_m + float(np.linalg.norm(T_end[:3, 3] - T_now[:3, 3])), 4),
        "steps": ticks,
        "time_s": round(time_s, 2),
        "reached_stagnation": outcome == StepOutcome.STAGNANT.value,
        "outcome": outcome,
        "stop_reason": follower.steps[-1].reason if follower.steps else "",
        "projected_steps": sum(s.projected for s in follower.steps),
        "motion_errors": sorted(motion_errors),
        "radius_m": round(field.sphere.radius_m, 3),
        "start_el_az_deg": _elevation_azimuth_deg(field.sphere, start),
        "nbv_el_az_deg": _elevation_azimuth_deg(field.sphere, T_end[:3, 3]),
        "final_normalized_speed": round(field.normalized_speed(T_end[:3, 3]), 4),
    }
