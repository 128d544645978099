"""Physics labels of candidate contact grasps: close, lift and shake in a restored copy of the scene.

The training data of the learned generator (``visograsp grasps data``). Per scene the world is built
and settled once and its state saved (``pb.saveState``); per view the wrist camera's frame gives the
surface cloud the network will see at run time, and candidate grasps anchored at cloud points are
proposed (the geometric generator's, perturbed copies of them, random ones). Each candidate is
executed from a restored copy of the settled scene: the arm is put at the pre-grasp pose (10 cm back
along the approach), then the grasp primitive approaches, closes and lifts, and the held object is
shaken (a lateral move with a wrist turn, and back). The referee's verdict of a clean pick (one object lifted
and held, nothing else disturbed, no finger collision) is the label. The labeller reads ground truth
only through the referee, as the experimenter would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from drivers.grasp_execution import GraspExecution, GraspExecutionParams, GraspPhase
from drivers.pybullet.scene_builder import INITIAL_VIEW_RADIUS_M
from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.transforms import make_transform, rpy_deg_to_matrix
from visograsp_bt.core.types import GraspSet, RGBDFrame, approach_directions
from visograsp_bt.core.views import INITIAL_AZIMUTH_DEG, view_on_sphere
from visograsp_bt.grasping.geometric_generator import GeometricGraspGenerator
from visograsp_bt.grasping.gripper import ROBOTIQ_2F85_STROKE_M
from visograsp_bt.grasping.pointcloud import surface_cloud
from visograsp_bt.grasping.poses import PoseParams, grasp_pose, ranked_bins
from visograsp_bt.scenes.schema import Scene

SOURCE_GEOMETRIC, SOURCE_PERTURBED, SOURCE_RANDOM = 0, 1, 2
"""Where a candidate came from (stored per candidate)."""


@dataclass(frozen=True)
class LabelSettings:
    """How candidates are drawn and executed.

    Attributes:
        cloud_points: points of the surface cloud kept per view (random subset, what is stored).
        n_geometric: geometric grasps executed per view (the best by quality, then random ones).
        n_perturbed: perturbed copies of geometric grasps per view.
        n_random: random grasps per view (random point, baseline from its normal turned at random).
        perturb_angle_deg: largest rotation of a perturbed baseline (deg).
        perturb_bins: a perturbed grasp's approach bin lies within this many bins of its source's.
        perturb_shift_m: largest shift of a perturbed contact along the cloud (m).
        perturb_width_m: largest change of a perturbed width (m).
        min_width_m: smallest width of a random grasp (m).
        snap_m: a geometric contact farther than this from every kept cloud point is skipped (m).
        view_elevation_deg: (min, max) elevation of the data views (deg).
        view_azimuth_deg: (min, max) azimuth offset from the initial view's azimuth (deg).
        tick_s: sim time between updates of the grasp primitive (s).
        attempt_timeout_s: sim time after which an attempt counts as failed (s).
        lift_height_m: lift of the primitive (m; the referee counts 5 cm as lifted).
        shake_m: lateral amplitude of the shake (m).
        shake_turn_deg: wrist turn of the shake about the approach axis (deg).
        settle_s: sim time the object rests in the gripper after the shake (s).

    """

    cloud_points: int = 2048
    n_geometric: int = 6
    n_perturbed: int = 6
    n_random: int = 4
    perturb_angle_deg: float = 30.0
    perturb_bins: int = 2
    perturb_shift_m: float = 0.015
    perturb_width_m: float = 0.02
    min_width_m: float = 0.01
    snap_m: float = 0.015
    view_elevation_deg: tuple[float, float] = (30.0, 75.0)
    view_azimuth_deg: tuple[float, float] = (-40.0, 40.0)
    tick_s: float = 0.1
    attempt_timeout_s: float = 15.0
    lift_height_m: float = 0.08
    shake_m: float = 0.04
    shake_turn_deg: float = 30.0
    settle_s: float = 0.3


@dataclass(frozen=True)
class ViewSample:
    """One view's cloud and its labelled candidates.

    Attributes:
        points: (M, 3) surface cloud, world frame (m).
        normals: (M, 3) unit normals.
        T_world_camera: (4, 4) the camera pose of the view.
        point_index: (G,) cloud point each candidate's contact sits at.
        baseline: (G, 3) unit baseline of each candidate.
        width: (G,) width (m).
        bin: (G,) approach bin executed.
        source: (G,) SOURCE_* of each candidate.
        success: (G,) the physics label (clean pick that survived the shake).
        executed: (G,) the grasp primitive got to close (False: unreachable pre-grasp or grasp).
        geo_point_index: (H,) cloud point nearest to each of the view's geometric grasps (within
            ``snap_m``; not executed, the generator's own estimate).
        geo_baseline: (H, 3) their baselines.
        geo_width: (H,) their widths (m).
        geo_approach: (H, K) their approach-bin scores.
        geo_quality: (H,) their quality q.

    """

    points: NDArray[np.float32]
    normals: NDArray[np.float32]
    T_world_camera: NDArray[np.float32]
    point_index: NDArray[np.int32]
    baseline: NDArray[np.float32]
    width: NDArray[np.float32]
    bin: NDArray[np.int16]
    source: NDArray[np.int8]
    success: NDArray[np.bool_]
    executed: NDArray[np.bool_]
    geo_point_index: NDArray[np.int32]
    geo_baseline: NDArray[np.float32]
    geo_width: NDArray[np.float32]
    geo_approach: NDArray[np.float32]
    geo_quality: NDArray[np.float32]


@dataclass(frozen=True)
class Candidate:
    """A contact grasp anchored at a kept cloud point, with the approach bin to execute."""

    point_index: int
    baseline: NDArray[np.float64]
    width: float
    bin: int
    source: int


def _rotate(v: NDArray[np.float64], axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rodrigues' rotation of ``v`` about unit ``axis``."""
    return (
        v * np.cos(angle) + np.cross(axis, v) * np.sin(angle) + axis * float(axis @ v) * (1.0 - np.cos(angle))
    )


