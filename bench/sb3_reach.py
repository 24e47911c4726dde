"""Stable-Baselines3 PPO learning jv reach through the Gymnasium env, beside this pipeline's TorchRL PPO
at the same frame budget, on the same machine, one after the other. Both policies are judged by the
pipeline's own evaluation (pipeline.evaluation.evaluate: the 27-goal grid, the deterministic policy),
during training every --eval-every frames and at the end. One JSON line per trainer, appended to
docs/bench/sb3_reach.jsonl:

    {"trainer", "task", "action_space", "seed", "frames", "seconds", "frames_per_s", "sr_grid",
     "frames_to_95", "seconds_to_95", "curve": [[frames, seconds, sr_grid], ...], "settings", "commit"}

`seconds` is training wall time including the periodic grid evaluations (as train.csv's), without
the final one. SB3 gets the pipeline's PPO settings where SB3 has them (conf/task/reach.yaml: frames
per batch, epochs, minibatch size, lr annealed to 0, gamma, lambda, clip, value coefficient, gradient
norm, initial log std, the Tanh MLP) and VecNormalize for the observations (the pipeline normalises
them inside its networks); its 16 envs are Gymnasium's single env in SB3's DummyVecEnv, so each
policy step of a world is one single-world env step.

    python bench/sb3_reach.py --frames 600000            # 600k frames each, seed 0
    python bench/sb3_reach.py --frames 300000 --trainers sb3 --out -
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from learning import (
    append_row,
    commit,
)  # bench/learning.py's: the JSON line out; HEAD, '+' when pipeline/ or conf/ is changed

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "bench" / "sb3_reach.jsonl"


def grid_success(cfg, policy) -> float:
    """The pipeline's evaluation of a policy (observations -> actions) in simulation: SR on the grid."""
    from pipeline import metrics
    from pipeline.envs.factory import make_sim_env
    from pipeline.evaluation import evaluate

    env = make_sim_env(cfg, cfg.eval.n_envs, seed=cfg.seed + 1000, track_constraints=True)
    try:
        return float(metrics.success_rate(evaluate(cfg, env, policy)))
    finally:
        env.close()


def first_reaching(curve: list, level: float) -> tuple:
    return next(((f, s) for f, s, sr in curve if sr >= level), (None, None))


