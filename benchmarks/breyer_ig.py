"""Benchmark of Breyer's next-best-view planning on a paper scene (prints one JSON object).

Run: ``.venv/bin/python -m benchmarks.breyer_ig [--scene paper-3-pringles] [--repeats 20]``.
On the scene's initial view it reports the median time of: integrating one frame into the TSDF
(:class:`TsdfVolume`: open3d integration plus the numpy copy of its grid), the IK reachability filter
of the candidate views, and one information-gain evaluation of all candidate views (and their ray
count), after one view and again after integrating a frame from every candidate view.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from behaviours.breyer import IntegrateTsdf, axis_aligned
from benchmarks.timing import median_ms
from drivers.pybullet.trial import SimTrial
from visograsp_bt.executive.sim_trial_run import privileged_target_boxes
from visograsp_bt.planning.information_gain import GainParams, box_rays, candidate_views, information_gain
from visograsp_bt.planning.tsdf import volume_around_box
from visograsp_bt.planning.view_motion import camera_to_tcp, ik_reachability
from visograsp_bt.scenes.resolve import resolve_scene

DEFAULTS = IntegrateTsdf.Params()
"""The volume's margins around the target box: the leaf's defaults."""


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
        volume = volume_around_box(
            lower,
            upper,
            margin_xy_m=DEFAULTS.margin_xy_m,
            margin_below_m=DEFAULTS.margin_below_m,
            margin_above_m=DEFAULTS.margin_above_m,
        )
        result: dict[str, Any] = {
            "scene": args.scene,
            "repeats": args.repeats,
            "image_px": [frame.intrinsics.width, frame.intrinsics.height],
            "voxels": list(volume.shape),
            "candidate_views": len(views),
            "reachability_filter_ms": round(reach_ms, 1),
            "integrate_ms": median_ms(lambda: volume.integrate(frame), args.repeats),
        }
        rays, _, _ = box_rays(views, frame.intrinsics, lower, upper, downsample=GainParams.downsample)
        result["rays_all_views"] = len(rays)

        def ig() -> object:
            return information_gain(volume, views, frame.intrinsics, lower, upper)

        result["ig_all_views_after_1_view_ms"] = median_ms(ig, args.repeats)
        result["gains_after_1_view"] = ig().tolist()  # type: ignore[attr-defined]
        for T in views:
            q = arm.solve_ik(camera_to_tcp(T, arm.T_tcp_camera))
            if q is not None:
                arm.teleport(q)
                volume.integrate(camera.capture())
        result["ig_all_views_after_all_views_ms"] = median_ms(ig, args.repeats)
        result["gains_after_all_views"] = ig().tolist()  # type: ignore[attr-defined]
    finally:
        trial.world.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
