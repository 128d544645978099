"""The geometric backend's table plane and clustering against the libraries we ship (prints one JSON line).

Run from the repository root: ``.venv/bin/python -m benchmarks.geometric [--scene NAME]``. Frames are
rendered along the ``visograsp perceive`` view path (as :mod:`benchmarks.perception`); for each frame
the world points of valid depth are fitted with a table plane by our RANSAC
(:func:`~visograsp_bt.perception.geometric.fit_table_plane`) and by open3d's ``segment_plane`` (same
inlier distance and hypotheses, then the same least-squares refinement), and the voxel centres above the
plane are clustered by our :func:`~visograsp_bt.perception.lifting.euclidean_clusters`, scikit-learn's
``DBSCAN(min_samples=1)`` and open3d's ``cluster_dbscan(min_points=1)`` (all three: connected components
of the radius graph). It reports median and p99 times (wall and CPU) per method and whether the
results agree with ours (plane normal angle, offset; identical partitions). AMOV3D's lifting clusters
each object's downsampled cloud with :func:`euclidean_clusters` too: those smaller sets are timed apart
(``lifting_cluster_*``). Single-threaded.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from functools import partial  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from benchmarks.perception import DEFAULT_SCENE, _frames  # noqa: E402
from visograsp_bt.core.transforms import apply  # noqa: E402
from visograsp_bt.core.types import RGBDFrame  # noqa: E402
from visograsp_bt.perception.geometric import GeometricParams, fit_table_plane  # noqa: E402
from visograsp_bt.perception.lifting import LiftingParams, euclidean_clusters, voxel_downsample  # noqa: E402

REPEATS = 5
"""Timed calls per frame and method."""


def _points(frame: RGBDFrame, p: GeometricParams) -> NDArray[np.float64]:
    d = frame.depth_m.astype(np.float64)
    v, u = np.nonzero(np.isfinite(d) & (d > 0) & (d < p.max_range_m))
    z = d[v, u]
    k = frame.intrinsics
    cam = np.column_stack([(u + 0.5 - k.cx) * z / k.fx, (v + 0.5 - k.cy) * z / k.fy, z])
    return apply(frame.T_world_camera, cam)


def _open3d_plane(points: NDArray[np.float64], p: GeometricParams) -> tuple[NDArray[np.float64], float]:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    model, _ = cloud.segment_plane(p.plane_distance_m, 3, p.ransac_iterations)
    n = np.asarray(model[:3], dtype=float)
    d = float(model[3]) / np.linalg.norm(n)
    n = n / np.linalg.norm(n)
    if n[2] < 0:
        n, d = -n, -d
    inliers = points[np.abs(points @ n + d) < p.plane_distance_m]
    centroid = inliers.mean(axis=0)
    _, _, vt = np.linalg.svd(inliers - centroid, full_matrices=False)
    n = vt[2] if vt[2, 2] >= 0 else -vt[2]
    return n, -float(n @ centroid)


def _sklearn_clusters(centres: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
    from sklearn.cluster import DBSCAN

    return np.asarray(DBSCAN(eps=radius_m, min_samples=1).fit_predict(centres), dtype=np.int64)


def _open3d_clusters(centres: NDArray[np.float64], radius_m: float) -> NDArray[np.int64]:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    return np.asarray(cloud.cluster_dbscan(eps=radius_m, min_points=1), dtype=np.int64)


def _lifting_sized(
    frame: RGBDFrame, ids: NDArray[np.int32], lift: LiftingParams, timed: Callable[..., Any],
    same: dict[str, int],
) -> None:
    """Cluster each object's downsampled cloud as AMOV3D's lifting does (its sizes and radius)."""
    d = frame.depth_m.astype(np.float64)
    k = frame.intrinsics
    for oid in np.unique(ids[ids >= 0]):
        v, u = np.nonzero((ids == oid) & np.isfinite(d) & (d > 0))
        if len(v) < lift.min_points:
            continue
        z = d[v, u]
        cam = np.column_stack([(u + 0.5 - k.cx) * z / k.fx, (v + 0.5 - k.cy) * z / k.fy, z])
        pts = voxel_downsample(apply(frame.T_world_camera, cam), lift.voxel_size_m)
        r = lift.cluster_radius_m
        mine = timed("lifting_cluster_ours", partial(euclidean_clusters, pts, r))
        o3 = timed("lifting_cluster_open3d_dbscan", partial(_open3d_clusters, pts, r))
        same["lifting_open3d_dbscan"] = same.get("lifting_open3d_dbscan", 0) + int(_same_partition(mine, o3))
        same["lifting_objects"] = same.get("lifting_objects", 0) + 1


def _same_partition(a: NDArray[np.int64], b: NDArray[np.int64]) -> bool:
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


def _time(fn: Callable[[], Any]) -> tuple[list[float], list[float], Any]:
    wall, cpu, out = [], [], None
    for _ in range(REPEATS):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return wall, cpu, out


def _stats(values: list[float]) -> dict[str, float]:
    ms = np.asarray(values) * 1e3
    return {"median_ms": round(float(np.median(ms)), 2), "p99_ms": round(float(np.percentile(ms, 99)), 2)}


def main() -> None:
    """Print one JSON line comparing the methods."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default=DEFAULT_SCENE)
    args = parser.parse_args()
    p = GeometricParams()
    scene, _, frames = _frames(args.scene)
    times: dict[str, tuple[list[float], list[float]]] = {}
    angle_deg, offset_mm, same = [], [], {"sklearn_dbscan": 0, "open3d_dbscan": 0}

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        wall, cpu, out = _time(fn)
        w, c = times.setdefault(name, ([], []))
        w.extend(wall)
        c.extend(cpu)
        return out

    lift = LiftingParams()
    for frame, seg in frames:
        pts = _points(frame, p)
        _lifting_sized(frame, seg.instance_ids, lift, timed, same)
        ours = timed("plane_ours", partial(fit_table_plane, pts, params=p))
        theirs = timed("plane_open3d", partial(_open3d_plane, pts, p))
        if ours is not None:
            angle_deg.append(float(np.degrees(np.arccos(np.clip(ours[0] @ theirs[0], -1.0, 1.0)))))
            offset_mm.append(abs(ours[1] - theirs[1]) * 1e3)
            n, off = ours
            above = pts[pts @ n + off > p.min_height_m]
            keys = np.unique(np.floor(above / p.voxel_size_m).astype(np.int64), axis=0)
            centres = (keys + 0.5) * p.voxel_size_m
            mine = timed("cluster_ours", partial(euclidean_clusters, centres, p.cluster_radius_m))
            sk = timed("cluster_sklearn_dbscan", partial(_sklearn_clusters, centres, p.cluster_radius_m))
            o3 = timed("cluster_open3d_dbscan", partial(_open3d_clusters, centres, p.cluster_radius_m))
            same["sklearn_dbscan"] += int(_same_partition(mine, sk))
            same["open3d_dbscan"] += int(_same_partition(mine, o3))
    result: dict[str, Any] = {"scene": scene, "frames": len(frames), "repeats": REPEATS}
    for name, (wall, cpu) in times.items():
        result[name] = {**_stats(wall), "cpu": _stats(cpu)}
    result["plane_open3d_vs_ours"] = {
        "max_angle_deg": round(max(angle_deg), 3),
        "max_offset_mm": round(max(offset_mm), 3),
    }
    result["clusters_identical"] = same
    print(json.dumps(result))


if __name__ == "__main__":
    main()
