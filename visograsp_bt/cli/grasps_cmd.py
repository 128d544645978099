"""``visograsp grasps eval``: grasp success per shape/size class in simulation, from one or more views.

(``grasps data`` and ``grasps train`` live in :mod:`visograsp_bt.cli.grasps_data` and
:mod:`visograsp_bt.cli.grasps_train`.)

Each class is placed alone and next to a neighbour. Per trial the wrist camera takes the initial view
(and, for the multi-view rows, up to two more views a little to either side), the generator's
(``--generator geometric`` by default, or ``learned``)
grasps are fused with RT-UMGF, attributed to the objects seen by the simulated detector, and the best
reachable grasp on the target is executed with the grasp primitive; the referee says whether the
target was picked up cleanly.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field

import numpy as np

from drivers.grasp_execution import GraspExecution, GraspExecutionParams, GraspPhase
from drivers.pybullet.scene_builder import INITIAL_VIEW_RADIUS_M, workspace_center
from drivers.pybullet.trial import SimTrial
from visograsp_bt.cli.checks import seed_arg
from visograsp_bt.cli.generator_arg import add_generator_arguments, grasp_checkpoint_of
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.types import OrientedBox, RGBDFrame, SceneObject, backproject_pixels
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, INITIAL_ELEVATION_DEG, view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.fusion import UNATTRIBUTED, GraspBuffer
from visograsp_bt.grasping.generator import GraspGenerator
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.grasping.poses import Reachable, select_pose
from visograsp_bt.scenes.schema import ObjectSpec, Scene, Shape

TARGET = "target"
NEIGHBOUR = "neighbour"

CLASSES: dict[str, tuple[Shape, tuple[float, float, float]]] = {
    "box-small": ("box", (0.04, 0.04, 0.05)),
    "box-flat": ("box", (0.06, 0.09, 0.035)),
    "box-tall": ("box", (0.05, 0.07, 0.12)),
    "cylinder-thin": ("cylinder", (0.035, 0.035, 0.1)),
    "cylinder-wide": ("cylinder", (0.07, 0.07, 0.08)),
    "sphere": ("sphere", (0.06, 0.06, 0.06)),
    "ellipsoid": ("ellipsoid", (0.05, 0.08, 0.045)),
    "cup": ("cup", (0.07, 0.07, 0.09)),
}
"""Shape/size classes: shape and extents (m) in the object's frame."""

NEIGHBOUR_SPEC: tuple[Shape, tuple[float, float, float]] = ("box", (0.05, 0.05, 0.08))
"""The object placed next to the target in the pair scenes."""

LAYOUTS: tuple[str, ...] = ("alone", "pair")
"""The target alone, or beside a neighbour."""

PAIR_OFFSETS_M: tuple[tuple[float, float], ...] = ((0.0, 0.11), (0.11, 0.0), (0.0, -0.11))
"""Neighbour position relative to the target, cycled over trials (beside, behind, other side)."""

EXTRA_VIEW_AZIMUTH_DEG: tuple[float, ...] = (25.0, -25.0)
"""Azimuth offsets of the 2nd and 3rd views from the initial view."""

EXTRA_VIEW_ELEVATION_DEG = 10.0
"""Extra elevation of the 2nd and 3rd views (deg)."""

PLACEMENT_JITTER_M = 0.02
"""Uniform jitter of the target's xy position per trial (m)."""

TICK_S = 0.1
"""Sim time between updates of the grasp primitive (s)."""

HOLD_SETTLE_S = 0.3
"""Sim time the held object rests in the lifted gripper before the gripper's signal is read (s)."""

ATTEMPT_TIMEOUT_S = 40.0
"""Sim time after which an attempt is abandoned (s)."""


