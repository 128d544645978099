"""Benchmark of the safety layer's checks (prints one JSON object): what ``SafeArm`` adds per command.

Run: ``.venv/bin/python -m benchmarks.safety [--repeats 2000]``.
The wrapped arm is the fake arm (sends nothing, costs nothing); joint moves are checked along their
joint-space path with the UR10e kinematics of ``drivers.pybullet.kinematics`` (on the robot the
controller's ``getForwardKinematics`` is used instead, one RTDE round trip per path sample, which this
does not measure). Reports median and p99 wall time and the median CPU time of: a joint move (limits
and the path through the workspace box), a linear pose move (box), a twist (speed caps and the box one
tick ahead), and a fault poll of three devices.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from drivers.fake import FakeWorld
from drivers.pybullet.ik import IK_SEEDS_RAD
from drivers.pybullet.kinematics import forward_kinematics
from drivers.safety import PATH_SAMPLES, SafeArm, safety_limits_from_cell
from visograsp_bt.cell.schema import load_cell
from visograsp_bt.core.transforms import make_transform
from visograsp_bt.core.types import JointState


def _figures(fn: Callable[[], object], repeats: int) -> dict[str, float]:
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return {
        "median_us": round(1e6 * float(np.median(wall)), 1),
        "p99_us": round(1e6 * float(np.percentile(wall, 99)), 1),
        "cpu_median_us": round(1e6 * float(np.median(cpu)), 1),
    }


def main() -> None:
    """Measure and print the JSON figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args()
    cell = load_cell("cells/example.yaml").cell
    T_world_base = cell.T_world_base()
    world = FakeWorld()
    q_start, q_view = np.asarray(IK_SEEDS_RAD[1]), np.radians(cell.joints.start_view_deg)
    world.arm.joint_state = lambda: JointState(q_start)  # type: ignore[method-assign]
    world.arm._tcp = forward_kinematics(q_start, T_world_base)
    safe = SafeArm(
        world.arm,
        safety_limits_from_cell(cell),
        watch=(world.gripper, world.camera),
        forward_kinematics=lambda q: forward_kinematics(q, T_world_base),
        log=lambda line: None,
    )
    T_line = make_transform(t=[0.0, 0.0, 0.3])
    accepted = {
        "joint_move": safe.move_to_joints(q_view).error.name,
        "linear_pose_move": safe.move_to_pose(T_line, linear=True).error.name,
        "twist": safe.command_velocity(np.array([0.05, 0.0, 0.0]), np.zeros(3)).error.name,
    }
    figures = {
        "joint_move": _figures(lambda: safe.move_to_joints(q_view), args.repeats),
        "linear_pose_move": _figures(lambda: safe.move_to_pose(T_line, linear=True), args.repeats),
        "twist": _figures(
            lambda: safe.command_velocity(np.array([0.05, 0.0, 0.0]), np.zeros(3)), args.repeats
        ),
        "fault_poll": _figures(safe.poll, args.repeats),
    }
    print(json.dumps({"repeats": args.repeats, "path_samples": PATH_SAMPLES, "errors": accepted, **figures}))


if __name__ == "__main__":
    main()
