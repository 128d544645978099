"""``visograsp grasps data``: physics-labelled training data for the learned grasp generator.

Scenes are named as everywhere (``random-pile:SEED``, ``occluded:KIND:SEED``, bundled names, files)
or ``isolated:CLASS:SEED`` / ``pair:CLASS:SEED`` (a ``grasps eval`` class alone or beside a
neighbour, drawn with SEED). Scene i is labelled with seed ``--seed + i``; each scene becomes one shard
``OUT/<scene>__s<seed>.npz``; existing shards are kept with ``--resume`` (and refused without it).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from visograsp_bt.cli.checks import seed_arg
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.learning.shards import View, shard_name, write_manifest, write_shard
from visograsp_bt.scenes.schema import Scene

EVAL_LAYOUTS = {"isolated": "alone", "pair": "pair"}
"""Scene-name prefixes of single ``grasps eval`` classes and their layout."""


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``grasps data``."""
    p = sub.add_parser("data", help="physics-labelled training data (compressed shards + manifest.json)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--scenes",
        nargs="+",
        required=True,
        help="scene names: random-pile:SEED, occluded:KIND:SEED, isolated:CLASS:SEED, pair:CLASS:SEED, ...",
    )
    p.add_argument("--views", type=int, default=3, help="views per scene (default 3)")
    p.add_argument("--seed", type=seed_arg, default=0, help="scene i is labelled with seed SEED + i")
    p.add_argument("--geometric", type=int, default=6, help="geometric candidates per view (default 6)")
    p.add_argument("--perturbed", type=int, default=6, help="perturbed candidates per view (default 6)")
    p.add_argument("--random", type=int, default=4, help="random candidates per view (default 4)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument(
        "--resume", action="store_true", help="keep existing shards, label only the missing scenes"
    )
    p.set_defaults(func=run_data)


def _eval_class(name: str) -> tuple[str, str, int] | None:
    """(class, layout, seed) of ``isolated:CLASS:SEED`` / ``pair:CLASS:SEED``; None for other names.

    Raises:
        UserInputError: the prefix matches but the class or seed does not.

    """
    from visograsp_bt.cli.grasps_cmd import CLASSES

    prefix, _, rest = name.partition(":")
    if prefix not in EVAL_LAYOUTS:
        return None
    cls, _, seed = rest.partition(":")
    if cls not in CLASSES or not seed.isdigit():
        raise UserInputError(f"scene '{name}': expected {prefix}:CLASS:SEED with CLASS in {list(CLASSES)}")
    return cls, EVAL_LAYOUTS[prefix], int(seed)


def check_data_scene(name: str) -> None:
    """Check a data-scene name without generating anything (UserInputError when it is bad)."""
    if _eval_class(name) is None:
        from visograsp_bt.scenes.resolve import check_scene_name

        check_scene_name(name)


def scene_from_name(name: str) -> tuple[Scene, bool]:
    """The scene a data-scene name stands for, and whether its target is chosen after settling."""
    parsed = _eval_class(name)
    if parsed is not None:
        from visograsp_bt.cli.grasps_cmd import make_scene

        cls, layout, seed = parsed
        return make_scene(cls, layout, seed, np.random.default_rng(seed)), False
    from visograsp_bt.scenes.resolve import resolve_scene

    return resolve_scene(name)


def label_one(job: tuple[str, int, int, dict[str, Any]]) -> tuple[str, int, list[View] | str, float]:
    """Label one scene (a worker's task): (name, seed, views or the reason it was skipped, CPU s)."""
    from drivers.pybullet.grasp_labels import LabelSettings, label_scene

    name, seed, n_views, settings = job
    t0 = time.process_time()
    try:
        scene, hidden = scene_from_name(name)
        samples = label_scene(scene, seed, n_views, settings=LabelSettings(**settings), hidden_target=hidden)
    except UserInputError as err:
        return name, seed, str(err), time.process_time() - t0
    return name, seed, [asdict(s) for s in samples], time.process_time() - t0


def run_data(args: argparse.Namespace) -> int:
    """``visograsp grasps data``."""
    try:
        if args.views < 1 or args.workers < 1 or min(args.geometric, args.perturbed, args.random) < 0:
            raise UserInputError("--views and --workers must be at least 1, candidate counts at least 0")
        out = Path(args.out)
        jobs_all = [(name, args.seed + i) for i, name in enumerate(args.scenes)]
        existing = [out / shard_name(n, s) for n, s in jobs_all if (out / shard_name(n, s)).exists()]
        if existing and not args.resume:
            raise UserInputError(
                f"--out {out}: {len(existing)} shard(s) exist (e.g. {existing[0].name}); pass --resume"
            )
        for name, _ in jobs_all:
            check_data_scene(name)
        out.mkdir(parents=True, exist_ok=True)
    except UserInputError as err:
        print(f"visograsp: {err}", file=sys.stderr)
        return 2
    settings = {"geometric": args.geometric, "perturbed": args.perturbed, "random": args.random}
    label_settings = {"n_geometric": args.geometric, "n_perturbed": args.perturbed, "n_random": args.random}
    manifest_settings = {**settings, "views": args.views, "seed": args.seed, "scenes": list(args.scenes)}
    todo = [(n, s, args.views, label_settings) for n, s in jobs_all if not (out / shard_name(n, s)).exists()]
    skipped: dict[str, str] = {}
    print(f"grasps data: {len(todo)} scene(s) to label, {len(jobs_all) - len(todo)} done", file=sys.stderr)
    t0, cpu = time.time(), 0.0

    def done(i: int, result: tuple[str, int, list[View] | str, float]) -> None:
        nonlocal cpu
        name, seed, views, cpu_s = result
        cpu += cpu_s
        if isinstance(views, str):
            skipped[name] = views
            msg = f"skipped ({views})"
        else:
            write_shard(out / shard_name(name, seed), name, seed, views)
            n = sum(len(v["success"]) for v in views)
            k = sum(int(v["success"].sum()) for v in views)
            msg = f"{len(views)} view(s), {k}/{n} successes"
            write_manifest(out, manifest_settings, skipped)
        print(f"[{i + 1}/{len(todo)}] {name} (seed {seed}): {msg}  {time.time() - t0:.0f} s", file=sys.stderr)

    if args.workers == 1:
        for i, job in enumerate(todo):
            done(i, label_one(job))
    else:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            for i, result in enumerate(pool.imap_unordered(label_one, todo)):
                done(i, result)
    manifest = write_manifest(out, manifest_settings, skipped)
    t = manifest["totals"]
    print(
        f"grasps data: {t['views']} views, {t['candidates']} candidates, {t['successes']} successes "
        f"({t['success_rate']:.0%}); labelling CPU {cpu:.0f} s, wall {time.time() - t0:.0f} s",
        file=sys.stderr,
    )
    return 0
