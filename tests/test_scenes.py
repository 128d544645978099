"""Scene files: schema errors name file/object/field; bundled and random scenes settle, the target hidden."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from drivers.pybullet.rendering import RenderSettings, render
from drivers.pybullet.scene_builder import settle, spawn_scene, visibility
from drivers.pybullet.trial import SimTrial
from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.random_scenes import random_packed_scene, random_pile_scene, random_scene_from_name
from visograsp_bt.scenes.schema import bundled_scene_names, load_scene, parse_scene

GOOD = """\
name: test
description: two objects
target: red cup
objects:
  - label: red cup
    shape: cup
    size: [0.08, 0.08, 0.10]
    color: red
    pattern: plain
    position: [0.0, 0.0, 0.05]
    rpy_deg: [0, 0, 0]
    mass: 0.1
  - label: blue box
    shape: box
    size: [0.05, 0.05, 0.05]
    color: [0.1, 0.2, 0.9]
    position: [0.1, 0.1, 0.026]
"""

MAX_TARGET_VISIBLE_FRACTION = 0.30
"""The paper's targets are heavily or completely occluded from the initial view."""

GRASPABLE_EXTENT_M = 0.08
"""An 85 mm parallel gripper needs one extent of at most this."""


def test_contract_example_is_accepted() -> None:
    scene = parse_scene(GOOD, "good.yaml")
    assert scene.target == "red cup"
    assert scene.object("blue box").color_name == "mediumblue"
    assert scene.object("red cup").rgb == (1.0, 0.0, 0.0)
    assert parse_scene(scene.to_yaml()) == scene


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("    shape: cup\n", "    shape: [cup\n", ["not valid YAML"]),
        ("    size: [0.08, 0.08, 0.10]\n", "", ["object 0 ('red cup')", "'size'", "required"]),
        ("    pattern: plain\n", "    colour: red\n", ["object 0 ('red cup')", "'colour'", "unknown field"]),
        ("size: [0.08, 0.08, 0.10]", "size: big", ["object 0 ('red cup')", "'size'"]),
        ("mass: 0.1", "mass: heavy", ["object 0 ('red cup')", "'mass'"]),
        ("label: blue box", "label: red cup", ["object 1 ('red cup')", "'label'", "duplicate"]),
        ("target: red cup", "target: green pear", ["'target'", "green pear"]),
        ("shape: box", "shape: banana", ["object 1 ('blue box')", "'shape'"]),
        ("color: red", "color: reddish", ["object 0 ('red cup')", "'color'", "reddish"]),
        (
            "size: [0.05, 0.05, 0.05]",
            "size: [0.05, -0.05, 0.05]",
            ["object 1 ('blue box')", "'size'", "positive"],
        ),
        (
            "position: [0.1, 0.1, 0.026]",
            "position: [0.9, 0.1, 0.026]",
            ["object 1 ('blue box')", "'position'", "off the table"],
        ),
        (
            "description: two objects\n",
            "description: two objects\nlights: on\n",
            ["'lights'", "unknown field"],
        ),
        (
            "size: [0.05, 0.05, 0.05]",
            "size: [0.05, .nan, 0.05]",
            ["object 1 ('blue box')", "'size'", "finite"],
        ),
        ("position: [0.1, 0.1, 0.026]", "position: [.inf, 0.1, 0.026]", ["object 1", "'position'", "finite"]),
        ("rpy_deg: [0, 0, 0]", "rpy_deg: [0, -.inf, 0]", ["object 0 ('red cup')", "'rpy_deg'", "finite"]),
        ("mass: 0.1", "mass: .nan", ["object 0 ('red cup')", "'mass'", "finite"]),
        ("color: [0.1, 0.2, 0.9]", "color: [0.1, .nan, 0.9]", ["object 1 ('blue box')", "'color", "finite"]),
    ],
)
def test_bad_scene_files_name_file_object_and_field(
    tmp_path: Path, old: str, new: str, expected: list[str]
) -> None:
    assert old in GOOD
    path = tmp_path / "bad_scene.yaml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(UserInputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message
    for part in expected:
        assert part in message, message


