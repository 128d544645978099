"""``visograsp scenes`` and ``visograsp scene show|generate``: list, look at and generate scene files.

SCENE arguments accept a bundled name (``paper-1-red-cup``), a path to a scene file, a random scene
``random-pile:SEED[:N]`` / ``random-packed:SEED[:N]`` (its target: the object least visible from the
initial view), or a generated hidden-target scene ``occluded:KIND:SEED``.

``scene show SCENE --json`` prints one JSON object (a contract)::

    {"scene": NAME, "target": LABEL,
     "objects": [{"label", "shape", "visible_px", "visible_percent", "target": bool}, ...]}

``visible_px`` counts the object's pixels in the initial view's segmentation, ``visible_percent`` is
100 * visible / unoccluded pixels (its silhouette with every other object removed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table

from visograsp_bt.cli.checks import seed_arg
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.occluded import OCCLUDED_KINDS
from visograsp_bt.scenes.resolve import SCENE_HELP, resolve_scene
from visograsp_bt.scenes.schema import bundled_scene_names, load_scene

SHOW_WIDTH_PX = 640
SHOW_HEIGHT_PX = 480
"""Default resolution of the images ``scene show`` writes."""

MIN_TABLE_WIDTH = 110
"""Console width for tables when the terminal is narrower or output is piped (80 by default)."""

SEGMENTATION_SEED = 7
"""Seed of the colour palette of segmentation images (stable colours from run to run)."""


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``scenes`` and ``scene show|generate``."""
    listing = subparsers.add_parser("scenes", help="list the bundled scenes")
    listing.set_defaults(func=list_scenes)
    parser = subparsers.add_parser("scene", help="look at or generate a scene")
    sub = parser.add_subparsers(dest="scene_command", metavar="ACTION")
    sub.required = True
    show = sub.add_parser(
        "show", help="settle a scene and write the initial wrist view (color, depth, segmentation)"
    )
    show.add_argument("scene", help=SCENE_HELP)
    show.add_argument(
        "--out", type=Path, help="directory for color.png, depth.png, segmentation.png (none written without)"
    )
    show.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    show.add_argument("--seed", type=seed_arg, default=0, help="trial seed (initial-view jitter)")
    show.add_argument("--width", type=int, default=SHOW_WIDTH_PX, help="image width (px)")
    show.add_argument("--height", type=int, default=SHOW_HEIGHT_PX, help="image height (px)")
    show.set_defaults(func=show_scene)
    gen = sub.add_parser(
        "generate",
        help="write a generated scene file: a random pile/packed scene (target: the least visible object) "
        "or a hidden-target scene (occluded --kind KIND)",
    )
    gen.add_argument("kind", choices=["pile", "packed", "occluded"], help="clutter type (VGN) or occluded")
    gen.add_argument(
        "--kind", dest="occluded_kind", choices=OCCLUDED_KINDS, help="occluded: how the target is hidden"
    )
    gen.add_argument("--seed", type=seed_arg, default=0, help="random seed")
    gen.add_argument("--objects", type=int, help="number of objects (pile/packed; default 6)")
    gen.add_argument("--out", type=Path, required=True, help="scene file to write (YAML)")
    gen.set_defaults(func=generate_scene)


def list_scenes(args: argparse.Namespace) -> int:
    """Print the bundled scenes with their targets and descriptions."""
    table = Table(title="Bundled scenes")
    for col in ("name", "target", "objects", "description"):
        table.add_column(col)
    try:
        for name in bundled_scene_names():
            scene = load_scene(name)
            table.add_row(name, scene.target, str(len(scene.objects)), scene.description)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    _console().print(table)
    print("Random scenes: random-pile:SEED[:N], random-packed:SEED[:N] (N <= 40)")
    print(f"Hidden-target scenes: occluded:KIND:SEED, KIND one of {', '.join(OCCLUDED_KINDS)}")
    return 0


def _console() -> Console:
    return Console(width=max(Console().width, MIN_TABLE_WIDTH))


