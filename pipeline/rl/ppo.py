"""Helpers of the PPO training script (pipeline/stages/train.py): the agent, the loss, statistics."""

from __future__ import annotations

import csv
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from pipeline.config import Config, drop_added_later
from pipeline.control.action_spaces import SPACES
from pipeline.envs.sim import STATE_LAYOUT
from pipeline.rl.networks import make_agent, merge_moments

log = logging.getLogger("pipeline.train")

TRAIN_COLUMNS = [
    "iteration",
    "frames",
    "er_mean",
    "er_std",
    "success",
    "sr_grid",
    "episodes",
    "unstable",
    "object_lost",
    "loss_objective",
    "loss_critic",
    "seconds",
    "frames_per_s",
    "collect_s",
    "update_s",
    "precision",
    "lr",
    "kl",
    "chained",  # 1 where the batch's new episodes started their boxes by the chaining rule (task.chain_episodes)
]


#: The CPU flags (Linux's /proc/cpuinfo) of instructions that multiply bf16 matrices natively.
BF16_UNITS = ("amx_bf16", "avx512_bf16")


def cpu_bf16_units() -> str:
    """This CPU's native bf16 instructions among BF16_UNITS, space-separated ("" where it has none or
    /proc/cpuinfo cannot be read): benchmark rows record it, since bf16's gain differs between them."""
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        return ""
    return " ".join(unit for unit in BF16_UNITS if unit in flags)


def cpu_has_fast_bf16() -> bool:
    """Whether this CPU multiplies bf16 matrices natively (AMX or AVX512-BF16); elsewhere bf16 is
    emulated and slower than fp32."""
    return bool(cpu_bf16_units())


def resolve_precision(setting: str) -> str:
    """train.precision -> "bf16" or "fp32" ("auto": bf16 where the CPU has it natively)."""
    if setting == "auto":
        return "bf16" if cpu_has_fast_bf16() else "fp32"
    return setting


#: Before each space held only its own keys, every conf/action_space/*.yaml held these ten; checkpoints
#: of that time hashed them all. A key the space does not read is hashed with that value, so that their
#: fingerprints, and the run folders that hold them, stay valid.
LEGACY_ACTION_SPACE = {
    "c": 1.0,
    "velocity_fraction": 0.5,
    "torque_fraction": 0.5,
    "position_min": [0.2, -0.6, 0.0],
    "position_max": [0.8, 0.6, 0.8],
    "pose_gain": 5.0,
}


def legacy_action_space(space: dict) -> dict:
    """The action_space section in the uniform ten-key form the fingerprint hashes."""
    return LEGACY_ACTION_SPACE | {key: value for key, value in space.items() if value is not None}


def fingerprint(cfg: Config) -> str:
    """What a checkpoint's training depends on: a run folder resumes only a run of the same setup
    (the budget train.frames may grow, and with it the schedules over it: the learning rate's annealing
    and task.chain_episodes_after; evaluation, tracking and paths may change)."""
    import hashlib
    import json

    from omegaconf import OmegaConf

    setup = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    kept = {key: setup[key] for key in ("task", "action_space", "controller", "sim", "dr", "seed")}
    kept["action_space"] = legacy_action_space(kept["action_space"])
    drop_added_later(kept)
    kept["task"].pop("frames")  # the task's default budget, which may grow like train.frames
    kept["task"].pop("chain_episodes_after", None)  # push: half of train.frames (conf/task/push.yaml)
    kept["task"].pop("eval_episodes", None)  # evaluation only
    kept["state_layout"] = STATE_LAYOUT  # a checkpoint's world states must fit this backend's
    kept["precision"] = resolve_precision(cfg.train.precision)  # another precision would not continue exactly
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:16]


def autocast(precision: str):
    """The context the PPO update runs in: the networks' matrix products in bf16, everything the
    loss computes from their (fp32-cast) outputs in fp32 (see networks.py)."""
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")