@dataclass
class ClassResult:
    """Tallies of one class over its trials."""

    attempts: int = 0
    successes: int = 0
    no_grasp: int = 0
    kappa: list[float] = field(default_factory=list)
    quality: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float | int]:
        """JSON-ready figures."""
        return {
            "trials": self.attempts,
            "success_rate": self.successes / self.attempts if self.attempts else 0.0,
            "no_grasp": self.no_grasp,
            "kappa_median": float(np.median(self.kappa)) if self.kappa else 0.0,
            "quality_median": float(np.median(self.quality)) if self.quality else 0.0,
        }


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``grasps eval``."""
    parser = subparsers.add_parser("grasps", help="evaluate grasp generation and fusion in simulation")
    sub = parser.add_subparsers(dest="grasps_command", metavar="ACTION")
    sub.required = True
    ev = sub.add_parser("eval", help="grasp success per shape class, alone and in pairs, 1 and more views")
    ev.add_argument("--trials", type=int, default=3, help="trials per class and layout (default 3)")
    ev.add_argument(
        "--views", type=int, nargs="+", default=[1, 3], help="numbers of fused views (default 1 3)"
    )
    ev.add_argument("--classes", nargs="+", default=list(CLASSES), help="classes to run (default all)")
    ev.add_argument(
        "--layouts", nargs="+", choices=LAYOUTS, default=list(LAYOUTS), help="alone, pair (default both)"
    )
    ev.add_argument("--seed", type=seed_arg, default=0, help="first trial seed")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    add_generator_arguments(ev)
    ev.set_defaults(func=run_eval)
    from visograsp_bt.cli import grasps_calibrate, grasps_data, grasps_train

    grasps_data.add_parser(sub)
    grasps_train.add_parser(sub)
    grasps_calibrate.add_parser(sub)


def make_scene(cls: str, layout: str, trial: int, rng: np.random.Generator) -> Scene:
    """The scene of one trial: the class's object (jittered xy and yaw), plus a neighbour for pairs."""
    shape, size = CLASSES[cls]
    xy = rng.uniform(-PLACEMENT_JITTER_M, PLACEMENT_JITTER_M, size=2)
    objects = [
        ObjectSpec(
            label=TARGET,
            shape=shape,
            size=list(size),
            color="red",
            position=[float(xy[0]), float(xy[1]), size[2] / 2.0],
            rpy_deg=[0.0, 0.0, float(rng.uniform(0.0, 180.0))],
        )
    ]
    if layout == "pair":
        dx, dy = PAIR_OFFSETS_M[trial % len(PAIR_OFFSETS_M)]
        n_shape, n_size = NEIGHBOUR_SPEC
        objects.append(
            ObjectSpec(
                label=NEIGHBOUR,
                shape=n_shape,
                size=list(n_size),
                color="blue",
                position=[float(xy[0] + dx), float(xy[1] + dy), n_size[2] / 2.0],
            )
        )
    return Scene(name=f"{cls}-{layout}-{trial}", target=TARGET, objects=objects)


def _observed_objects(
    frame: RGBDFrame, trial: SimTrial, points: dict[str, list[np.ndarray]]
) -> list[SceneObject]:
    """Accumulate the simulated detector's instance points per label; objects of O' for attribution."""
    seg = trial.world.camera.last_segmentation()
    for iid, meta in seg.metadata.items():
        pts = backproject_pixels(
            frame.depth_m, frame.intrinsics, frame.T_world_camera, seg.instance_ids == iid
        )
        points.setdefault(meta["label"], []).append(pts)
    out = []
    for i, (label, chunks) in enumerate(sorted(points.items())):
        pts = np.vstack(chunks)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        box = OrientedBox((lo + hi) / 2.0, np.eye(3), hi - lo)
        out.append(SceneObject(i, label, "", "", "", box, pts))
    return out


def _reachable(trial: SimTrial, backoff_m: float) -> Reachable:
    arm = trial.world.arm

    def check(T_world_grasp: np.ndarray) -> bool:
        pre = T_world_grasp @ make_transform(t=[0.0, 0.0, -backoff_m])
        return arm.solve_ik(T_world_grasp) is not None and arm.solve_ik(pre) is not None

    return check


def run_trial(
    scene: Scene, seed: int, n_views: int, gen: GraspGenerator
) -> tuple[bool | None, float, float]:
    """Fuse ``n_views`` views, execute the best reachable target grasp; (success or None, q*, kappa*)."""
    trial = SimTrial.create(scene, seed=seed)
    try:
        world = trial.world
        buffer = GraspBuffer(gen.num_bins)
        points: dict[str, list[np.ndarray]] = {}
        center = workspace_center(scene)
        objects: list[SceneObject] = []
        for v in range(n_views):
            if v > 0:
                T = view_on_sphere(
                    center,
                    INITIAL_VIEW_RADIUS_M,
                    INITIAL_ELEVATION_DEG + EXTRA_VIEW_ELEVATION_DEG,
                    INITIAL_AZIMUTH_DEG + EXTRA_VIEW_AZIMUTH_DEG[(v - 1) % len(EXTRA_VIEW_AZIMUTH_DEG)],
                )
                q = world.arm.solve_ik(world.camera_pose_to_tcp(T))
                if q is None:
                    continue
                world.teleport_to_joints(q)
            frame = world.camera.capture()
            buffer.carve_free_space(frame)
            buffer.update(gen.generate(frame), frame.stamp_s)
            objects = _observed_objects(frame, trial, points)
            buffer.attribute(objects)
        target_id = next((o.object_id for o in objects if o.label == TARGET), UNATTRIBUTED)
        params = GraspExecutionParams()
        reachable = _reachable(trial, params.pregrasp_backoff_m)
        grasps = buffer.grasps()
        pose = None
        for i in buffer.ranked_indices(target_id) if target_id != UNATTRIBUTED else []:
            pose = select_pose(grasps, int(i), reachable=reachable, object_id=target_id)
            if pose is not None:
                break
        if pose is None:
            return None, 0.0, 0.0
        trial.referee.begin_attempt()
        execution = GraspExecution(world.arm, world.gripper, params)
        execution.start(pose.T_world_grasp, pose.width_m)
        deadline = world.now_s() + ATTEMPT_TIMEOUT_S
        while execution.update() not in (GraspPhase.DONE, GraspPhase.FAILED) and world.now_s() < deadline:
            world.step(TICK_S)
            trial.referee.watch()
        # The fingers may still be settling when the lift ends: read the gripper's signal once they rest.
        world.step(HOLD_SETTLE_S)
        trial.referee.watch()
        held = world.gripper.object_held()
        record = trial.referee.end_attempt(held)
        return record.target_grasped, pose.quality, pose.kappa
    finally:
        trial.world.close()


