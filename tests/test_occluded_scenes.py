"""Generated hidden-target scenes, re-arranged trials, perception profiles, suites, ``scene show --json``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from drivers.pybullet.occluded_check import DrawCheckSettings, check_draw, generate_occluded_scene
from drivers.pybullet.scene_builder import visibility
from drivers.pybullet.trial import SimTrial
from visograsp_bt.cli import main
from visograsp_bt.core.types import InstanceSegmentation
from visograsp_bt.errors import UserInputError
from visograsp_bt.executive.bench import expand_jobs
from visograsp_bt.executive.bench_folder import BenchSettings
from visograsp_bt.executive.sim_trial_run import TrialOptions, camera_config
from visograsp_bt.perception.config import PerceptionConfig
from visograsp_bt.perception.profiles import PROFILES, apply_profile, perception_profile
from visograsp_bt.perception.simulated import SimulatedParams, visible_instances
from visograsp_bt.scenes.occluded import (
    OCCLUDED_KINDS,
    OccludedSettings,
    draw_occluded_scene,
    parse_occluded_name,
)
from visograsp_bt.scenes.rearrange import _footprint as footprint
from visograsp_bt.scenes.rearrange import polygon_distance, rearrange_scene, support_groups
from visograsp_bt.scenes.resolve import check_scene_name, resolve_scene
from visograsp_bt.scenes.schema import load_scene, parse_scene
from visograsp_bt.scenes.suites import suite_scenes

MAX_TARGET_VISIBLE_FRACTION = 0.30


@pytest.mark.parametrize("kind", OCCLUDED_KINDS)
def test_candidate_draws_are_deterministic_feasible_and_ordinary_scene_files(kind: str) -> None:
    settings = OccludedSettings()
    for seed in range(6):
        scene = draw_occluded_scene(kind, seed, 0)
        assert draw_occluded_scene(kind, seed, 0) == scene
        assert draw_occluded_scene(kind, seed, 1) != scene
        assert parse_scene(scene.to_yaml()) == scene
        assert settings.min_objects <= len(scene.objects) <= settings.max_objects
        target = scene.object(scene.target)
        assert min(target.size[:2]) <= settings.graspable_m
        noun = scene.target.rsplit(" ", 1)[1]
        assert any(o.label != scene.target and o.label.endswith(" " + noun) for o in scene.objects), (
            "no look-alike of the target"
        )


@pytest.mark.parametrize("kind", OCCLUDED_KINDS)
def test_generated_scene_settles_with_the_target_hidden_from_the_start_view(kind: str) -> None:
    generated = generate_occluded_scene(kind, 1)
    assert generated.verdicts[-1].valid and not any(v.valid for v in generated.verdicts[:-1])
    scene, hidden = resolve_scene(f"occluded:{kind}:1")
    assert scene == generated.scene and not hidden
    trial = SimTrial.create(scene, seed=0)
    try:
        assert trial.settle_report.at_rest
        assert max(trial.settle_report.max_displacement_m.values()) < 0.015
        camera = trial.world.camera
        vis = visibility(trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics)
        assert vis[scene.target].unoccluded_px > 0
        assert vis[scene.target].fraction <= MAX_TARGET_VISIBLE_FRACTION
        assert vis[scene.target].fraction == pytest.approx(generated.visible_fraction)
    finally:
        trial.world.close()


def test_a_draw_with_the_target_in_plain_sight_is_refused() -> None:
    scene = load_scene("paper-3-pringles")
    open_view = scene.with_target("cereal box")  # in front of everything
    verdict = check_draw(open_view, 0, DrawCheckSettings())
    assert not verdict.valid and "visible" in verdict.reason


def test_occluded_names_are_checked() -> None:
    assert parse_occluded_name("occluded:under:12") == ("under", 12)
    assert parse_occluded_name("paper-1-red-cup") is None
    for bad in ("occluded:sideways:1", "occluded:under:-1", "occluded:under"):
        with pytest.raises(UserInputError, match="occluded:KIND:SEED"):
            check_scene_name(bad)


def test_scene_generate_occluded_writes_a_loadable_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.yaml"
    assert main(["scene", "generate", "occluded", "--kind", "under", "--seed", "1", "--out", str(out)]) == 0
    assert load_scene(out) == resolve_scene("occluded:under:1")[0]
    assert main(["scene", "generate", "occluded", "--seed", "1", "--out", str(out)]) == 2
    assert "--kind is required" in capsys.readouterr().err


def test_scene_show_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scene", "show", "occluded:behind:1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {"scene", "target", "objects"}
    assert report["scene"] == "occluded-behind-1"
    for o in report["objects"]:
        assert set(o) == {"label", "shape", "visible_px", "visible_percent", "target"}
        assert isinstance(o["visible_px"], int) and 0.0 <= o["visible_percent"] <= 100.0
    (target,) = [o for o in report["objects"] if o["target"]]
    assert target["label"] == report["target"] and target["visible_percent"] <= 30.0


def _group_gaps(scene, groups):  # type: ignore[no-untyped-def]
    prints = [[footprint(scene.objects[i]) for i in g] for g in groups]
    return {
        (a, b): min(polygon_distance(p, q) for p in prints[a] for q in prints[b])
        for a in range(len(groups))
        for b in range(a + 1, len(groups))
    }


@pytest.mark.parametrize("name", ["paper-6-purple-cup", "paper-8-ball-in-cup", "paper-2-jello-box"])
def test_rearrangement_keeps_stacks_and_containers_and_gaps(name: str) -> None:
    scene = load_scene(name)
    groups = support_groups(scene)
    assert any(len(g) > 1 for g in groups)
    before = _group_gaps(scene, groups)
    for seed in (1, 2, 3):
        moved = rearrange_scene(scene, seed)
        assert rearrange_scene(scene, seed) == moved and moved != scene
        assert moved.target == scene.target and [o.label for o in moved.objects] == [
            o.label for o in scene.objects
        ]
        for group in groups:  # rigid per group: pairwise distances and heights unchanged
            for i in group:
                assert moved.objects[i].position[2] == scene.objects[i].position[2]
                for j in group:
                    d0 = np.subtract(scene.objects[i].position, scene.objects[j].position)
                    d1 = np.subtract(moved.objects[i].position, moved.objects[j].position)
                    assert np.linalg.norm(d0) == pytest.approx(np.linalg.norm(d1), abs=2e-4)
        after = _group_gaps(moved, groups)
        for pair, gap in before.items():
            assert after[pair] >= min(gap, 0.02) - 2e-4
    assert load_scene(name) == scene  # the bundled file is never changed


def test_bench_rearranges_trials_after_the_first_only_when_on(tmp_path: Path) -> None:
    settings = BenchSettings(
        trees=("trees/viso_grasp.yaml",), scenes=("paper-1-red-cup",), trials=3, rearrange=True
    )
    jobs = expand_jobs(settings, TrialOptions(), tmp_path)
    assert [j.options.rearrange_seed for j in jobs] == [None, 1, 2]
    jobs = expand_jobs(dataclasses.replace(settings, rearrange=False), TrialOptions(), tmp_path)
    assert [j.options.rearrange_seed for j in jobs] == [None, None, None]


def test_suites_have_disjoint_dev_and_test_seeds() -> None:
    dev, test = set(suite_scenes("occluded-dev")), set(suite_scenes("occluded-test"))
    assert not dev & test
    for kind in OCCLUDED_KINDS:
        assert sum(s.startswith(f"occluded:{kind}:") for s in dev) >= 3
    assert len(suite_scenes("paper")) == 8
    with pytest.raises(UserInputError, match="--suite"):
        suite_scenes("everything")


def test_profiles_apply_their_rates_and_refuse_two_noise_models() -> None:
    config = PerceptionConfig()
    assert apply_profile(config, PROFILES["ideal"], 3) is config
    realistic = apply_profile(config, perception_profile("realistic"), 3).simulated
    assert (realistic.small_mask_px, realistic.erode_px, realistic.seed) == (300, 1, 3)
    assert realistic.lookalike_probability == 0.1 and realistic.miss_small_probability == 0.3
    camera = camera_config(TrialOptions(perception_profile="realistic"))
    assert camera.depth_noise and camera.edges is not None and camera.noise.gp_sigma_m == 0.0015
    with pytest.raises(UserInputError, match="give one"):
        camera_config(TrialOptions(perception_profile="realistic", depth_noise=True))
    with pytest.raises(UserInputError, match="ideal, realistic"):
        perception_profile("perfect")


def test_lookalike_confusion_names_another_visible_instance_of_the_same_noun() -> None:
    ids = np.full((40, 60), -1, dtype=np.int32)
    ids[5:25, 5:25], ids[5:25, 35:55], ids[30:38, 5:55] = 1, 2, 3
    meta = {
        1: {"label": "red cup", "color": "red", "pattern": "plain"},
        2: {"label": "blue cup", "color": "blue", "pattern": "plain"},
        3: {"label": "green box", "color": "green", "pattern": "plain"},
    }
    said: dict[str, set[tuple[str, str]]] = {}
    for seq in range(20):
        seg = InstanceSegmentation(ids, meta, seq=seq)
        for v in visible_instances(seg, SimulatedParams(lookalike_probability=0.5)):
            said.setdefault(v.true_label, set()).add((v.description.label, v.description.color))
    assert said["red cup"] == {("red cup", "red"), ("blue cup", "blue")}
    assert said["green box"] == {("green box", "green")}
    seg = InstanceSegmentation(ids, meta, seq=0)
    assert {v.description.label for v in visible_instances(seg, SimulatedParams())} == {
        "red cup",
        "blue cup",
        "green box",
    }


def test_a_rearrangement_that_exposes_the_target_is_tried_again() -> None:
    from drivers.pybullet.occluded_check import hidden_rearrangement

    scene, _ = resolve_scene("occluded:packed:0")
    exposing = rearrange_scene(scene, 2)  # turns the ring's front neighbour out of the line of sight
    chosen, attempt = hidden_rearrangement(scene, 2, trial_seed=2)
    assert attempt is not None and attempt >= 1 and chosen != exposing
    trial = SimTrial.create(chosen, seed=2)
    try:
        camera = trial.world.camera
        vis = visibility(trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics)
        assert vis[scene.target].fraction <= MAX_TARGET_VISIBLE_FRACTION
    finally:
        trial.world.close()