def depth_image(depth_m: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Colour-mapped depth (near: warm, far: cool), invalid pixels black; BGR for cv2."""
    valid = depth_m > 0
    out = np.zeros((*depth_m.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = float(depth_m[valid].min()), float(depth_m[valid].max())
        scaled = np.zeros(depth_m.shape, dtype=np.uint8)
        scaled[valid] = (255.0 * (1.0 - (depth_m[valid] - lo) / max(hi - lo, 1e-6))).astype(np.uint8)
        out[valid] = cv2.applyColorMap(scaled, cv2.COLORMAP_JET)[valid]
    return out


def segmentation_image(instance_ids: NDArray[np.int32]) -> NDArray[np.uint8]:
    """One random (seeded) colour per instance, background black; BGR for cv2."""
    palette = np.random.default_rng(SEGMENTATION_SEED).integers(
        60, 256, size=(int(instance_ids.max()) + 2, 3)
    )
    out = np.zeros((*instance_ids.shape, 3), dtype=np.uint8)
    mask = instance_ids >= 0
    out[mask] = palette[instance_ids[mask]].astype(np.uint8)
    return out


def show_scene(args: argparse.Namespace) -> int:
    """Settle the scene, write the initial wrist view, print objects and their visible pixels."""
    from drivers.pybullet.camera import SimCameraConfig
    from drivers.pybullet.scene_builder import visibility
    from drivers.pybullet.trial import SimTrial
    from drivers.pybullet.world import SimWorldConfig

    try:
        scene, hidden = resolve_scene(args.scene)
        config = SimWorldConfig(camera=SimCameraConfig(width_px=args.width, height_px=args.height))
        trial = SimTrial.create(scene, seed=args.seed, world_config=config, hidden_target=hidden)
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    try:
        camera = trial.world.camera
        frame = camera.capture()
        seg = camera.last_segmentation()
        vis = visibility(trial.world.client_id, trial.spawned, frame.T_world_camera, camera.intrinsics)
        pixels = trial.referee.visible_pixels(seg.instance_ids)
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(args.out / "color.png"), cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(args.out / "depth.png"), depth_image(frame.depth_m))
            cv2.imwrite(str(args.out / "segmentation.png"), segmentation_image(seg.instance_ids))
        boxes = trial.referee.ground_truth_boxes()
    finally:
        trial.world.close()
    scene = trial.scene
    if args.json:
        objects = [
            {
                "label": obj.label,
                "shape": obj.shape,
                "visible_px": pixels[obj.label],
                "visible_percent": round(100.0 * vis[obj.label].fraction, 1),
                "target": obj.label == scene.target,
            }
            for obj in scene.objects
        ]
        print(json.dumps({"scene": scene.name, "target": scene.target, "objects": objects}))
        return 0
    print(f"{scene.name}: {scene.description}")
    table = Table(title=f"target: '{scene.target}'")
    for col in ("label", "shape", "colour", "centre x y z (m)", "visible px", "visible %"):
        table.add_column(col, justify="right" if "px" in col or "%" in col else "left", no_wrap=True)
    for obj in scene.objects:
        c = boxes[obj.label].center_world
        mark = " (target)" if obj.label == scene.target else ""
        table.add_row(
            f"{obj.label}{mark}",
            obj.shape,
            obj.color_name,
            f"{c[0]:+.2f} {c[1]:+.2f} {c[2]:+.2f}",
            str(pixels[obj.label]),
            f"{100.0 * vis[obj.label].fraction:.0f}",
        )
    _console().print(table)
    report = trial.settle_report
    written = (
        f"images {args.width}x{args.height} written to {args.out}" if args.out else "no images (no --out)"
    )
    print(f"settled in {report.sim_time_s:.2f} s sim time (at rest: {report.at_rest}); {written}")
    return 0


def generate_scene(args: argparse.Namespace) -> int:
    """Generate a scene (random: hidden target chosen by rendering; occluded: checked), write it as a file."""
    from drivers.pybullet.trial import SimTrial

    try:
        if args.kind == "occluded":
            if args.occluded_kind is None:
                raise UserInputError(f"occluded: --kind is required ({', '.join(OCCLUDED_KINDS)})")
            if args.objects is not None:
                raise UserInputError("--objects: occluded scenes choose their own count (4-12)")
            scene, _ = resolve_scene(f"occluded:{args.occluded_kind}:{args.seed}")
            header = f"# Generated hidden-target scene (kind {args.occluded_kind}, seed {args.seed}).\n"
        else:
            if args.occluded_kind is not None:
                raise UserInputError(f"--kind is for occluded scenes, not {args.kind}")
            objects = 6 if args.objects is None else args.objects
            if objects < 1:
                raise UserInputError(f"--objects: need at least one object, got {objects}")
            scene, _ = resolve_scene(f"random-{args.kind}:{args.seed}:{objects}")
            trial = SimTrial.create(scene, seed=args.seed, hidden_target=True)
            trial.world.close()
            scene = trial.scene
            header = (
                f"# Random {args.kind} scene (seed {args.seed}); "
                "target: the object least visible from the initial view.\n"
            )
    except UserInputError as exc:
        print(f"visograsp: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header + scene.to_yaml(), encoding="utf-8")
    print(f"wrote {args.out} (target '{scene.target}', {len(scene.objects)} objects)")
    return 0