def network_sizes(cfg: Config) -> list[int]:
    """The paper's MLP for the task; a torque space (jt) gets the two extra 1024-unit layers."""
    hidden = list(cfg.task.network)
    if SPACES.bases[cfg.action_space.base].order == "torque":
        hidden = list(cfg.task.torque_extra_layers) + hidden
    return hidden


def build_agent(cfg: Config, env):
    ppo = cfg.task.ppo
    actor, critic, norm = make_agent(
        env.vec_env.task.obs_dim, env.vec_env.action_space.dim, network_sizes(cfg), ppo.init_log_std, env.action_spec
    )
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=ppo.clip_epsilon,
        entropy_bonus=ppo.entropy_coef > 0,
        entropy_coeff=ppo.entropy_coef,
        critic_coeff=ppo.critic_coef,
        normalize_advantage=True,
        loss_critic_type="l2",
    )
    advantage = GAE(gamma=ppo.gamma, lmbda=ppo.gae_lambda, value_network=critic, average_gae=False)
    return actor, critic, norm, loss, advantage


def make_optimizer(loss_module, lr: float, fused: bool = True) -> torch.optim.Adam:
    """Adam over actor and critic. fused: one kernel over all parameters instead of a Python loop
    over them, the same update up to rounding, and a push network's step costs a third of the plain
    one's (python bench/ppo_update.py --optimizer plain fused)."""
    return torch.optim.Adam(loss_module.parameters(), lr=lr, eps=1e-5, fused=fused)


#: adapt_lr's step factor and the learning rate's bounds, as rsl_rl's adaptive schedule has them.
KL_LR_FACTOR, KL_LR_MIN, KL_LR_MAX = 1.5, 1e-5, 1e-2


def gaussian_kl(loc_old, scale_old, loc_new, scale_new) -> float:
    """Mean over the rows of KL(old || new) between diagonal Gaussians (summed over action dims): how far
    an update moved the policy from the one that collected the batch."""
    ratio = scale_old / scale_new
    kl = torch.log(1.0 / ratio) + 0.5 * (ratio**2 + ((loc_old - loc_new) / scale_new) ** 2) - 0.5
    return float(kl.sum(-1).mean())


def adapt_lr(lr: float, kl: float, desired_kl: float) -> float:
    """The next update's learning rate under the adaptive schedule (task.ppo.desired_kl): divided by 1.5
    when this update moved the policy by a KL over twice the target, multiplied by 1.5 when by under
    half of it, within [1e-5, 1e-2]. Each update then changes the policy by about a fixed amount
    instead of its weights. rsl_rl adapts after every minibatch, where the KL from the collecting policy
    grows with each epoch: later epochs cut the rate again and again, and it fell to its bound here."""
    if kl > 2.0 * desired_kl:
        return max(KL_LR_MIN, lr / KL_LR_FACTOR)
    if 0.0 <= kl < 0.5 * desired_kl:
        return min(KL_LR_MAX, lr * KL_LR_FACTOR)
    return lr


def gradient_groups(ppo, actor, critic, loss_module) -> list[list[torch.nn.Parameter]]:
    """The parameter groups that task.ppo.max_grad_norm bounds one by one: the actor and the critic
    apart (clip_grad_per_network), or all together. Together, a critic loss of ~100 (push's returns
    are in the hundreds) has most of the norm, and clipping it shrinks the actor's step with it."""
    if ppo.clip_grad_per_network:
        return [list(actor.parameters()), list(critic.parameters())]
    return [list(loss_module.parameters())]


