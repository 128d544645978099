"""Learned grasps: physics-labelled data (tiny), per-point targets, a few training steps, CLI errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torch import nn

from visograsp_bt.cli import main
from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.learned_generator import (
    LearnedGraspGenerator,
    LearnedParams,
    LossWeights,
    NetConfig,
    VMFContactNet,
    vmf_contact_loss,
)
from visograsp_bt.grasping.learning.calibration import (
    SuccessCalibration,
    executed_records,
    fit_calibration,
    reliability,
)
from visograsp_bt.grasping.learning.shards import load_dataset, read_shard, write_manifest, write_shard
from visograsp_bt.grasping.learning.targets import TargetParams, view_targets
from visograsp_bt.grasping.learning.train import (
    TrainSettings,
    balanced_backward,
    make_sample,
    split,
    train,
)
from visograsp_bt.grasping.synthetic import Box, render_depth

K = 19


def synthetic_view(rng: np.random.Generator, n: int = 300) -> dict[str, np.ndarray]:
    """A view of n points on a 4 cm cube's two sides with one good and one bad candidate."""
    side = rng.integers(0, 2, size=n)
    pts = np.column_stack(
        [
            np.where(side == 0, -0.02, rng.uniform(-0.02, 0.02, n)),
            np.where(side == 1, -0.02, rng.uniform(-0.02, 0.02, n)),
            rng.uniform(0.005, 0.04, n),
        ]
    ).astype(np.float32)
    nrm = np.zeros((n, 3), np.float32)
    nrm[side == 0, 0] = -1.0
    nrm[side == 1, 1] = -1.0
    good, bad = int(np.flatnonzero(side == 0)[0]), int(np.flatnonzero(side == 1)[0])
    return {
        "points": pts,
        "normals": nrm,
        "T_world_camera": np.eye(4, dtype=np.float32),
        "point_index": np.array([good, bad], np.int32),
        "baseline": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.float32),
        "width": np.array([0.04, 0.01], np.float32),
        "bin": np.array([0, 3], np.int16),
        "source": np.array([0, 0], np.int8),
        "success": np.array([True, False]),
        "executed": np.array([True, True]),
        "geo_point_index": np.array([good], np.int32),
        "geo_baseline": np.array([[1.0, 0.0, 0.0]], np.float32),
        "geo_width": np.array([0.045], np.float32),
        "geo_approach": np.full((1, K), 0.8, np.float32),
        "geo_quality": np.array([0.9], np.float32),
    }


def test_targets_spread_physics_labels_and_the_teacher() -> None:
    view = synthetic_view(np.random.default_rng(0))
    t = view_targets(view, TargetParams(radius_m=0.006))
    good, bad = view["point_index"]
    assert t["graspable"][good] == 1.0 and t["graspable_w"][good] == 1.0
    assert t["graspable"][bad] == 0.0 and t["graspable_w"][bad] == 1.0
    assert t["grasp_w"][good] == 1.0 and t["width"][good] == np.float32(0.04)  # physics beats the teacher
    assert t["bins"][good, 0] == 1.0 and t["bins_w"][good, 0] == 1.0
    assert t["bins"][bad, 3] == 0.0 and t["bins_w"][bad, 3] == 1.0
    assert t["bins"][good, 5] == np.float32(0.8) and t["bins_w"][good, 5] == np.float32(0.25)
    view["source"] = np.array([0, 2], np.int8)  # a failed random grasp labels its bin, not its point
    t = view_targets(view, TargetParams(radius_m=0.006))
    assert t["graspable_w"][bad] == 0.0 and t["bins_w"][bad, 3] == 1.0
    far = np.linalg.norm(view["points"] - view["points"][good], axis=1) > 0.02
    far &= np.linalg.norm(view["points"] - view["points"][bad], axis=1) > 0.02
    assert np.all(t["graspable"][far] == 0.0) and np.all(t["graspable_w"][far] == np.float32(0.2))


