"""Evaluation speed on one core: seconds per episode and real-time factor (simulated seconds per wall
second) of the training simulation and the twin, one world, one thread. One JSON line per point:

    {"backend", "task", "action_space", "seconds_per_episode", "realtime_factor"}

The policy is a freshly initialised network of the paper's size: speed does not depend on training.

    python bench/eval.py              # sim and twin, both tasks, jv, jp, jt, cv, cp
    python bench/eval.py --quick      # twin, reach, jv
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from torchrl.data import Bounded

from pipeline.compose import load_config
from pipeline.envs.factory import make_sim_env, make_twin_env
from pipeline.evaluation import deterministic_policy, run_episodes
from pipeline.rl.networks import make_agent
from pipeline.rl.ppo import network_sizes


def measure(backend: str, task: str, space: str, episodes: int) -> dict:
    cfg = load_config([f"task={task}", f"action_space={space}", "sim.n_threads=1"])
    env = (make_twin_env(cfg, 1, seed=0, n_threads=1) if backend == "twin" else make_sim_env(cfg, 1, seed=0, track_constraints=True))
    actor, _, _ = make_agent(env.task.obs_dim, env.action_space.dim, network_sizes(cfg), -0.5, Bounded(-1.0, 1.0, (env.action_space.dim,)))
    policy = deterministic_policy(actor.module[0].module)
    start = time.perf_counter()
    for episode in range(episodes):
        run_episodes(env, policy, env.task.sample_start(np.random.default_rng(episode), 1), np.array([episode]))
    seconds = (time.perf_counter() - start) / episodes
    env.close()
    simulated = cfg.task.episode_steps / cfg.sim.policy_hz
    return {"backend": backend, "task": task, "action_space": space, "seconds_per_episode": round(seconds, 3),
            "realtime_factor": round(simulated / seconds, 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    points = [("twin", "reach", "jv")] if args.quick else [
        (backend, task, space) for backend in ("sim", "twin") for task in ("reach", "push") for space in ("jv", "jp", "jt", "cv", "cp")]
    for backend, task, space in points:
        print(json.dumps(measure(backend, task, space, args.episodes)), flush=True)


if __name__ == "__main__":
    main()