class ReturnNormalizer:
    """Divides rewards by the running std of each world's discounted return (task.ppo.normalize_reward),
    as CleanRL's and Stable-Baselines3's PPO do, so the critic's targets stay near 1 whatever the
    task's reward scale. The optimum is unchanged: every reward of a batch is divided by one number."""

    def __init__(self, n: int, gamma: float):
        self.gamma = gamma
        self.returns = torch.zeros(n, dtype=torch.float64)
        self.mean, self.var, self.count = (
            torch.zeros((), dtype=torch.float64),
            torch.ones((), dtype=torch.float64),
            1e-4,
        )

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """reward, done: (N, T); returns the scaled rewards. Updates the statistics with this batch first."""
        discounted = torch.empty(reward.shape, dtype=torch.float64)
        for t in range(reward.shape[1]):
            self.returns = self.returns * self.gamma + reward[:, t].double()
            discounted[:, t] = self.returns
            self.returns = torch.where(done[:, t], torch.zeros_like(self.returns), self.returns)
        self.mean, self.var, self.count = merge_moments(self.mean, self.var, self.count, discounted.reshape(-1))
        return (reward / torch.sqrt(self.var + 1e-8)).to(reward.dtype)

    def state_dict(self) -> dict:
        return {"returns": self.returns, "mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.returns, self.mean, self.var, self.count = state["returns"], state["mean"], state["var"], state["count"]


@dataclass
class EpisodeStats:
    """Running returns of the N worlds across batches; finished episodes' returns and successes."""

    returns: torch.Tensor

    @classmethod
    def zeros(cls, n: int) -> EpisodeStats:
        return cls(torch.zeros(n))

    def update(self, batch) -> tuple[torch.Tensor, torch.Tensor, int]:
        reward = batch["next", "reward"][..., 0]
        done = batch["next", "done"][..., 0]
        success = batch["next", "success"][..., 0]
        finished, succeeded = [], []
        for t in range(reward.shape[1]):
            self.returns += reward[:, t]
            ended = done[:, t]
            if ended.any():
                finished.append(self.returns[ended].clone())
                succeeded.append(success[:, t][ended].float())
                self.returns[ended] = 0.0
        if not finished:
            return torch.empty(0), torch.empty(0), 0
        return torch.cat(finished), torch.cat(succeeded), int(sum(len(f) for f in finished))


class TrainLog:
    """train.csv, appended row by row and flushed, so a killed run keeps every finished iteration."""

    def __init__(self, path: Path, keep_until: int, reward_names: tuple[str, ...] = ()):
        self.path = Path(path)
        self.columns = TRAIN_COLUMNS + [f"reward_{name}" for name in reward_names]
        rows = []
        if self.path.exists() and keep_until > 0:
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= keep_until]
        with self.path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    def append(self, row: dict) -> None:
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns).writerow({k: row.get(k, "") for k in self.columns})


def reward_term_means(batch, names: tuple[str, ...]) -> dict[str, float]:
    """Each reward term's mean per policy step over a collected batch: `reward_<name>`."""
    means = batch["next", "reward_terms"].reshape(-1, len(names)).mean(0)
    return {f"reward_{name}": float(value) for name, value in zip(names, means)}


class Progress:
    """A tqdm bar on a terminal, plain log lines otherwise (or nothing)."""

    def __init__(self, mode: str, total_frames: int, initial_frames: int, every_s: float = 10.0):
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "log"
        self.mode, self.total, self.every_s, self._last = mode, total_frames, every_s, 0.0
        self.start_time, self.start_frames = time.time(), initial_frames
        self.bar = None
        self.er, self.success = float("nan"), float("nan")  # last known: not every batch ends an episode
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(
                total=total_frames, initial=initial_frames, unit="frames", unit_scale=True, dynamic_ncols=True
            )

    def update(self, frames: int, added: int, er: float, success: float, sr_grid: float) -> None:
        rate = (frames - self.start_frames) / max(time.time() - self.start_time, 1e-9)
        if er == er:
            self.er, self.success = er, success
        er, success = self.er, self.success
        if self.bar is not None:
            self.bar.update(added)
            self.bar.set_postfix(ER=f"{er:.1f}", success=f"{success:.2f}", sr_grid=f"{sr_grid:.2f}", refresh=False)
        elif self.mode == "log" and (time.time() - self._last > self.every_s or frames >= self.total):
            self._last = time.time()
            eta = (self.total - frames) / max(rate, 1e-9)
            log.info(
                "frames %d/%d (%.0f%%)  %.0f frames/s  ER %.2f  success %.2f  sr_grid %.2f  ETA %.0f s",
                frames,
                self.total,
                100 * frames / self.total,
                rate,
                er,
                success,
                sr_grid,
                eta,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