def evaluate(
    classes: list[str],
    trials: int,
    views: list[int],
    seed: int,
    gen: GraspGenerator | None = None,
    layouts: tuple[str, ...] | list[str] = LAYOUTS,
) -> dict[str, object]:
    """Run every class x layout x view count with ``gen`` (default geometric); the figures."""
    gen = gen or GeometricGraspGenerator()
    results: dict[str, dict[str, ClassResult]] = {}
    records: list[dict[str, object]] = []
    for cls in classes:
        for layout in layouts:
            for t in range(trials):
                trial_seed = seed + t
                scene = make_scene(cls, layout, t, np.random.default_rng(trial_seed))
                for n in views:
                    ok, q, kappa = run_trial(scene, trial_seed, n, gen)
                    res = results.setdefault(f"{n}-view", {}).setdefault(f"{cls}/{layout}", ClassResult())
                    res.attempts += 1
                    res.successes += int(bool(ok))
                    res.no_grasp += int(ok is None)
                    if ok is not None:
                        res.kappa.append(kappa)
                        res.quality.append(q)
                    records.append(
                        {
                            "class": cls,
                            "layout": layout,
                            "seed": trial_seed,
                            "views": n,
                            "success": ok,
                            "q": q,
                            "kappa": kappa,
                        }
                    )
    out: dict[str, object] = {}
    for key, per_class in results.items():
        alone = [r for name, r in per_class.items() if name.endswith("/alone")]
        out[key] = {
            "success_rate": sum(r.successes for r in per_class.values())
            / max(1, sum(r.attempts for r in per_class.values())),
            "success_rate_alone": sum(r.successes for r in alone) / max(1, sum(r.attempts for r in alone)),
            "classes": {name: r.summary() for name, r in per_class.items()},
        }
    first = out[f"{views[0]}-view"]
    assert isinstance(first, dict)
    return {
        "success_rate": first["success_rate"],
        "classes": first["classes"],
        "views": out,
        "trials": records,
    }


def run_eval(args: argparse.Namespace) -> int:
    """``visograsp grasps eval``."""
    try:
        unknown = [c for c in args.classes if c not in CLASSES]
        if unknown:
            raise UserInputError(f"--classes: unknown class(es) {unknown}; known: {list(CLASSES)}")
        if args.trials < 1 or any(v < 1 for v in args.views):
            raise UserInputError("--trials and --views must be at least 1")
        checkpoint = grasp_checkpoint_of(args)
        gen: GraspGenerator = GeometricGraspGenerator()
        if checkpoint:
            from visograsp_bt.grasping.learned_generator import LearnedGraspGenerator

            gen = LearnedGraspGenerator(checkpoint)
        result = evaluate(args.classes, args.trials, args.views, args.seed, gen, args.layouts)
        result["generator"] = {"name": "learned" if checkpoint else "geometric", "checkpoint": checkpoint}
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result))
        return 0
    views = result["views"]
    assert isinstance(views, dict)
    for key, block in views.items():
        print(f"{key}: success {block['success_rate']:.0%} (alone {block['success_rate_alone']:.0%})")
        for name, s in block["classes"].items():
            print(
                f"  {name:24s} {s['success_rate']:.0%} of {s['trials']}  q* {s['quality_median']:.2f}  "
                f"kappa* {s['kappa_median']:.1f}  no grasp {s['no_grasp']}"
            )
    return 0
