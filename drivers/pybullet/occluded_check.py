"""Generated hidden-target scenes, checked in simulation: draw, settle, render; re-draw until one passes.

:func:`generate_occluded_scene` draws candidates of :func:`visograsp_bt.scenes.occluded.draw_occluded_scene`
(attempt 0, 1, ...) and returns the first that, set up exactly as trial 0 of a bench sets it up
(:meth:`drivers.pybullet.trial.SimTrial.create`, seed 0):

* spawns without any two bodies overlapping by more than
  :data:`~drivers.pybullet.scene_builder.GENERATED_PENETRATION_M` (1 mm);
* comes to rest with nothing off the table, and no object moved more than
  :attr:`DrawCheckSettings.max_settle_move_m` from its file pose (stacks, lids and containers held);
* shows the target in the start view's frame (its silhouette alone covers at least
  :attr:`DrawCheckSettings.min_unoccluded_px`) but at most :attr:`DrawCheckSettings.max_visible_fraction`
  of it, rendered with the other objects in place.

A candidate with too few objects (the table region filled up) or without a look-alike of the target
is refused before any simulation. An invalid draw is never returned. The referee's ground truth is
used here only to accept or refuse a draw; the scene that comes out is an ordinary scene file.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

from drivers.pybullet.scene_builder import GENERATED_PENETRATION_M, visibility
from drivers.pybullet.trial import SimTrial, TrialSettings
from drivers.pybullet.world import SimWorldConfig
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.occluded import draw_occluded_scene, layout_problem
from visograsp_bt.scenes.rearrange import rearrange_scene
from visograsp_bt.scenes.schema import Scene


@dataclass(frozen=True)
class DrawCheckSettings:
    """What a generated draw must satisfy.

    Attributes:
        max_visible_fraction: the target's visible share from the start view, at most (the issue: 30 %).
        min_unoccluded_px: the target's silhouette alone in the start view, at least (px at 320x240).
        max_settle_move_m: no object may move farther than this while the scene settles (m).
        max_draws: candidates tried before giving up (an error, never an invalid scene).

    """

    max_visible_fraction: float = 0.30
    min_unoccluded_px: int = 150
    max_settle_move_m: float = 0.015
    max_draws: int = 100


@dataclass(frozen=True)
class DrawVerdict:
    """The check of one candidate.

    Attributes:
        attempt: the candidate's attempt index.
        reason: why it was refused; empty when it passed.
        visible_fraction: the target's visible share from the start view (None when not rendered).

    """

    attempt: int
    reason: str
    visible_fraction: float | None

    @property
    def valid(self) -> bool:
        """The candidate passed every check."""
        return not self.reason


@dataclass(frozen=True)
class GeneratedScene:
    """A checked scene and how it was found.

    Attributes:
        scene: the first candidate that passed.
        verdicts: the check of every candidate tried, the passing one last.
        seconds: wall time of the generation (s).
        cpu_seconds: process CPU time of the generation (s).

    """

    scene: Scene
    verdicts: tuple[DrawVerdict, ...]
    seconds: float
    cpu_seconds: float

    @property
    def visible_fraction(self) -> float:
        """The target's visible share from the start view."""
        fraction = self.verdicts[-1].visible_fraction
        assert fraction is not None  # a passing verdict was rendered
        return fraction


def check_draw(scene: Scene, attempt: int, settings: DrawCheckSettings) -> DrawVerdict:
    """Set the candidate up as trial 0 does and check it (see the module docstring)."""
    problem = layout_problem(scene)
    if problem:
        return DrawVerdict(attempt, problem, None)
    try:
        trial = SimTrial.create(
            scene, seed=0, settings=TrialSettings(max_penetration_m=GENERATED_PENETRATION_M)
        )
    except UserInputError as exc:
        return DrawVerdict(attempt, str(exc), None)
    try:
        report = trial.settle_report
        if not report.at_rest:
            return DrawVerdict(attempt, "did not come to rest", None)
        label, moved = max(report.max_displacement_m.items(), key=lambda kv: kv[1])
        if moved > settings.max_settle_move_m:
            return DrawVerdict(attempt, f"'{label}' moved {1000.0 * moved:.0f} mm while settling", None)
        camera = trial.world.camera
        vis = visibility(
            trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics, labels=[scene.target]
        )[scene.target]
        if vis.unoccluded_px < settings.min_unoccluded_px:
            return DrawVerdict(
                attempt, f"target outside the start view ({vis.unoccluded_px} px)", vis.fraction
            )
        if vis.fraction > settings.max_visible_fraction:
            return DrawVerdict(attempt, f"target {100.0 * vis.fraction:.0f} % visible", vis.fraction)
        return DrawVerdict(attempt, "", vis.fraction)
    finally:
        trial.world.close()


def generate_occluded_scene(
    kind: str, seed: int, *, settings: DrawCheckSettings | None = None
) -> GeneratedScene:
    """The scene ``occluded:KIND:SEED``: the first candidate draw that passes :func:`check_draw`.

    Raises:
        UserInputError: a bad kind or seed, or no candidate passed within ``max_draws``.

    """
    settings = settings or DrawCheckSettings()
    t0, c0 = time.perf_counter(), time.process_time()
    verdicts = []
    for attempt in range(settings.max_draws):
        scene = draw_occluded_scene(kind, seed, attempt)
        verdict = check_draw(scene, attempt, settings)
        verdicts.append(verdict)
        if verdict.valid:
            return GeneratedScene(scene, tuple(verdicts), time.perf_counter() - t0, time.process_time() - c0)
    raise UserInputError(
        f"occluded:{kind}:{seed}: none of {settings.max_draws} candidate scenes passed the checks "
        f"(last: {verdicts[-1].reason})"
    )


@functools.lru_cache(maxsize=64)
def occluded_scene(kind: str, seed: int) -> Scene:
    """:func:`generate_occluded_scene` with the default checks, remembered within the process."""
    return generate_occluded_scene(kind, seed).scene


MAX_REARRANGEMENTS = 8
"""Arrangements tried for one trial before the scene is used as written."""


def hidden_rearrangement(
    scene: Scene,
    seed: int,
    *,
    trial_seed: int,
    world_config: SimWorldConfig | None = None,
    max_visible_fraction: float = DrawCheckSettings.max_visible_fraction,
) -> tuple[Scene, int | None]:
    """The first re-arrangement of ``scene`` that still hides its target, as the experimenter checks by eye.

    Each candidate (:func:`visograsp_bt.scenes.rearrange.rearrange_scene`, attempts 0, 1, ...) is set up
    as the trial will be (``trial_seed``: the same start-view jitter) and kept when it loads and the
    target's visible share from the start view is at most ``max_visible_fraction`` (or no more than in
    the scene as written, for scenes that show more).

    Returns:
        The scene to use and the attempt taken; ``(scene, None)`` when no arrangement passes.

    """

    def shown(candidate: Scene) -> float | None:
        try:
            trial = SimTrial.create(candidate, seed=trial_seed, world_config=world_config)
        except UserInputError:
            return None
        try:
            camera = trial.world.camera
            vis = visibility(
                trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics, labels=[scene.target]
            )
            return vis[scene.target].fraction
        finally:
            trial.world.close()

    limit = max_visible_fraction
    for attempt in range(MAX_REARRANGEMENTS):
        candidate = rearrange_scene(scene, seed, attempt=attempt)
        fraction = shown(candidate)
        if fraction is None:
            continue
        if attempt == 0 and fraction > limit:
            written = shown(scene)
            limit = max(limit, written if written is not None else limit)
        if fraction <= limit:
            return candidate, attempt
    return scene, None
