"""Stage `train`: PPO with TorchRL on the batched simulation; writes checkpoint.pt and train.csv.

Shaped like TorchRL's sota-implementations/ppo: read the config once, build env/agent/loss, then one
loop of collect -> GAE -> epochs of minibatch updates -> log -> checkpoint. A killed run resumes
from its last checkpoint (the worlds' state and every RNG included, so it continues as if never
stopped).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch
from torchrl.collectors import Collector

from pipeline import checkpoint
from pipeline.config import Config, ConfigError
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.evaluation import deterministic_policy, final_success, reach_grid
from pipeline.rl.ppo import (
    EpisodeStats,
    Progress,
    ReturnNormalizer,
    TrainLog,
    adapt_lr,
    autocast,
    build_agent,
    fingerprint,
    gaussian_kl,
    gradient_groups,
    make_optimizer,
    resolve_precision,
    reward_term_means,
)

CHECKPOINT = "checkpoint.pt"


def grid_evaluator(cfg: Config):
    """Success rate of the deterministic policy on the reach evaluation grid (None for push, whose
    evaluation protocol is the eval_sim stage's)."""
    if cfg.task.name != "reach":
        return None
    goals = reach_grid(cfg.task.goal_low, cfg.task.goal_high, cfg.task.eval_grid)
    env = make_sim_env(cfg, len(goals), seed=cfg.seed + 1_000_003)

    def evaluate(actor_head) -> float:
        start = env.task.sample_start(np.random.default_rng(cfg.seed), len(goals), goal=goals)
        return float(final_success(env, deterministic_policy(actor_head), start).mean())

    return evaluate


def run(cfg: Config, run_dir: Path, tracker) -> None:
    ppo, train = cfg.task.ppo, cfg.train
    frames_per_batch = ppo.n_envs * ppo.steps_per_env
    minibatch_size = frames_per_batch // ppo.minibatches
    iterations = math.ceil(train.frames / frames_per_batch)
    eval_every = cfg.train.eval_every
    precision = resolve_precision(train.precision)
    torch.set_num_threads(train.torch_threads)
    torch.manual_seed(cfg.seed)

    chain_from = cfg.task.chain_episodes_after if cfg.task.chain_episodes else math.inf  # frames
    vec_env = make_sim_env(cfg, ppo.n_envs, cfg.seed, stagger_episodes=train.stagger_episodes)
    env = PandaTorchEnv(vec_env)
    actor, critic, norm, loss_module, advantage = build_agent(cfg, env)
    optimizer = make_optimizer(loss_module, ppo.lr)
    actor_head = actor.module[0].module
    evaluate_grid = grid_evaluator(cfg)
    stats = EpisodeStats.zeros(ppo.n_envs)
    normalize_reward = ReturnNormalizer(ppo.n_envs, ppo.gamma) if ppo.normalize_reward else None
    clip_groups = gradient_groups(ppo, actor, critic, loss_module)

    start_iteration, frames, seconds = 0, 0, 0.0
    path = run_dir / CHECKPOINT
    if path.exists():
        state = checkpoint.load(path)
        if state.get("fingerprint") != fingerprint(cfg):
            raise ConfigError(
                f"{run_dir} holds a checkpoint of a different setup (task, action space, controller, sim, dr, "
                f"seed or the simulation's state layout differ); delete the folder or choose another paths.root to start afresh"
            )
        actor.load_state_dict(state["actor"]), critic.load_state_dict(state["critic"])
        optimizer.load_state_dict(state["optimizer"])
        vec_env.load_state_dict(state["env"])
        rng_state = state["torch_rng"]
        stats.returns = state["returns"]
        if normalize_reward is not None:
            normalize_reward.load_state_dict(state["reward_normalizer"])
        start_iteration, frames, seconds = state["iteration"], state["frames"], state["seconds"]
    vec_env.chain_episodes = frames >= chain_from
    reward_names = vec_env.task.reward_names
    train_log = TrainLog(run_dir / "train.csv", keep_until=start_iteration, reward_names=reward_names)
    if start_iteration >= iterations:
        return

    collector = Collector(
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=(iterations - start_iteration) * frames_per_batch,
        trust_policy=True,
        auto_register_policy_transforms=False,
    )
    if start_iteration:
        # Building the collector draws from torch's RNG (it probes the policy and env): restore the RNG
        # after it, so the resumed run samples exactly what the uninterrupted one would have.
        torch.set_rng_state(rng_state)
    progress = Progress(train.progress, iterations * frames_per_batch, frames)
    sr_grid = float("nan")
    tick = time.time()
    for iteration, batch in enumerate(collector, start=start_iteration + 1):
        collected = time.time()
        chained = vec_env.chain_episodes  # while this batch was collected
        if ppo.anneal_lr:
            for group in optimizer.param_groups:
                group["lr"] = ppo.lr * (1.0 - (iteration - 1) / iterations)
        returns, successes, episodes = stats.update(batch)  # the task's own rewards, before any scaling
        terms = reward_term_means(batch, reward_names)
        if normalize_reward is not None:
            reward = batch["next", "reward"]
            reward[..., 0] = normalize_reward(reward[..., 0], batch["next", "done"][..., 0])
        with torch.no_grad(), autocast(precision):
            advantage(batch)
        flat = batch.reshape(-1)
        for _ in range(ppo.epochs):
            for index in torch.randperm(flat.shape[0]).split(minibatch_size):
                with autocast(precision):
                    losses = loss_module(flat[index])
                loss = (
                    losses["loss_objective"]
                    + losses["loss_critic"]
                    + (losses["loss_entropy"] if "loss_entropy" in losses.keys() else 0.0)
                )
                optimizer.zero_grad()
                loss.backward()
                for group in clip_groups:
                    torch.nn.utils.clip_grad_norm_(group, ppo.max_grad_norm)
                optimizer.step()
        with torch.no_grad(), autocast(precision):
            loc, scale = actor_head(flat["observation"])
        kl = gaussian_kl(flat["loc"], flat["scale"], loc, scale)  # how far this update moved the policy
        lr = optimizer.param_groups[0]["lr"]
        if ppo.desired_kl > 0:  # the next update's rate
            for group in optimizer.param_groups:
                group["lr"] = adapt_lr(lr, kl, ppo.desired_kl)
        norm.update(batch["observation"])
        collector.update_policy_weights_()

        frames += frames_per_batch
        vec_env.chain_episodes = frames >= chain_from  # for the batches collected from now on
        now = time.time()
        elapsed, collect_s, update_s, tick = now - tick, collected - tick, now - collected, now
        seconds += elapsed
        graded = evaluate_grid is not None and (iteration % eval_every == 0 or iteration == iterations)
        if graded:
            sr_grid = evaluate_grid(actor_head)
        row = {
            "iteration": iteration,
            "frames": frames,
            "er_mean": float(returns.mean()) if episodes else float("nan"),
            "er_std": float(returns.std()) if episodes > 1 else float("nan"),
            "success": float(successes.mean()) if episodes else float("nan"),
            "sr_grid": sr_grid if graded else float("nan"),
            "episodes": episodes,
            "unstable": vec_env.unstable_total,
            "object_lost": vec_env.object_lost_total,
            "loss_objective": float(losses["loss_objective"].detach()),
            "loss_critic": float(losses["loss_critic"].detach()),
            "seconds": seconds,
            "frames_per_s": frames_per_batch / max(elapsed, 1e-9),
            "collect_s": collect_s,  # stepping the worlds with the policy (the collector)
            "update_s": update_s,  # GAE, the PPO epochs and the normaliser updates
            "precision": precision,
            "lr": lr,  # this update's (anneal_lr, desired_kl)
            "kl": kl,
            "chained": int(chained),
        } | terms
        train_log.append(row)
        logged = ["er_mean", "success", "sr_grid", "loss_objective", "loss_critic"] + [
            f"reward_{n}" for n in reward_names
        ]
        tracker.log_metrics({k: row[k] for k in logged}, step=frames)
        progress.update(frames, frames_per_batch, row["er_mean"], row["success"], sr_grid)
        if iteration % train.checkpoint_every == 0 or iteration == iterations:
            checkpoint.save(
                path,
                {
                    "actor": actor.state_dict(),
                    "critic": critic.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "env": vec_env.state_dict(),
                    "torch_rng": torch.get_rng_state(),
                    "returns": stats.returns,
                    **({"reward_normalizer": normalize_reward.state_dict()} if normalize_reward is not None else {}),
                    "iteration": iteration,
                    "frames": frames,
                    "seconds": seconds,
                    "fingerprint": fingerprint(cfg),
                },
            )
    progress.close()
    collector.shutdown()
    vec_env.close()


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("train")
