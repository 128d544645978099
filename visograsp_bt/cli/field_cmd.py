"""``visograsp field``: look at and measure the V-NBV velocity field (paper §IV-C, Fig. 3).

* ``visograsp field plot --scene SCENE --out field.png`` draws the field of the scene's target and its
  High occluders (the nearest one alone, then all of them) with camera trajectories from several starts
  to their stagnation points. The boxes are the referee's ground truth of the settled scene (the figure
  says so): this is a picture of the method, not of perception.
* ``visograsp field eval --scene SCENE --json`` moves the wrist camera along the field through the
  simulated arm from the initial 45° view, with the boxes perceived by AMOV3D, and prints one JSON
  object: at least ``initial_visible_px``, ``nbv_visible_px`` (target pixels, referee), ``path_m``,
  ``steps``, ``reached_stagnation``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from visograsp_bt.cli.checks import check_output_file, seed_arg
from visograsp_bt.errors import UserInputError
from visograsp_bt.planning.velocity_field import DEFAULT_RADIUS_M
from visograsp_bt.scenes.resolve import SCENE_HELP

DEFAULT_SEED = 0
"""Trial seed (initial-view jitter, depth noise) when ``--seed`` is not given."""


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
"""Formats ``field plot --out`` can write (by suffix)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``field plot`` and ``field eval``."""
    parser = subparsers.add_parser("field", help="plot and evaluate the V-NBV velocity field")
    sub = parser.add_subparsers(dest="field_command", metavar="ACTION")
    sub.required = True
    plot = sub.add_parser("plot", help="draw the field, occluders and trajectories (paper Fig. 3) into a PNG")
    plot.add_argument("--scene", required=True, help=SCENE_HELP)
    plot.add_argument("--out", required=True, help="output PNG path")
    plot.add_argument("--seed", type=seed_arg, default=DEFAULT_SEED, help="trial seed (settling)")
    plot.add_argument(
        "--radius-m", type=float, default=None, help="R_s in metres (default 0.3, the public code's)"
    )
    plot.set_defaults(func=_plot)
    ev = sub.add_parser("eval", help="follow the field with the simulated arm; print the scores as JSON")
    ev.add_argument("--scene", required=True, help=SCENE_HELP)
    ev.add_argument(
        "--seed", type=seed_arg, default=DEFAULT_SEED, help="trial seed (initial-view jitter, noise)"
    )
    ev.add_argument(
        "--boxes",
        choices=("perception", "ground_truth"),
        default="perception",
        help="where the decision's boxes come from (default: AMOV3D perception)",
    )
    ev.add_argument(
        "--radius-m", type=float, default=None, help="R_s in metres (default 0.3, the public code's)"
    )
    ev.add_argument("--max-ticks", type=int, default=None, help="bound on 10 Hz control ticks")
    ev.add_argument("--json", action="store_true", help="print one JSON object (the default output too)")
    ev.set_defaults(func=_eval)


def _radius(args: argparse.Namespace) -> float:
    """``--radius-m`` checked, or the default R_s."""
    if args.radius_m is None:
        return DEFAULT_RADIUS_M
    if args.radius_m <= 0.0:
        raise UserInputError(f"--radius-m must be positive, got {args.radius_m}")
    return float(args.radius_m)


def _plot(args: argparse.Namespace) -> int:
    try:
        check_output_file("--out", Path(args.out), FIGURE_SUFFIXES)
        from drivers.pybullet.trial import SimTrial
        from visograsp_bt.cli.field_figure import FieldPanel, draw_field_figure
        from visograsp_bt.core.types import SceneObject
        from visograsp_bt.planning.rules import decide
        from visograsp_bt.planning.velocity_field import Hemisphere, VelocityField
        from visograsp_bt.scenes.resolve import resolve_scene

        scene, hidden = resolve_scene(args.scene)
        radius_m = _radius(args)
        trial = SimTrial.create(scene, seed=args.seed, hidden_target=hidden)
        scene = trial.scene
        try:
            boxes = trial.referee.ground_truth_boxes()
        finally:
            trial.world.close()
        objects = [
            SceneObject(i, lab, "", "", "", b, np.zeros((0, 3))) for i, (lab, b) in enumerate(boxes.items())
        ]
        target = next((o for o in objects if o.label == scene.target), None)
        if target is None:
            raise UserInputError(
                f"scene '{scene.name}': target '{scene.target}' is not on the table after settling"
            )
        decision = decide(objects, target.object_id)
        if not decision.high_occluder_ids:
            raise UserInputError(f"scene '{scene.name}': no object is High relative to '{scene.target}'")
        centre = np.asarray(target.box.center_world, dtype=float)
        sphere = Hemisphere(centre, radius_m)
        by_id = {o.object_id: o for o in objects}
        nearest = min(
            decision.proximal_high_ids or decision.high_occluder_ids,
            key=lambda i: float(np.linalg.norm(np.asarray(by_id[i].box.center_world) - centre)),
        )
        rows: list[tuple[tuple[int, ...], str]] = [((nearest,), "single occluder")]
        if len(decision.high_occluder_ids) > 1:
            rows.append((decision.high_occluder_ids, "all High occluders"))
        panels = []
        for ids, what in rows:
            occ = tuple(by_id[i].box for i in ids)
            names = ", ".join(by_id[i].label for i in ids)
            panels.append(FieldPanel(f"{what}: {names}", VelocityField.from_boxes(centre, occ, sphere), occ))
        paths = draw_field_figure(
            panels,
            target_box=target.box,
            suptitle=(
                f"V-NBV field, scene {scene.name}, target '{scene.target}' — boxes: GROUND TRUTH (referee), "
                f"R_s = {sphere.radius_m:.2f} m; red dot = start, star = stagnation (next-best view)"
            ),
            out_path=args.out,
        )
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    summary = {
        "out": args.out,
        "boxes_source": "ground_truth",
        "high_occluders": [by_id[i].label for i in decision.high_occluder_ids],
        "stagnated": [sum(p.reached_stagnation for p in row) for row in paths],
        "starts": len(paths[0]),
    }
    print(json.dumps(summary))
    return 0


def _eval(args: argparse.Namespace) -> int:
    try:
        from dataclasses import replace

        from visograsp_bt.cli.field_eval import EvalSettings, run_field_eval
        from visograsp_bt.scenes.resolve import resolve_scene

        scene, hidden = resolve_scene(args.scene)
        if hidden:
            raise UserInputError(
                f"field eval: '{args.scene}' chooses its target after settling; write it to a file with "
                "`visograsp scene generate` and pass the file"
            )
        settings = replace(EvalSettings(), radius_m=_radius(args))
        if args.max_ticks is not None:
            if args.max_ticks < 1:
                raise UserInputError(f"--max-ticks must be at least 1, got {args.max_ticks}")
            settings = replace(settings, max_ticks=args.max_ticks)
        result = run_field_eval(scene, seed=args.seed, boxes=args.boxes, settings=settings)
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0
