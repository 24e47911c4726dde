"""Policy and value networks: the paper's MLPs behind a running observation normaliser."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator


def merge_moments(mean, var, count, batch: torch.Tensor):
    """Running (mean, var, count) merged with a batch's, over its first axis (Chan et al.'s parallel update)."""
    n, batch_mean, batch_var = batch.shape[0], batch.mean(0), batch.var(0, unbiased=False)
    total = count + n
    delta = batch_mean - mean
    m2 = var * count + batch_var * n + delta**2 * count * n / total
    return mean + delta * n / total, m2 / total, total


class ObservationNorm(nn.Module):
    """Running mean/std of the observations (Chan et al.'s parallel update), stored as buffers so the
    checkpoint carries it. Updated by the training loop, frozen everywhere else."""

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))
        self.clip = clip

    @torch.no_grad()
    def update(self, batch: torch.Tensor) -> None:
        batch = batch.reshape(-1, batch.shape[-1]).double()
        mean, var, count = merge_moments(self.mean.double(), self.var.double(), self.count, batch)
        self.mean.copy_(mean.float())
        self.var.copy_(var.float())
        self.count.copy_(count)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return ((obs - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-self.clip, self.clip)


class GaussianHead(nn.Module):
    """Mean from the network, a state-independent learned log std: PPO's usual continuous policy."""

    def __init__(self, norm: ObservationNorm, body: nn.Module, act_dim: int, init_log_std: float):
        super().__init__()
        self.norm, self.body = norm, body
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    def forward(self, obs):
        loc = self.body(self.norm(obs)).float()  # fp32 under bf16 autocast: log-probs and ratios stay exact
        return loc, self.log_std.clamp(-5.0, 1.0).exp().expand_as(loc)


class Critic(nn.Module):
    def __init__(self, norm: ObservationNorm, body: nn.Module):
        super().__init__()
        self.norm, self.body = norm, body

    def forward(self, obs):
        return self.body(self.norm(obs)).float()  # fp32 under bf16 autocast: advantages and losses stay fp32


def _mlp(in_dim: int, out_dim: int, hidden: list[int], last_gain: float) -> nn.Module:
    mlp = MLP(in_features=in_dim, out_features=out_dim, num_cells=list(hidden), activation_class=nn.Tanh)
    for layer in mlp.modules():
        if isinstance(layer, nn.Linear):
            nn.init.orthogonal_(layer.weight, gain=2**0.5)
            nn.init.zeros_(layer.bias)
    last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
    nn.init.orthogonal_(last.weight, gain=last_gain)  # small policy outputs at first: exploration starts near a = 0
    return mlp


def make_agent(obs_dim: int, act_dim: int, hidden: list[int], init_log_std: float, action_spec):
    """(actor, critic, norm): TorchRL modules reading "observation", sharing one normaliser."""
    norm = ObservationNorm(obs_dim)
    head = GaussianHead(norm, _mlp(obs_dim, act_dim, hidden, 0.01), act_dim, init_log_std)
    actor = ProbabilisticActor(
        TensorDictModule(head, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=IndependentNormal,
        return_log_prob=True,
        default_interaction_type="random",
    )
    critic = ValueOperator(Critic(norm, _mlp(obs_dim, 1, hidden, 1.0)), in_keys=["observation"])
    return actor, critic, norm