def test_unknown_scene_name_lists_bundled_scenes() -> None:
    with pytest.raises(UserInputError, match="paper-1-red-cup"):
        load_scene("no-such-scene")


def test_eight_paper_scenes_are_bundled_and_graspable() -> None:
    names = bundled_scene_names()
    assert len([n for n in names if n.startswith("paper-")]) == 8
    for name in names:
        scene = load_scene(name)
        assert scene.name == name
        for obj in scene.objects:
            assert min(obj.size) <= GRASPABLE_EXTENT_M, (name, obj.label)


@pytest.mark.parametrize("name", [f"paper-{i}" for i in range(1, 9)])
def test_paper_scene_settles_on_the_table_with_the_target_hidden(name: str) -> None:
    full = next(n for n in bundled_scene_names() if n.startswith(name + "-"))
    trial = SimTrial.create(load_scene(full), seed=0)
    try:
        assert trial.settle_report.at_rest
        camera = trial.world.camera
        vis = visibility(trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics)
        target = vis[trial.scene.target]
        assert target.unoccluded_px > 0, "target outside the initial view"
        assert target.fraction < MAX_TARGET_VISIBLE_FRACTION
        camera.capture()
        seen = trial.referee.visible_pixels(camera.last_segmentation().instance_ids)
        assert seen[trial.scene.target] == target.visible_px
        assert sum(seen.values()) > 0
    finally:
        trial.world.close()


@pytest.mark.parametrize("generator", [random_pile_scene, random_packed_scene])
def test_random_scene_settles_and_targets_the_least_visible_object(generator) -> None:  # type: ignore[no-untyped-def]
    scene = generator(1, 5)
    assert generator(1, 5) == scene
    assert parse_scene(scene.to_yaml()) == scene
    trial = SimTrial.create(scene, seed=1, hidden_target=True)
    try:
        camera = trial.world.camera
        vis = visibility(trial.world.client_id, trial.spawned, camera.pose(), camera.intrinsics)
        assert trial.referee.target == trial.scene.target
        assert vis[trial.scene.target].fraction == min(v.fraction for v in vis.values())
    finally:
        trial.world.close()


def test_random_scene_names() -> None:
    assert random_scene_from_name("random-packed:3:4") == random_packed_scene(3, 4)
    assert random_scene_from_name("paper-1-red-cup") is None
    with pytest.raises(UserInputError, match="random-pile:SEED"):
        random_scene_from_name("random-pile:x")


def test_object_falling_off_the_table_rejects_the_scene() -> None:
    text = GOOD.replace("position: [0.1, 0.1, 0.026]", "position: [0.39, 0.0, 0.08]\n    rpy_deg: [0, 40, 0]")
    text = text.replace("size: [0.05, 0.05, 0.05]", "size: [0.04, 0.04, 0.16]")
    scene = parse_scene(text, "edge.yaml")
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        spawned = spawn_scene(client, scene)
        with pytest.raises(UserInputError, match="'blue box' fell off the table"):
            settle(client, spawned)
    finally:
        pb.disconnect(client)


def test_patterns_show_in_the_rendered_image() -> None:
    def spread_of_box(pattern: str) -> float:
        scene = parse_scene(
            GOOD.replace("    color: [0.1, 0.2, 0.9]\n", f"    color: orange\n    pattern: {pattern}\n")
        )
        client = pb.connect(pb.DIRECT)
        try:
            spawned = spawn_scene(client, scene)
            T = view_on_sphere((0.1, 0.1, 0.03), 0.3, 45.0, 180.0)
            color, _, ids = render(client, T, CameraIntrinsics.femto_mega(160, 120), RenderSettings())
            pixels = color[ids == spawned.body_ids["blue box"]].astype(float)
            assert len(pixels) > 100
            return float(pixels.mean(axis=1).std())
        finally:
            pb.disconnect(client)

    assert spread_of_box("checkered") > 2.0 * spread_of_box("plain")


def _spawn(scene_text: str) -> None:
    client = pb.connect(pb.DIRECT)
    try:
        spawn_scene(client, parse_scene(scene_text, "overlap.yaml"))
    finally:
        pb.disconnect(client)