def run_sb3(space: str, seed: int, frames: int, eval_every: int, n_envs: int) -> dict:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import pipeline.gym  # noqa: F401  (registers the ids)
    from pipeline.gym import env_config

    cfg = env_config("reach", space, seed=seed)
    p = cfg.task.ppo
    per_env = p.n_envs * p.steps_per_env // n_envs  # the pipeline's frames per batch
    envs = VecNormalize(
        make_vec_env(
            lambda: gym.make("ActionSpaceStudy/PandaReach-v0", action_space=space, seed=seed), n_envs=n_envs, seed=seed
        ),
        norm_obs=True,
        norm_reward=False,
        gamma=p.gamma,
    )
    settings = {
        "n_envs": n_envs,
        "n_steps": per_env,
        "batch_size": p.n_envs * p.steps_per_env // p.minibatches,
        "n_epochs": p.epochs,
        "learning_rate": f"linear {p.lr} -> 0" if p.anneal_lr else p.lr,
        "gamma": p.gamma,
        "gae_lambda": p.gae_lambda,
        "clip_range": p.clip_epsilon,
        "ent_coef": p.entropy_coef,
        "vf_coef": p.critic_coef,
        "max_grad_norm": p.max_grad_norm,
        "net_arch": list(cfg.task.network),
        "log_std_init": p.init_log_std,
        "VecNormalize": "observations",
        "torch_threads": torch.get_num_threads(),
    }
    model = PPO(
        "MlpPolicy",
        envs,
        n_steps=per_env,
        batch_size=settings["batch_size"],
        n_epochs=p.epochs,
        learning_rate=(lambda progress: p.lr * progress) if p.anneal_lr else p.lr,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_epsilon,
        ent_coef=p.entropy_coef,
        vf_coef=p.critic_coef,
        max_grad_norm=p.max_grad_norm,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs=dict(
            net_arch=dict(pi=list(cfg.task.network), vf=list(cfg.task.network)),
            activation_fn=torch.nn.Tanh,
            log_std_init=p.init_log_std,
        ),
    )

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(envs.normalize_obs(obs.astype(np.float32)), deterministic=True)[0].astype(np.float64)

    curve, start = [], time.perf_counter()

    class Grid(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps // eval_every > len(curve):
                curve.append([self.num_timesteps, round(time.perf_counter() - start, 1), grid_success(cfg, policy)])
                print(f"sb3 {curve[-1]}", flush=True)
            return True

    model.learn(total_timesteps=frames, callback=Grid())
    seconds = time.perf_counter() - start
    row = {
        "trainer": "sb3-ppo",
        "frames": int(model.num_timesteps),
        "seconds": round(seconds, 1),
        "frames_per_s": round(model.num_timesteps / seconds),
        "sr_grid": grid_success(cfg, policy),
        "curve": curve,
        "settings": settings,
    }
    envs.close()
    return row


def run_torchrl(space: str, seed: int, frames: int, threads: int, root: Path) -> dict:
    import pandas as pd

    from pipeline.compose import compose_config
    from pipeline.config import validate
    from pipeline.evaluation import load_policy
    from pipeline.runner import run_stages

    cfg = compose_config(
        [
            "task=reach",
            f"action_space={space}",
            f"seed={seed}",
            "stages=[train]",
            "tracking=none",
            "train.progress=none",
            f"paths.root={root}",
            f"train.frames={frames}",
            f"train.torch_threads={threads}",
        ]
    )
    start = time.perf_counter()
    run_dir = run_stages(cfg)
    wall = time.perf_counter() - start
    log = pd.read_csv(run_dir / "train.csv").dropna(subset=["sr_grid"])
    curve = [[int(f), round(float(s), 1), float(sr)] for f, s, sr in zip(log["frames"], log["seconds"], log["sr_grid"])]
    typed = validate(cfg)
    last = pd.read_csv(run_dir / "train.csv").iloc[-1]
    p = typed.task.ppo
    return {
        "trainer": "torchrl-ppo (this pipeline)",
        "frames": int(last["frames"]),
        "seconds": round(float(last["seconds"]), 1),
        "wall_s_with_setup": round(wall, 1),
        "frames_per_s": round(float(last["frames"] / last["seconds"])),
        "sr_grid": grid_success(typed, load_policy(typed, run_dir)),
        "curve": curve,
        "settings": {
            "n_envs": p.n_envs,
            "steps_per_env": p.steps_per_env,
            "epochs": p.epochs,
            "minibatches": p.minibatches,
            "eval_every_iterations": typed.train.eval_every,
            "torch_threads": threads,
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--space", default="jv")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=500_000)
    parser.add_argument("--eval-every", type=int, default=50_000, help="SB3: frames between grid evaluations")
    parser.add_argument("--n-envs", type=int, default=16, help="SB3's DummyVecEnv of single Gymnasium envs")
    parser.add_argument("--trainers", nargs="+", choices=("sb3", "torchrl"), default=("sb3", "torchrl"))
    parser.add_argument("--out", default=str(OUT), help="the JSON lines file to append to ('-': print only)")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of both (train.torch_threads); more than the free cores stalls both",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    code = commit()  # the pipeline was imported now: a commit made while the runs go on is not theirs
    with tempfile.TemporaryDirectory() as tmp:
        for trainer in args.trainers:
            if trainer == "sb3":
                row = run_sb3(args.space, args.seed, args.frames, args.eval_every, args.n_envs)
            else:
                row = run_torchrl(args.space, args.seed, args.frames, args.threads, Path(tmp))
            to_95 = first_reaching(row["curve"], 0.95)
            row = {"trainer": row.pop("trainer"), "task": "reach", "action_space": args.space, "seed": args.seed} | row
            row |= {"frames_to_95": to_95[0], "seconds_to_95": to_95[1], "commit": code}
            append_row(row, args.out)


if __name__ == "__main__":
    main()
