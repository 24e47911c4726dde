"""The training loop's pure helpers in pipeline/rl/ppo.py, on hand-made tensors (no simulator)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from pipeline.rl import ppo
from pipeline.rl.ppo import ReturnNormalizer, adapt_lr, gaussian_kl, gradient_groups


def test_return_normalizer_divides_by_the_std_of_the_discounted_return():
    norm = ReturnNormalizer(2, gamma=0.5)
    reward = torch.tensor([[1.0, 1.0, 1.0], [2.0, 0.0, 2.0]])
    done = torch.tensor([[False, True, False], [False, False, False]])
    # world 0: returns 1, 1.5 (done: back to 0), 1; world 1: 2, 1, 2.5
    scaled = norm(reward, done)
    # mean 1.5, population variance (0.25 + 0 + 0.25 + 0.25 + 0.25 + 1) / 6 = 1/3; the prior (count 1e-4) is negligible
    std = (1 / 3) ** 0.5
    torch.testing.assert_close(scaled, reward / std, rtol=1e-4, atol=0)
    torch.testing.assert_close(norm.mean.item(), 1.5, rtol=1e-4, atol=0)
    torch.testing.assert_close(norm.returns, torch.tensor([1.0, 2.5], dtype=torch.float64))  # carried to the next batch


def test_return_normalizer_state_round_trips():
    a = ReturnNormalizer(3, gamma=0.9)
    a(torch.rand(3, 4), torch.zeros(3, 4, dtype=torch.bool))
    b = ReturnNormalizer(3, gamma=0.9)
    b.load_state_dict(a.state_dict())
    reward, done = torch.rand(3, 4), torch.rand(3, 4) > 0.7
    torch.testing.assert_close(a(reward, done), b(reward, done))


@pytest.mark.parametrize("per_network", [False, True])
def test_gradient_groups(per_network):
    class PPO:
        clip_grad_per_network = per_network

    actor, critic = nn.Linear(2, 2), nn.Linear(2, 1)
    loss_module = nn.ModuleList([actor, critic])
    groups = gradient_groups(PPO(), actor, critic, loss_module)
    if per_network:
        assert [len(g) for g in groups] == [2, 2]  # weight and bias of each, clipped apart
        assert groups[0][0] is actor.weight and groups[1][0] is critic.weight
    else:
        assert [len(g) for g in groups] == [4]


@pytest.mark.parametrize(
    ("flags", "units", "precision"),
    [
        ("fpu avx512f amx_bf16 avx512_bf16 amx_tile", "amx_bf16 avx512_bf16", "bf16"),  # Sapphire Rapids
        ("fpu avx512f avx512_bf16", "avx512_bf16", "bf16"),  # Zen 4
        ("fpu avx2 fma", "", "fp32"),
    ],
)
def test_auto_precision_reads_the_cpus_bf16_units(monkeypatch, tmp_path, flags, units, precision):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text(f"processor\t: 0\nflags\t\t: {flags}\n")
    monkeypatch.setattr(ppo, "Path", lambda _: cpuinfo)
    assert ppo.cpu_bf16_units() == units
    assert ppo.resolve_precision("auto") == precision
    assert ppo.resolve_precision("fp32") == "fp32"


def test_no_cpuinfo_means_no_bf16_units(monkeypatch, tmp_path):
    monkeypatch.setattr(ppo, "Path", lambda _: tmp_path / "missing")
    assert ppo.cpu_bf16_units() == ""
    assert ppo.resolve_precision("auto") == "fp32"


@pytest.mark.parametrize(
    "kl,expected",
    [
        (0.03, 1e-3 / 1.5),  # over twice the target: smaller steps
        (0.02, 1e-3),  # within [target / 2, 2 target]: unchanged
        (0.005, 1e-3),
        (0.004, 1.5e-3),  # under half of it: larger steps
        (-0.001, 1e-3),  # a negative estimate says nothing
    ],
)
def test_adapt_lr_keeps_the_kl_near_its_target(kl, expected):
    assert adapt_lr(1e-3, kl, desired_kl=0.01) == pytest.approx(expected)


def test_adapt_lr_stays_within_its_bounds():
    assert adapt_lr(1e-5, 1.0, desired_kl=0.01) == 1e-5
    assert adapt_lr(1e-2, 0.0, desired_kl=0.01) == 1e-2


def test_gaussian_kl_matches_torch_distributions():
    loc_old, loc_new = torch.randn(5, 3), torch.randn(5, 3)
    scale_old, scale_new = torch.rand(5, 3) + 0.1, torch.rand(5, 3) + 0.1
    old, new = torch.distributions.Normal(loc_old, scale_old), torch.distributions.Normal(loc_new, scale_new)
    expected = torch.distributions.kl_divergence(old, new).sum(-1).mean()
    assert gaussian_kl(loc_old, scale_old, loc_new, scale_new) == pytest.approx(float(expected), rel=1e-5)
    assert gaussian_kl(loc_old, scale_old, loc_old, scale_old) == 0.0
