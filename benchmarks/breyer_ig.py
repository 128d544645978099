"""Benchmark of Breyer's next-best-view planning on a paper scene (prints one JSON object).

Run: ``.venv/bin/python -m benchmarks.breyer_ig [--scene paper-3-pringles] [--repeats 20]``.
On the scene's initial view it reports the median time of: integrating one frame into the numpy TSDF
(:class:`TsdfVolume`), the same integration with open3d's ``UniformTSDFVolume`` plus extracting its
grid (what a ray caster on open3d's volume would need every update), the IK reachability filter of the
candidate views, and one information-gain evaluation of all candidate views (rays, samples). The TSDF
is filled from the candidate views first, so the IG is measured on a partly observed volume, too.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from behaviours.breyer import axis_aligned
from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.transforms import invert
from visograsp_bt.core.types import RGBDFrame
from visograsp_bt.executive.sim_trial_run import privileged_target_boxes
from visograsp_bt.planning.information_gain import GainParams, box_rays, candidate_views, information_gain
from visograsp_bt.planning.tsdf import TsdfVolume, volume_around_box
from visograsp_bt.planning.view_motion import camera_to_tcp, ik_reachability
from visograsp_bt.scenes.resolve import resolve_scene

MARGINS_M = {"margin_xy_m": 0.15, "margin_below_m": 0.03, "margin_above_m": 0.10}
"""The volume's margins around the target box (IntegrateTsdf's defaults)."""


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return round(float(np.median(times)) * 1e3, 2)


def _open3d_integration(volume: TsdfVolume, frame: RGBDFrame) -> Callable[[], object] | str:
    """One open3d integration + grid extraction of the same frame, or why it cannot run."""
    try:
        import open3d as o3d
    except (ImportError, OSError) as exc:
        return f"open3d unavailable: {exc}"
    K = frame.intrinsics
    length = float(np.max(np.asarray(volume.shape)) * volume.voxel_size_m)
    depth = np.nan_to_num(frame.depth_m.astype(np.float32), nan=0.0)
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(np.ascontiguousarray(frame.color)),
        o3d.geometry.Image(depth),
        depth_scale=1.0,
        depth_trunc=3.0,
        convert_rgb_to_intensity=False,
    )
    intrinsic = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)

    def run() -> object:
        o3d_volume = o3d.pipelines.integration.UniformTSDFVolume(
            length=length,
            resolution=int(np.max(volume.shape)),
            sdf_trunc=volume.params.sdf_trunc_m,
            color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
            origin=volume.origin_world.reshape(3, 1),
        )
        o3d_volume.integrate(rgbd, intrinsic, invert(frame.T_world_camera))  # extrinsic = T_camera_world
        return o3d_volume.extract_volume_tsdf()

    return run


def main() -> None:
    """Measure and print the JSON figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="paper-3-pringles")
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    scene, _ = resolve_scene(args.scene)
    trial = SimTrial.create(scene, seed=0)
    try:
        arm, camera = trial.world.arm, trial.world.camera
        lower, upper = axis_aligned(privileged_target_boxes(trial)[trial.scene.target])
        reach = ik_reachability(arm.solve_ik, arm.T_tcp_camera)
        t0 = time.perf_counter()
        views = candidate_views(lower, upper, is_reachable=reach)
        reach_ms = (time.perf_counter() - t0) * 1e3
        frame = camera.capture()
        volume = volume_around_box(lower, upper, **MARGINS_M)
        result: dict[str, Any] = {
            "scene": args.scene,
            "repeats": args.repeats,
            "image_px": [frame.intrinsics.width, frame.intrinsics.height],
            "voxels": list(volume.shape),
            "candidate_views": len(views),
            "reachability_filter_ms": round(reach_ms, 1),
            "integrate_numpy_ms": _median_ms(lambda: volume.integrate(frame), args.repeats),
        }
        o3d_run = _open3d_integration(volume, frame)
        result["integrate_open3d_with_grid_ms"] = o3d_run if isinstance(o3d_run, str) else _median_ms(o3d_run, args.repeats)
        rays, _, _ = box_rays(views, frame.intrinsics, lower, upper, downsample=GainParams.downsample)
        result["rays_all_views"] = len(rays)

        def ig() -> object:
            return information_gain(volume, views, frame.intrinsics, lower, upper)

        result["ig_all_views_after_1_view_ms"] = _median_ms(ig, args.repeats)
        result["gains_after_1_view"] = ig().tolist()  # type: ignore[attr-defined]
        for T in views:
            q = arm.solve_ik(camera_to_tcp(T, arm.T_tcp_camera))
            if q is not None:
                arm.teleport(q)
                volume.integrate(camera.capture())
        result["ig_all_views_after_all_views_ms"] = _median_ms(ig, args.repeats)
        result["gains_after_all_views"] = ig().tolist()  # type: ignore[attr-defined]
    finally:
        trial.world.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