def test_a_few_training_steps_write_a_loadable_checkpoint(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    data = tmp_path / "data"
    data.mkdir()
    for i in range(3):
        write_shard(data / f"s{i}.npz", f"scene-{i}", i, [synthetic_view(rng), synthetic_view(rng)])
    manifest = write_manifest(data, {"test": True}, {})
    assert manifest["totals"]["candidates"] == 12 and manifest["totals"]["successes"] == 6
    views = load_dataset(data)
    train_names, val_names = split([s for s, _ in views], 5)
    assert val_names and train_names and not (train_names & val_names)
    tiny = NetConfig(hidden=16, global_dim=32, local_k=8, dilation=2)
    settings = TrainSettings(epochs=2, batch=2, save_every=1, net=tiny)
    ckpt = tmp_path / "net.pt"
    torch.manual_seed(0)
    torch.set_num_threads(1)  # the CI machine's cores are shared
    history = train(views, ckpt, settings, meta={"test": 1})
    assert len(history["epochs"]) == 2 and history["best_epoch"] in (1, 2)
    assert np.isfinite(history["epochs"][-1]["train"]["total"])
    assert history["epochs"][-1]["val"]["total"] > 0.0
    assert (tmp_path / "net.last.pt").is_file() and (tmp_path / "net.history.json").is_file()
    gen = LearnedGraspGenerator(str(ckpt), params=LearnedParams(min_graspness=0.0, max_grasps=16))
    frame = render_depth(
        [Box((0.0, 0.0), (0.05, 0.05, 0.06))],
        CameraIntrinsics.femto_mega(320, 240),
        view_on_sphere([0.0, 0.0, 0.03], 0.45, 45.0, 180.0),
    )
    g = gen.generate(frame)
    assert len(g) == 16 and np.all(np.isfinite(g.kappa))


def test_grasps_data_tiny_scene_labels_in_physics_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d"
    argv = [
        "grasps",
        "data",
        "--out",
        str(out),
        "--scenes",
        "isolated:box-small:3",
        "--views",
        "1",
        "--geometric",
        "2",
        "--perturbed",
        "1",
        "--random",
        "1",
    ]
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    shard = manifest["shards"][0]
    assert shard["scene"] == "isolated:box-small:3" and shard["views"] == 1
    assert (
        1 <= shard["candidates"] <= 4 and manifest["totals"]["successes"] >= 1
    )  # the best geometric grasp lifts
    _, views = read_shard(out / shard["file"])
    v = views[0]
    assert v["points"].shape[1] == 3 and len(v["success"]) == shard["candidates"]
    assert np.all(v["point_index"] < len(v["points"]))
    capsys.readouterr()
    assert main(argv) == 2  # existing shard, no --resume
    assert "--resume" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    assert "0 scene(s) to label" in capsys.readouterr().err


def test_cli_refuses_bad_data_and_mismatched_checkpoints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["grasps", "train", "--data", str(tmp_path), "--out", str(tmp_path / "x.pt")]) == 2
    assert "manifest.json" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    torch.save({"format": "something-else/1", "state_dict": {}}, bad)
    code = main(
        [
            "grasps",
            "eval",
            "--generator",
            "learned",
            "--grasp-checkpoint",
            str(bad),
            "--classes",
            "box-small",
            "--trials",
            "1",
            "--views",
            "1",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "bad.pt" in err and "something-else/1" in err and "Traceback" not in err
    assert main(["grasps", "data", "--out", str(tmp_path / "o"), "--scenes", "isolated:nope:1"]) == 2
    assert "isolated:CLASS:SEED" in capsys.readouterr().err


def test_calibration_fit_round_trip_and_reliability(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    q, kappa = rng.uniform(0.0, 1.0, 200), rng.uniform(0.0, 60.0, 200)
    success = rng.uniform(size=200) < 0.2 + 0.7 * q  # success depends on q only
    records: list[dict[str, Any]] = [
        {"q": float(a), "kappa": float(b), "success": bool(c)}
        for a, b, c in zip(q, kappa, success, strict=True)
    ]
    records.append({"q": 0.0, "kappa": 0.0, "success": None})  # no grasp: not an executed grasp
    qs, ks, ss = executed_records(records)
    assert len(ss) == 200
    cal = fit_calibration(qs, ks, ss, source="synthetic")
    assert cal.coef_q > 1.0 and abs(cal.coef_log_kappa) < cal.coef_q
    p = cal.probability(np.array([0.1, 0.9]), np.array([10.0, 10.0]))
    assert p[0] < 0.45 < 0.75 < p[1]
    cal.save(tmp_path / "c.json")
    assert SuccessCalibration.load(tmp_path / "c.json") == cal
    rows = reliability(qs, ks, ss, cal, n_bins=4)
    assert sum(r["n"] for r in rows) == 200 and all(
        r["ci_lo"] <= r["success_rate"] <= r["ci_hi"] for r in rows
    )
    (tmp_path / "bad.json").write_text('{"format": "x"}')
    with pytest.raises(UserInputError, match="bad.json"):
        SuccessCalibration.load(tmp_path / "bad.json")


def test_generator_flag_picks_the_shipped_checkpoint_or_refuses(tmp_path: Path) -> None:
    import argparse

    from visograsp_bt.cli.generator_arg import grasp_checkpoint_of
    from visograsp_bt.grasping.learned_generator import DEFAULT_CHECKPOINT

    ns = argparse.Namespace
    assert grasp_checkpoint_of(ns(generator=None, grasp_checkpoint=None)) is None
    assert grasp_checkpoint_of(ns(generator="geometric", grasp_checkpoint=None)) is None
    assert grasp_checkpoint_of(ns(generator="learned", grasp_checkpoint=None)) == str(DEFAULT_CHECKPOINT)
    with pytest.raises(UserInputError, match="needs --generator learned"):
        grasp_checkpoint_of(ns(generator="geometric", grasp_checkpoint=str(DEFAULT_CHECKPOINT)))
    with pytest.raises(UserInputError, match="file not found"):
        grasp_checkpoint_of(ns(generator="learned", grasp_checkpoint=str(tmp_path / "none.pt")))


def _backbone_and_head(model: VMFContactNet) -> tuple[list[nn.Parameter], list[nn.Parameter]]:
    head_ids = {id(p) for p in model.head.parameters()}
    backbone = [p for p in model.parameters() if id(p) not in head_ids]
    return backbone, list(model.head.parameters())


def test_balanced_gradients_give_graspness_its_share_of_the_shared_features() -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    view = synthetic_view(np.random.default_rng(2))
    sample = make_sample("s", view, TargetParams())
    pts, nrm, tg = sample.points[None], sample.normals[None], {k: v[None] for k, v in sample.targets.items()}
    model = VMFContactNet(NetConfig(hidden=16, global_dim=32, local_k=8, dilation=2))
    weights = LossWeights(graspness=3.0)
    backbone, head = _backbone_and_head(model)

    # Reference: graspness's gradient at the shared features rescaled to the others', pulled back by hand.
    z = model.encode(pts, nrm)
    losses = vmf_contact_loss(model.decode(z, nrm), tg, weights=weights)
    g_rest = torch.autograd.grad(losses["total"] - 3.0 * losses["graspness"], z, retain_graph=True)[0]
    g_q = torch.autograd.grad(losses["graspness"], z, retain_graph=True)[0]
    grad_z = g_rest + 3.0 * g_rest.norm() / g_q.norm() * g_q
    want_backbone = torch.autograd.grad(z, backbone, grad_outputs=grad_z, retain_graph=True)
    want_head = torch.autograd.grad(losses["total"], head)

    model.zero_grad()
    got = balanced_backward(model, pts, nrm, tg, weights, scale=0.5)
    assert torch.allclose(got["total"], losses["total"])
    for p, want in zip(backbone, want_backbone, strict=True):
        assert p.grad is not None and torch.allclose(p.grad, 0.5 * want, atol=1e-6, rtol=1e-4)
    for p, want in zip(head, want_head, strict=True):
        assert p.grad is not None and torch.allclose(p.grad, 0.5 * want, atol=1e-6, rtol=1e-4)
    # Summed raw, graspness would have a small share of the shared features' gradient.
    assert float(g_rest.norm()) > 3.0 * float(g_q.norm())
