"""vMF-Contact-style network: loss values, checkpoint round trip, CPU inference to a GraspSet."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from visograsp_bt.core.types import CameraIntrinsics
from visograsp_bt.core.views import view_on_sphere
from visograsp_bt.errors import UserInputError
from visograsp_bt.grasping.learned_generator import (
    LearnedGraspGenerator,
    LearnedParams,
    NetConfig,
    VMFContactNet,
    log_vmf_normalizer,
    save_checkpoint,
    vmf_contact_loss,
    vmf_nll,
)
from visograsp_bt.grasping.synthetic import Box, render_depth

UP = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)


def hand_nll(kappa: float, cos: float) -> float:
    """-log(kappa / (4 pi sinh kappa) * exp(kappa cos)), written out with math.sinh."""
    return -(math.log(kappa) - math.log(4.0 * math.pi * math.sinh(kappa)) + kappa * cos)


@pytest.mark.parametrize("kappa", [1.0, 10.0])
@pytest.mark.parametrize("cos", [1.0, 0.0, -1.0])
def test_vmf_nll_matches_hand_computed_values(kappa: float, cos: float) -> None:
    target = torch.tensor([[math.sqrt(1.0 - cos**2), 0.0, cos]], dtype=torch.float64)
    got = vmf_nll(UP, torch.tensor([kappa], dtype=torch.float64), target).item()
    assert got == pytest.approx(hand_nll(kappa, cos), rel=1e-10)


def test_vmf_nll_known_numbers_and_large_kappa_stability() -> None:
    k1 = vmf_nll(UP, torch.tensor([1.0], dtype=torch.float64), UP).item()
    assert k1 == pytest.approx(1.692464, abs=1e-5)  # log(2 pi (1 - e^-2))
    k10 = vmf_nll(UP, torch.tensor([10.0], dtype=torch.float64), UP).item()
    assert k10 == pytest.approx(-0.464717, abs=1e-5)
    # kappa = 1000: sinh overflows nowhere; -log C = log 4pi + log sinh k - log k ~ log 2pi + k - log k.
    k1000 = vmf_nll(UP, torch.tensor([1000.0], dtype=torch.float64), UP).item()
    assert k1000 == pytest.approx(math.log(2.0 * math.pi) - math.log(1000.0), abs=1e-9)
    for dtype in (torch.float32, torch.float64):
        big = log_vmf_normalizer(torch.tensor([1000.0, 1e5], dtype=dtype))
        assert torch.all(torch.isfinite(big))
    small = log_vmf_normalizer(torch.tensor([1e-4], dtype=torch.float64)).item()
    assert small == pytest.approx(-math.log(4.0 * math.pi), abs=1e-6)  # uniform on S^2 as kappa -> 0


def test_loss_terms_are_finite_and_backpropagate() -> None:
    torch.manual_seed(0)
    net = VMFContactNet(NetConfig(num_bins=7, hidden=16, global_dim=32))
    pts = torch.randn(2, 50, 3) * 0.05
    nrm = torch.nn.functional.normalize(torch.randn(2, 50, 3), dim=-1)
    out = net(pts, nrm)
    targets = {
        "baseline": torch.nn.functional.normalize(torch.randn(2, 50, 3), dim=-1),
        "width": torch.rand(2, 50) * 0.08,
        "grasp_w": (torch.rand(2, 50) > 0.5).float(),
        "bins": (torch.rand(2, 50, 7) > 0.5).float(),
        "bins_w": torch.rand(2, 50, 7),
        "graspable": (torch.rand(2, 50) > 0.5).float(),
        "graspable_w": torch.ones(2, 50),
    }
    losses = vmf_contact_loss(out, targets)
    assert set(losses) == {"baseline_nll", "approach_ce", "width", "graspness", "total"}
    assert all(torch.isfinite(v) for v in losses.values())
    losses["total"].backward()
    assert all(p.grad is not None for p in net.parameters())
    assert torch.allclose(out["mu"].norm(dim=-1), torch.ones(2, 50))
    assert torch.all(out["kappa"] >= math.exp(net.config.log_kappa_min) - 1e-6)
    assert torch.all((out["width"] > 0) & (out["width"] < net.config.max_width_m))


def test_checkpoint_round_trip_and_inference(tmp_path: Path) -> None:
    torch.manual_seed(1)
    net = VMFContactNet(NetConfig(num_bins=19, hidden=32, global_dim=64))
    path = tmp_path / "vmf_contact.pt"
    save_checkpoint(net, path)
    gen = LearnedGraspGenerator(str(path))
    pts, nrm = torch.randn(1, 30, 3), torch.nn.functional.normalize(torch.randn(1, 30, 3), dim=-1)
    with torch.no_grad():
        a, b = net.eval()(pts, nrm), gen.model(pts, nrm)
    for key in a:
        assert torch.allclose(a[key], b[key])
    frame = render_depth(
        [Box((0.0, 0.0), (0.05, 0.05, 0.06))],
        CameraIntrinsics.femto_mega(320, 240),
        view_on_sphere([0.0, 0.0, 0.03], 0.45, 45.0, 180.0),
    )
    raw = LearnedGraspGenerator(
        str(path), params=LearnedParams(min_graspness=0.0, max_grasps=64, check_collisions=False)
    ).generate(frame)
    assert len(raw) == 64
    np.testing.assert_allclose(np.linalg.norm(raw.baseline_mu, axis=1), 1.0, rtol=1e-5)
    assert np.all((raw.approach_scores > 0.0) & (raw.approach_scores < 1.0))  # per-bin probabilities
    gen = LearnedGraspGenerator(str(path), params=LearnedParams(min_graspness=0.0, max_grasps=64))
    g = gen.generate(frame)
    assert gen.num_bins == 19 and len(g) == 64
    np.testing.assert_array_equal(g.contacts, raw.contacts)
    # The collision test keeps a predicted bin's probability where the gripper fits, zeroes it elsewhere.
    kept = g.approach_scores > 0.0
    np.testing.assert_allclose(g.approach_scores[kept], raw.approach_scores[kept])
    assert not kept.all()
    stuck = ~kept.any(axis=1)
    assert np.all(g.quality[stuck] == 0.0)
    np.testing.assert_allclose(g.quality[~stuck], raw.quality[~stuck])
    assert np.all((g.quality >= 0.0) & (g.quality <= 1.0))


def test_missing_or_malformed_checkpoint_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.pt"
    with pytest.raises(UserInputError, match="nope.pt"):
        LearnedGraspGenerator(str(missing))
    bad = tmp_path / "bad.pt"
    torch.save({"weights": 1}, bad)
    with pytest.raises(UserInputError, match="bad.pt.*format 'none'"):
        LearnedGraspGenerator(str(bad))
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(UserInputError, match="junk.pt.*not a torch checkpoint"):
        LearnedGraspGenerator(str(junk))


def test_checkpoint_of_another_architecture_is_refused(tmp_path: Path) -> None:
    """Weights of a differently sized net, stored under a config that does not match them."""
    small = VMFContactNet(NetConfig(hidden=16, global_dim=32))
    path = tmp_path / "mismatch.pt"
    save_checkpoint(small, path)
    data = torch.load(path, weights_only=True)
    data["config"]["hidden"] = 32
    torch.save(data, path)
    with pytest.raises(UserInputError, match="mismatch.pt.*do not fit the architecture"):
        LearnedGraspGenerator(str(path))
    data["config"] = {"num_bins": 19, "channels": 3}
    torch.save(data, path)
    with pytest.raises(UserInputError, match="mismatch.pt.*do not fit"):
        LearnedGraspGenerator(str(path))


def test_baseline_from_normal_turns_with_the_surface() -> None:
    """With the correction head at zero mu is the inward normal, whatever the normal; the checkpoints
    trained before the option (baseline_from_normal False) still read mu from the head alone.
    """
    torch.manual_seed(2)
    net = VMFContactNet(NetConfig(num_bins=7, hidden=16, global_dim=32, baseline_from_normal=True))
    with torch.no_grad():
        net.head.weight[0:3].zero_()
        net.head.bias[0:3].zero_()
    pts = torch.randn(1, 40, 3) * 0.05
    nrm = torch.nn.functional.normalize(torch.randn(1, 40, 3), dim=-1)
    with torch.no_grad():
        mu = net(pts, nrm)["mu"]
        turned = net(pts, -nrm)["mu"]
    assert torch.allclose(mu, -nrm, atol=1e-6)
    assert torch.allclose(turned, nrm, atol=1e-6)
    free = VMFContactNet(NetConfig(num_bins=7, hidden=16, global_dim=32))
    with torch.no_grad():
        free.head.bias[0:3] = torch.tensor([0.0, 0.0, 2.0])
        free.head.weight[0:3].zero_()
        up = free(pts, nrm)["mu"]
    assert torch.allclose(up, torch.tensor([0.0, 0.0, 1.0]).expand_as(up))
