"""``visograsp perceive``: AMOV3D with the simulated backends over N views, scored against the referee.

The views follow a fixed path on the initial-view sphere (centre: the scene's workspace centre, radius
0.5 m): view 0 is the initial view (45 deg elevation, azimuth 180 deg, from the robot's side); view k of
N goes around the scene, azimuth ``180 + 360 k / N`` deg, at ``PATH_ELEVATION_DEG`` (reachable all round
by the simulated UR10e). The arm is teleported to each view by IK (an evaluation command, not a strategy);
a view the arm cannot reach is skipped and reported.

Scoring, per object of the scene: "seen" = at least ``min_visible_px`` pixels in some view; its estimate
is the object of O' that names it (label similarity >= MATCH_MIN_SIMILARITY to the voted label, or an
exact minority vote), nearest to the true centre; centre error and 3D IoU
(:func:`~visograsp_bt.perception.box_metrics.box_iou`, sampled) against the referee's true box.
Summary: label recall over seen objects and mean centre error / IoU over the matched ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from typing import Any

import numpy as np

from visograsp_bt.cli.checks import seed_arg
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, INITIAL_ELEVATION_DEG, view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.perception.profiles import DEFAULT_PROFILE, PROFILES
from visograsp_bt.scenes.resolve import SCENE_HELP

PATH_ELEVATION_DEG = 60.0
"""Elevation of the views after the initial one (deg)."""

MATCH_MIN_SIMILARITY = 0.75
"""Minimum label similarity between a true label and an O' label for the object to count as named."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``perceive`` sub-command."""
    p = subparsers.add_parser(
        "perceive",
        help="run AMOV3D (simulated backends) over N views and score boxes against ground truth",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--scene", required=True, help=SCENE_HELP)
    p.add_argument("--views", type=int, default=5, help="number of views along the fixed path (default 5)")
    p.add_argument("--seed", type=seed_arg, default=0, help="trial seed (initial-view jitter, noise)")
    p.add_argument(
        "--noise", action="store_true", help="camera depth noise (VGN model) plus flying pixels at edges"
    )
    p.add_argument(
        "--perception-profile",
        choices=tuple(PROFILES),
        default=DEFAULT_PROFILE,
        help="ideal (default) or realistic: Femto Mega-class depth noise, missed small masks, eroded masks, "
        "look-alike confusions (docs/scenes.md)",
    )
    p.add_argument(
        "--box-fit", choices=("upright", "pca"), default="upright", help="oriented-box fit (default upright)"
    )
    p.add_argument(
        "--extent-percentile",
        type=float,
        default=0.0,
        help="trim box extents to this percentile of the points per side (0 = min/max; ~1 helps --noise)",
    )
    p.add_argument(
        "--confuse",
        action="append",
        default=[],
        metavar="TRUE=SAID",
        help="simulated VLM label confusion, e.g. 'pringles can=red can' (repeatable)",
    )
    p.add_argument(
        "--confusion-probability", type=float, default=0.5, help="per view and object (default 0.5)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def view_path(center: np.ndarray, n_views: int, radius_m: float) -> list[np.ndarray]:
    """``T_world_camera`` of the fixed evaluation path (see module docstring)."""
    poses = [view_on_sphere(center, radius_m, INITIAL_ELEVATION_DEG, INITIAL_AZIMUTH_DEG)]
    for k in range(1, n_views):
        poses.append(
            view_on_sphere(center, radius_m, PATH_ELEVATION_DEG, INITIAL_AZIMUTH_DEG + 360.0 * k / n_views)
        )
    return poses


def evaluate(args: argparse.Namespace) -> dict[str, Any]:
    """Run the views and score the object list; returns the JSON report."""
    from drivers.pybullet.depth_noise import EdgeArtifactParams, add_edge_artifacts
    from drivers.pybullet.scene_builder import INITIAL_VIEW_RADIUS_M, workspace_center
    from drivers.pybullet.trial import SimTrial
    from drivers.pybullet.world import SimWorldConfig
    from visograsp_bt.executive.sim_trial_run import TrialOptions, camera_config
    from visograsp_bt.perception.config import PerceptionConfig, build_amov3d
    from visograsp_bt.perception.lifting import LiftingParams
    from visograsp_bt.perception.object_list import ObjectListParams
    from visograsp_bt.perception.profiles import apply_profile, perception_profile
    from visograsp_bt.scenes.resolve import resolve_scene

    if args.views < 1:
        raise UserInputError(f"--views {args.views}: must be at least 1")
    if not 0.0 <= args.extent_percentile < 50.0:
        raise UserInputError(f"--extent-percentile {args.extent_percentile}: must be in [0, 50)")
    confusions = _parse_confusions(args.confuse)
    if not 0.0 <= args.confusion_probability <= 1.0:
        raise UserInputError(f"--confusion-probability {args.confusion_probability}: must be in [0, 1]")
    scene, hidden = resolve_scene(args.scene)
    options = TrialOptions(seed=args.seed, depth_noise=args.noise, perception_profile=args.perception_profile)
    world_config = SimWorldConfig(camera=camera_config(options))
    trial = SimTrial.create(scene, seed=args.seed, world_config=world_config, hidden_target=hidden)
    scene = trial.scene
    try:
        lifting = LiftingParams(box_fit=args.box_fit, extent_percentile=args.extent_percentile)
        config = PerceptionConfig()
        simulated = replace(
            config.simulated,
            label_confusions=confusions,
            confusion_probability=args.confusion_probability,
            seed=args.seed,
        )
        config = replace(
            config,
            simulated=simulated,
            amov3d=replace(config.amov3d, lifting=lifting, object_list=ObjectListParams(lifting=lifting)),
        )
        config = apply_profile(config, perception_profile(args.perception_profile), args.seed)
        amov = build_amov3d(config, segmentation_source=trial.world.camera.last_segmentation)
        min_px = config.simulated.min_visible_px
        rng = np.random.default_rng(args.seed)
        world = trial.world
        max_px: dict[str, int] = {}
        unreachable: list[int] = []
        seconds: list[float] = []
        for k, T in enumerate(view_path(workspace_center(scene), args.views, INITIAL_VIEW_RADIUS_M)):
            q = world.arm.solve_ik(world.camera_pose_to_tcp(T))
            if q is None:
                unreachable.append(k)
                continue
            world.teleport_to_joints(q)
            frame = world.camera.capture()
            if args.noise:
                frame = add_edge_artifacts(frame, params=EdgeArtifactParams(), rng=rng)
            for label, px in trial.referee.visible_pixels(
                world.camera.last_segmentation().instance_ids
            ).items():
                max_px[label] = max(max_px.get(label, 0), px)
            update = amov.update(frame, scene.target)
            seconds.append(sum(update.timings_s.values()))
        truth = trial.referee.ground_truth_boxes()
    finally:
        trial.world.close()
    return _score(scene.name, truth, amov, max_px, min_px) | {
        "views": args.views,
        "unreachable_views": unreachable,
        "noise": bool(args.noise),
        "perception_profile": args.perception_profile,
        "box_fit": args.box_fit,
        "extent_percentile": args.extent_percentile,
        "mean_update_s": float(np.mean(seconds)) if seconds else None,
    }


def _parse_confusions(items: list[str]) -> dict[str, str]:
    """``["pringles can=red can"]`` -> ``{"pringles can": "red can"}``."""
    out = {}
    for item in items:
        true, sep, said = item.partition("=")
        if not sep or not true.strip() or not said.strip():
            raise UserInputError(f"--confuse {item!r}: expected TRUE=SAID, e.g. 'pringles can=red can'")
        out[true.strip()] = said.strip()
    return out


def _score(scene_name: str, truth: dict, amov: Any, max_px: dict[str, int], min_px: int) -> dict[str, Any]:
    from visograsp_bt.perception.box_metrics import box_iou
    from visograsp_bt.perception.labels import label_similarity

    rows = []
    for label, box in truth.items():
        seen = max_px.get(label, 0) >= min_px
        named = [
            o
            for o in amov.objects.objects()
            if label_similarity(label, o.label) >= MATCH_MIN_SIMILARITY
            or label in amov.objects.label_votes(o.object_id)
        ]
        est = min(
            named, key=lambda o: float(np.linalg.norm(o.box.center_world - box.center_world)), default=None
        )
        row: dict[str, Any] = {
            "label": label,
            "seen": seen,
            "max_visible_px": max_px.get(label, 0),
            "estimate_label": None,
            "n_views": 0,
            "center_error_m": None,
            "iou": None,
            "box": None,
        }
        if est is not None:
            row.update(
                estimate_label=est.label,
                label_votes=amov.objects.label_votes(est.object_id),
                n_views=est.n_views,
                center_error_m=float(np.linalg.norm(est.box.center_world - box.center_world)),
                iou=box_iou(est.box, box),
                box=est.box.to_dict(),
            )
        rows.append(row)
    seen_rows = [r for r in rows if r["seen"]]
    matched = [r for r in seen_rows if r["iou"] is not None]
    return {
        "scene": scene_name,
        "objects": rows,
        "summary": {
            "label_recall": len(matched) / len(seen_rows) if seen_rows else 0.0,
            "mean_center_error_m": float(np.mean([r["center_error_m"] for r in matched]))
            if matched
            else float("nan"),
            "mean_iou": float(np.mean([r["iou"] for r in matched])) if matched else float("nan"),
            "max_center_error_m": float(np.max([r["center_error_m"] for r in matched]))
            if matched
            else float("nan"),
            "min_iou": float(np.min([r["iou"] for r in matched])) if matched else float("nan"),
            "objects_seen": len(seen_rows),
            "objects_in_list": len(amov.objects),
        },
    }


def _print_table(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=(
            f"AMOV3D on {report['scene']} ({report['views']} views, "
            f"noise {'on' if report['noise'] else 'off'}, {report['box_fit']} boxes)"
        )
    )
    for col in (
        "object",
        "seen",
        "max px",
        "estimated as",
        "views",
        "centre err (cm)",
        "IoU",
        "estimated extent (cm)",
    ):
        table.add_column(col)
    for r in report["objects"]:
        ext = " x ".join(f"{100 * v:.1f}" for v in r["box"]["extent_m"]) if r["box"] else "-"
        table.add_row(
            r["label"],
            "yes" if r["seen"] else "no",
            str(r["max_visible_px"]),
            r["estimate_label"] or "-",
            str(r["n_views"]),
            f"{100 * r['center_error_m']:.2f}" if r["center_error_m"] is not None else "-",
            f"{r['iou']:.2f}" if r["iou"] is not None else "-",
            ext,
        )
    console = Console()
    console.print(table)
    s = report["summary"]
    console.print(
        f"label recall {s['label_recall']:.2f}  mean centre error {100 * s['mean_center_error_m']:.2f} cm  "
        f"mean IoU {s['mean_iou']:.2f}  "
        f"(worst: {100 * s['max_center_error_m']:.2f} cm, IoU {s['min_iou']:.2f})"
        + (f"  unreachable views: {report['unreachable_views']}" if report["unreachable_views"] else "")
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``visograsp perceive``."""
    try:
        report = evaluate(args)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report))
    else:
        _print_table(report)
    return 0
