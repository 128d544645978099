"""Compressed .npz shards of physics-labelled views and the dataset's manifest.

One shard holds every view of one scene: per view the kept surface cloud (points, normals, camera
pose), the executed candidates (point index, baseline, width, bin, source, executed, success) and the
geometric generator's own grasps on that view. ``manifest.json`` lists the shards with their seeds and
counts and the label balance per candidate source.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from visograsp_bt.errors import UserInputError

View = dict[str, NDArray[Any]]
"""One view's arrays by field name (see :class:`drivers.pybullet.grasp_labels.ViewSample`)."""

VIEW_FIELDS: tuple[str, ...] = (
    "points",
    "normals",
    "T_world_camera",
    "point_index",
    "baseline",
    "width",
    "bin",
    "source",
    "success",
    "executed",
    "geo_point_index",
    "geo_baseline",
    "geo_width",
    "geo_approach",
    "geo_quality",
)
"""Arrays stored per view."""

SOURCE_NAMES: tuple[str, ...] = ("geometric", "perturbed", "random")
"""Candidate sources by index (``source`` field)."""

MANIFEST = "manifest.json"
FORMAT = "visograsp-grasp-data/1"


def shard_name(scene: str, seed: int) -> str:
    """File name of the shard of ``scene`` drawn with ``seed`` (safe characters only)."""
    return f"{re.sub(r'[^A-Za-z0-9_-]+', '_', scene)}__s{seed}.npz"


def write_shard(path: Path, scene: str, seed: int, views: list[View]) -> None:
    """Write one scene's views (compressed; written to a temporary file, then renamed)."""
    arrays: dict[str, NDArray[Any]] = {
        "meta": np.array(json.dumps({"scene": scene, "seed": seed, "views": len(views)}))
    }
    for i, view in enumerate(views):
        for name in VIEW_FIELDS:
            arrays[f"v{i}_{name}"] = np.asarray(view[name])
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]
    tmp.replace(path)


def read_shard(path: Path) -> tuple[dict[str, Any], list[View]]:
    """(meta, views) of a shard.

    Raises:
        UserInputError: the file is not a readable shard of this format.

    """
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            views = [{name: data[f"v{i}_{name}"] for name in VIEW_FIELDS} for i in range(int(meta["views"]))]
    except (OSError, KeyError, ValueError) as err:
        raise UserInputError(f"grasp data shard '{path}': unreadable ({err})") from err
    return meta, views


def shard_counts(views: list[View]) -> dict[str, Any]:
    """Views, candidates, executed and successes (per source) of one shard."""
    out: dict[str, Any] = {"views": len(views), "points": 0, "candidates": 0, "executed": 0, "successes": 0}
    per = {name: {"candidates": 0, "successes": 0} for name in SOURCE_NAMES}
    for v in views:
        out["points"] += int(len(v["points"]))
        out["candidates"] += int(len(v["success"]))
        out["executed"] += int(v["executed"].sum())
        out["successes"] += int(v["success"].sum())
        for k, name in enumerate(SOURCE_NAMES):
            sel = v["source"] == k
            per[name]["candidates"] += int(sel.sum())
            per[name]["successes"] += int(v["success"][sel].sum())
    out["per_source"] = per
    return out


def write_manifest(out_dir: Path, settings: dict[str, Any], skipped: dict[str, str]) -> dict[str, Any]:
    """Rebuild ``manifest.json`` from the shards present; returns it.

    ``settings`` (one invocation's options) is appended to the ``runs`` of an existing manifest unless
    it is there already, so a resumed folder lists every invocation that wrote to it.
    """
    runs: list[dict[str, Any]] = []
    if (out_dir / MANIFEST).is_file():
        try:
            runs = list(json.loads((out_dir / MANIFEST).read_text()).get("runs", []))
        except (OSError, ValueError, AttributeError):
            runs = []
    if settings not in runs:
        runs.append(settings)
    shards = []
    totals: dict[str, Any] = {"views": 0, "points": 0, "candidates": 0, "executed": 0, "successes": 0}
    per = {name: {"candidates": 0, "successes": 0} for name in SOURCE_NAMES}
    for path in sorted(out_dir.glob("*.npz")):
        if path.name.endswith(".tmp.npz"):
            continue
        meta, views = read_shard(path)
        counts = shard_counts(views)
        shards.append({"file": path.name, "scene": meta["scene"], "seed": meta["seed"], **counts})
        for key in totals:
            totals[key] += counts[key]
        for name in SOURCE_NAMES:
            for key in ("candidates", "successes"):
                per[name][key] += counts["per_source"][name][key]
    for name in SOURCE_NAMES:
        c = per[name]["candidates"]
        per[name]["success_rate"] = per[name]["successes"] / c if c else 0.0  # type: ignore[assignment]
    totals["success_rate"] = totals["successes"] / totals["candidates"] if totals["candidates"] else 0.0
    manifest = {
        "format": FORMAT,
        "runs": runs,
        "shards": shards,
        "totals": totals,
        "per_source": per,
        "skipped": skipped,
    }
    (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return manifest


def load_dataset(data_dir: Path) -> list[tuple[str, View]]:
    """Every view of every shard in ``data_dir`` as (shard file, view), in file order.

    Raises:
        UserInputError: no manifest, or an unreadable shard.

    """
    if not (data_dir / MANIFEST).is_file():
        raise UserInputError(f"--data {data_dir}: no {MANIFEST} (write one with `visograsp grasps data`)")
    out: list[tuple[str, View]] = []
    for path in sorted(data_dir.glob("*.npz")):
        if path.name.endswith(".tmp.npz"):
            continue
        _, views = read_shard(path)
        out.extend((path.name, v) for v in views)
    return out