def test_interpenetrating_objects_are_refused_naming_both_and_the_depth() -> None:
    inside_cup = GOOD.replace("position: [0.1, 0.1, 0.026]", "position: [0.0, 0.03, 0.05]")
    with pytest.raises(UserInputError, match=r"'red cup' and 'blue box' by \d+\.\d mm") as info:
        _spawn(inside_cup)
    assert "tolerance 10.0 mm" in str(info.value)
    sunk = GOOD.replace("position: [0.1, 0.1, 0.026]", "position: [0.1, 0.1, 0.0]")
    with pytest.raises(UserInputError, match=r"'blue box' and 'table' by 25\.0 mm"):
        _spawn(sunk)


def test_an_object_resting_inside_a_container_is_no_interpenetration() -> None:
    small = GOOD.replace("size: [0.05, 0.05, 0.05]", "size: [0.04, 0.04, 0.04]")
    _spawn(small.replace("position: [0.1, 0.1, 0.026]", "position: [0.0, 0.0, 0.028]"))


def test_random_scene_counts_up_to_40_and_a_clear_error_above() -> None:
    with pytest.raises(UserInputError, match="1 to 40"):
        random_scene_from_name("random-pile:0:41")
    with pytest.raises(UserInputError, match="1 to 40"):
        random_packed_scene(0, 60)
    for seed in range(3):
        pile = random_pile_scene(seed, 40)
        assert len({o.label for o in pile.objects}) == 40
        assert pile.drop_box_m is not None and pile.drop_box_m <= 0.8
        drops = [(np.array(o.position), 0.5 * np.linalg.norm(o.size)) for o in pile.objects]
        for i, (p, r) in enumerate(drops):
            assert abs(p[0]) + 0.06 <= pile.drop_box_m / 2 + r and abs(p[1]) <= pile.drop_box_m / 2 + r
            for q, rq in drops[:i]:
                assert np.linalg.norm(p - q) >= r + rq - 1e-3
        assert len(random_packed_scene(seed, 40).objects) >= 30
    assert random_pile_scene(3, 6) == random_scene_from_name("random-pile:3")  # earlier scenes unchanged


def test_a_pile_that_loses_an_object_is_drawn_again(monkeypatch: pytest.MonkeyPatch) -> None:
    from drivers.pybullet import random_check

    assert random_check.checked_random_scene("random-packed:2:4") == random_packed_scene(2, 4)  # real check
    first = random_pile_scene(5, 8)
    monkeypatch.setattr(random_check, "_loads", lambda scene: "fell off the table" if scene == first else "")
    again = random_check.checked_random_scene.__wrapped__("random-pile:5:8")
    assert again == random_pile_scene(5, 8, attempt=1) != first
    monkeypatch.setattr(random_check, "_loads", lambda scene: "fell off the table")
    with pytest.raises(UserInputError, match="none of 20 draws"):
        random_check.checked_random_scene.__wrapped__("random-pile:5:8")


def test_a_settled_scene_sleeps_until_something_touches_it() -> None:
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        spawned = spawn_scene(client, parse_scene(GOOD))
        assert settle(client, spawned).at_rest
        box = spawned.body_ids["blue box"]

        def pose() -> tuple[float, ...]:
            position, orientation = pb.getBasePositionAndOrientation(box, physicsClientId=client)
            return tuple(position) + tuple(orientation)

        for _ in range(5):  # the forced sleep takes hold within a step
            pb.stepSimulation(physicsClientId=client)
        rested = pose()
        for _ in range(60):
            pb.stepSimulation(physicsClientId=client)
        assert pose() == rested  # asleep: not even a resting contact's creep
        sphere = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.02, physicsClientId=client)
        ball = pb.createMultiBody(
            baseMass=0.5,
            baseCollisionShapeIndex=sphere,
            basePosition=[0.11, 0.1, 0.1],
            physicsClientId=client,
        )
        for _ in range(240):
            pb.stepSimulation(physicsClientId=client)
        assert ball >= 0 and pose() != rested  # the falling ball woke the box and pushed it
    finally:
        pb.disconnect(client)
