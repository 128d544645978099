"""Which wrist-camera views on the hemispheres around the table can the arm reach (prints JSON).

Run: ``.venv/bin/python -m benchmarks.reachability [--base-x -0.75 ...]``. For each robot base position
it tries, for view centres within ``CENTRE_RADIUS_M`` of the table centre, camera poses from
:func:`visograsp_bt.core.views.view_on_sphere` (radii 0.3-0.5 m, elevations 30-89 deg, all azimuths):
a view counts as reachable when :meth:`SimArm.solve_ik` finds joints for the TCP pose that carries the
camera there and, at those joints, no robot link touches a 0.8 x 0.8 m table. Reports the reachable
fraction overall, per elevation and per azimuth.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
import pybullet as pb

from drivers.pybullet.world import SimWorld, SimWorldConfig
from visograsp_bt.core.views import view_on_sphere

CENTRE_RADIUS_M = 0.25
"""View centres lie on the table centre and on a circle of this radius around it."""
CENTRE_HEIGHT_M = 0.05
"""Height of the view centres above the table top (object middles)."""
NUM_RING_CENTRES = 8
RADII_M = (0.3, 0.4, 0.5)
ELEVATIONS_DEG = (30.0, 45.0, 60.0, 75.0, 89.0)
AZIMUTHS_DEG = tuple(float(a) for a in range(0, 360, 30))
TABLE_HALF_EXTENTS_M = (0.4, 0.4, 0.02)


def _centres() -> list[np.ndarray]:
    ring = [
        np.array([CENTRE_RADIUS_M * np.cos(a), CENTRE_RADIUS_M * np.sin(a), CENTRE_HEIGHT_M])
        for a in np.linspace(0.0, 2 * np.pi, NUM_RING_CENTRES, endpoint=False)
    ]
    return [np.array([0.0, 0.0, CENTRE_HEIGHT_M]), *ring]


def _touches_table(world: SimWorld, table: int, q: np.ndarray) -> bool:
    world.teleport_to_joints(q)
    pb.performCollisionDetection(physicsClientId=world.client_id)
    return len(pb.getContactPoints(world.robot_body_id, table, physicsClientId=world.client_id)) > 0


def reachability(base_x_m: float) -> dict[str, object]:
    """Reachable fractions of the view grid for a base at ``(base_x_m, 0, 0)``."""
    world = SimWorld(replace(SimWorldConfig(), base_position_world=(base_x_m, 0.0, 0.0)), seed=0)
    col = pb.createCollisionShape(
        pb.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS_M, physicsClientId=world.client_id
    )
    table = pb.createMultiBody(
        0, col, -1, basePosition=[0, 0, -TABLE_HALF_EXTENTS_M[2]], physicsClientId=world.client_id
    )
    home = np.asarray(world.config.home_joints_rad)
    by_el: dict[float, list[bool]] = {e: [] for e in ELEVATIONS_DEG}
    by_az: dict[float, list[bool]] = {a: [] for a in AZIMUTHS_DEG}
    by_radius: dict[float, list[bool]] = {r: [] for r in RADII_M}
    ik_times = []
    for centre in _centres():
        for radius in RADII_M:
            for el in ELEVATIONS_DEG:
                for az in AZIMUTHS_DEG:
                    T_world_tcp = world.camera_pose_to_tcp(view_on_sphere(centre, radius, el, az))
                    t0 = time.perf_counter()
                    q = world.arm.solve_ik(T_world_tcp, home)
                    ik_times.append(time.perf_counter() - t0)
                    ok = q is not None and not _touches_table(world, table, q)
                    by_el[el].append(ok)
                    by_az[az].append(ok)
                    by_radius[radius].append(ok)
    world.close()
    everything = [v for vs in by_el.values() for v in vs]
    return {
        "base_x_m": base_x_m,
        "views": len(everything),
        "reachable_fraction": round(float(np.mean(everything)), 3),
        "by_radius_m": {str(k): round(float(np.mean(v)), 3) for k, v in by_radius.items()},
        "by_elevation_deg": {str(k): round(float(np.mean(v)), 3) for k, v in by_el.items()},
        "by_azimuth_deg": {str(k): round(float(np.mean(v)), 3) for k, v in by_az.items()},
        "ik_median_ms": round(1e3 * float(np.median(ik_times)), 2),
        "ik_max_ms": round(1e3 * float(np.max(ik_times)), 2),
    }


def main() -> None:
    """Print the reachability of each requested base position as one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base-x", type=float, nargs="+", default=[SimWorldConfig().base_position_world[0]])
    for base_x in parser.parse_args().base_x:
        print(json.dumps(reachability(base_x)))


if __name__ == "__main__":
    main()