def _snap(
    contacts: NDArray[np.float64], points: NDArray[np.float64], snap_m: float
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Nearest cloud point of each contact, and whether it lies within ``snap_m``."""
    if len(contacts) == 0 or len(points) == 0:
        return np.zeros(len(contacts), dtype=np.int64), np.zeros(len(contacts), dtype=bool)
    d = np.linalg.norm(contacts[:, None, :] - points[None, :, :], axis=2)
    nearest = d.argmin(axis=1)
    return nearest, d[np.arange(len(contacts)), nearest] <= snap_m


def _acceptable_bins(baseline: NDArray[np.float64], num_bins: int, params: PoseParams) -> NDArray[np.int64]:
    down_cos = -approach_directions(baseline[None, :], num_bins)[0, :, 2]
    return np.flatnonzero(down_cos >= np.cos(np.radians(params.max_tilt_deg)))


def draw_candidates(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    geometric: GraspSet,
    rng: np.random.Generator,
    settings: LabelSettings,
    pose_params: PoseParams | None = None,
) -> list[Candidate]:
    """Geometric, perturbed and random candidates anchored at the kept cloud points."""
    pose_params = pose_params or PoseParams()
    K = geometric.approach_scores.shape[1]
    out: list[Candidate] = []
    geo: list[Candidate] = []
    if len(geometric) and len(points):
        nearest, snapped = _snap(geometric.contacts, points, settings.snap_m)
        order = np.argsort(-geometric.quality)
        n_best = settings.n_geometric // 2
        chosen = list(order[:n_best]) + list(rng.permutation(order[n_best:]))
        for i in chosen:
            if len(geo) >= settings.n_geometric:
                break
            bins = ranked_bins(geometric, int(i), params=pose_params)
            if not snapped[i] or len(bins) == 0:
                continue
            geo.append(
                Candidate(
                    int(nearest[i]),
                    geometric.baseline_mu[i],
                    float(geometric.widths[i]),
                    int(bins[0]),
                    SOURCE_GEOMETRIC,
                )
            )
    out.extend(geo)
    for j in range(settings.n_perturbed if geo else 0):
        base = geo[j % len(geo)]
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        mu = _rotate(base.baseline, axis, np.radians(rng.uniform(0.0, settings.perturb_angle_deg)))
        mu /= np.linalg.norm(mu)
        near = np.flatnonzero(
            np.linalg.norm(points - points[base.point_index], axis=1) <= settings.perturb_shift_m
        )
        width = float(
            np.clip(
                base.width + rng.uniform(-1.0, 1.0) * settings.perturb_width_m,
                settings.min_width_m,
                ROBOTIQ_2F85_STROKE_M,
            )
        )
        bins = _acceptable_bins(mu, K, pose_params)
        if len(bins) == 0:
            continue
        near_bins = bins[np.abs((bins - base.bin + K // 2) % K - K // 2) <= settings.perturb_bins]
        pool = near_bins if len(near_bins) else bins
        out.append(Candidate(int(rng.choice(near)), mu, width, int(rng.choice(pool)), SOURCE_PERTURBED))
    for _ in range(settings.n_random if len(points) else 0):
        i = int(rng.integers(len(points)))
        mu = -normals[i].astype(float)
        mu[2] = 0.0
        if np.linalg.norm(mu) < 1e-3:
            mu = np.array([1.0, 0.0, 0.0])
        mu = _rotate(mu / np.linalg.norm(mu), np.array([0.0, 0.0, 1.0]), rng.uniform(-np.pi / 2, np.pi / 2))
        bins = _acceptable_bins(mu, K, pose_params)
        width = float(rng.uniform(settings.min_width_m, ROBOTIQ_2F85_STROKE_M))
        out.append(Candidate(i, mu, width, int(rng.choice(bins)), SOURCE_RANDOM))
    return out


def _execute(
    trial: SimTrial,
    state_id: int,
    cand: Candidate,
    points: NDArray[np.float64],
    settings: LabelSettings,
    K: int,
) -> tuple[bool, bool]:
    """(executed, success) of one candidate, from the saved settled state."""
    world = trial.world
    client = world.client_id
    pb.restoreState(stateId=state_id, physicsClientId=client)
    grasp = GraspSet(
        points[cand.point_index][None, :],
        cand.baseline[None, :],
        np.zeros(1),
        np.ones((1, K)),
        np.array([cand.width]),
        np.ones(1),
    )
    pose = grasp_pose(grasp, 0, cand.bin)
    params = GraspExecutionParams(hover_z_m=0.0, lift_height_m=settings.lift_height_m)
    T_pre = pose.T_world_grasp @ make_transform(t=[0.0, 0.0, -params.pregrasp_backoff_m])
    q_pre = world.arm.solve_ik(T_pre)
    if q_pre is None:
        return False, False
    world.teleport_to_joints(q_pre)
    world.gripper.teleport(min(cand.width + params.open_margin_m, world.gripper.max_width_m))
    referee = trial.referee
    referee.begin_attempt()
    execution = GraspExecution(world.arm, world.gripper, params)
    execution.start(pose.T_world_grasp, cand.width)
    deadline = world.now_s() + settings.attempt_timeout_s
    closed = False
    while execution.update() not in (GraspPhase.DONE, GraspPhase.FAILED) and world.now_s() < deadline:
        closed = closed or execution.phase in (GraspPhase.CLOSING, GraspPhase.LIFTING)
        world.step(settings.tick_s)
        referee.watch()
    if execution.phase is GraspPhase.DONE and world.gripper.object_held():
        T = world.arm.tcp_pose()
        turn = make_transform(rpy_deg_to_matrix([0.0, 0.0, settings.shake_turn_deg]))
        for T_goal in (make_transform(T[:3, :3], T[:3, 3] + [0.0, settings.shake_m, 0.0]) @ turn, T):
            world.arm.move_to_pose(T_goal, linear=True)
            end = world.now_s() + settings.attempt_timeout_s
            while world.arm.motion_state().active and world.now_s() < end:
                world.step(settings.tick_s)
                referee.watch()
    world.step(settings.settle_s)
    referee.watch()
    record = referee.end_attempt(world.gripper.object_held())
    return closed, bool(execution.phase is GraspPhase.DONE and record.clean_success)


def data_view(
    center: NDArray[np.float64], rng: np.random.Generator, settings: LabelSettings
) -> NDArray[np.float64]:
    """A random data view on the initial view's sphere about the workspace centre."""
    el = rng.uniform(*settings.view_elevation_deg)
    az = INITIAL_AZIMUTH_DEG + rng.uniform(*settings.view_azimuth_deg)
    return view_on_sphere(center, INITIAL_VIEW_RADIUS_M * rng.uniform(0.8, 1.1), el, az)


def label_scene(
    scene: Scene,
    seed: int,
    n_views: int,
    *,
    settings: LabelSettings = LabelSettings(),
    hidden_target: bool = False,
) -> list[ViewSample]:
    """Views of one scene with their physics-labelled candidates.

    Args:
        scene: the scene (settled once with ``seed``).
        seed: seeds the world, the views and the candidates.
        n_views: views drawn; a view out of the arm's reach or without cloud points is skipped.
        settings: candidates and execution.
        hidden_target: the scene's target is a placeholder (random scenes); see :meth:`SimTrial.create`.

    Returns:
        One sample per usable view.

    """
    gen = GeometricGraspGenerator()
    rng = np.random.default_rng(seed)
    trial = SimTrial.create(scene, seed=seed, hidden_target=hidden_target)
    try:
        world = trial.world
        client = world.client_id
        state_id = pb.saveState(physicsClientId=client)
        samples = []
        for _ in range(n_views):
            pb.restoreState(stateId=state_id, physicsClientId=client)
            q = world.arm.solve_ik(
                world.camera_pose_to_tcp(data_view(trial.workspace_center_world, rng, settings))
            )
            if q is None:
                continue
            world.teleport_to_joints(q)
            frame: RGBDFrame = world.camera.capture()
            cloud = surface_cloud(frame)
            if len(cloud) < 32:
                continue
            if len(cloud) > settings.cloud_points:
                cloud = cloud.take(rng.choice(len(cloud), size=settings.cloud_points, replace=False))
            geometric = gen.generate(frame)
            cands = draw_candidates(cloud.points, cloud.normals, geometric, rng, settings)
            results = [_execute(trial, state_id, c, cloud.points, settings, gen.num_bins) for c in cands]
            geo_idx, geo_ok = _snap(geometric.contacts, cloud.points, settings.snap_m)
            samples.append(
                ViewSample(
                    points=cloud.points.astype(np.float32),
                    normals=cloud.normals.astype(np.float32),
                    T_world_camera=frame.T_world_camera.astype(np.float32),
                    point_index=np.array([c.point_index for c in cands], dtype=np.int32),
                    baseline=np.array([c.baseline for c in cands], dtype=np.float32).reshape(-1, 3),
                    width=np.array([c.width for c in cands], dtype=np.float32),
                    bin=np.array([c.bin for c in cands], dtype=np.int16),
                    source=np.array([c.source for c in cands], dtype=np.int8),
                    success=np.array([r[1] for r in results], dtype=bool),
                    executed=np.array([r[0] for r in results], dtype=bool),
                    geo_point_index=geo_idx[geo_ok].astype(np.int32),
                    geo_baseline=geometric.baseline_mu[geo_ok].astype(np.float32),
                    geo_width=geometric.widths[geo_ok].astype(np.float32),
                    geo_approach=geometric.approach_scores[geo_ok].astype(np.float32),
                    geo_quality=geometric.quality[geo_ok].astype(np.float32),
                )
            )
        return samples
    finally:
        trial.world.close()
