"""Evaluation speed on one core: seconds per episode and real-time factor (simulated seconds per wall
second) of the training simulation and the twin, one world, one thread. One JSON line per point:

    {"backend", "task", "action_space", "seconds_per_episode", "realtime_factor"}

The policy is a freshly initialised network of the paper's size: speed does not depend on training.
`--stages` times what the study runs on the twin per policy instead, at the default protocol (eval.n_envs
worlds, eval.episodes episodes): eval_real on every draw of real.twin.seeds, and the gap stage (every
distinct variant of pipeline/real/gap.py):

    {"stage", "task", "action_space", "draws", "episodes", "evaluations", "seconds"}

(episodes: eval.episodes of each evaluation; rows without it were measured at 27)

    python bench/eval.py              # sim and twin, both tasks, jv, jp, jt, cv, cp
    python bench/eval.py --quick      # twin, reach, jv
    python bench/eval.py --stages     # eval_real with K draws and the gap stage, both tasks, jv and jt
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
    env = (
        make_twin_env(cfg, 1, seed=0, n_threads=1)
        if backend == "twin"
        else make_sim_env(cfg, 1, seed=0, track_constraints=True)
    )
    actor, _, _ = make_agent(
        env.task.obs_dim, env.action_space.dim, network_sizes(cfg), -0.5, Bounded(-1.0, 1.0, (env.action_space.dim,))
    )
    policy = deterministic_policy(actor.module[0].module)
    start = time.perf_counter()
    for episode in range(episodes):
        run_episodes(env, policy, env.task.sample_start(np.random.default_rng(episode), 1), np.array([episode]))
    seconds = (time.perf_counter() - start) / episodes
    env.close()
    simulated = cfg.task.episode_steps / cfg.sim.policy_hz
    return {
        "backend": backend,
        "task": task,
        "action_space": space,
        "seconds_per_episode": round(seconds, 3),
        "realtime_factor": round(simulated / seconds, 2),
    }


def measure_stages(task: str, space: str) -> list[dict]:
    """Wall time of eval_real (every twin draw) and of the gap stage for one policy."""
    from pipeline.real.twin import TwinParams
    from pipeline.stages import gap
    from pipeline.stages.eval_real import evaluate_twins

    cfg = load_config([f"task={task}", f"action_space={space}"])
    env = make_sim_env(cfg, 1, seed=0)
    actor, _, _ = make_agent(
        env.task.obs_dim, env.action_space.dim, network_sizes(cfg), -0.5, Bounded(-1.0, 1.0, (env.action_space.dim,))
    )
    env.close()
    policy = deterministic_policy(actor.module[0].module)
    draws = TwinParams.draws(dict(cfg.real.twin))
    start = time.perf_counter()
    evaluate_twins(cfg, policy, draws)
    real = time.perf_counter() - start
    start = time.perf_counter()
    _, result = gap.measure(cfg, policy)
    budget = time.perf_counter() - start
    common = {"task": task, "action_space": space, "draws": len(draws), "episodes": int(cfg.eval.episodes)}
    return [
        {"stage": "eval_real", **common, "evaluations": len(draws), "seconds": round(real, 1)},
        {"stage": "gap", **common, "evaluations": result["evaluations"], "seconds": round(budget, 1)},
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--stages", action="store_true")
    parser.add_argument("--tasks", nargs="+", default=["reach", "push"])
    parser.add_argument("--spaces", nargs="+", default=["jv", "jt"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.stages:
        for task in args.tasks:
            for space in args.spaces:
                for line in measure_stages(task, space):
                    print(json.dumps(line), flush=True)
        return
    points = (
        [("twin", "reach", "jv")]
        if args.quick
        else [
            (backend, task, space)
            for backend in ("sim", "twin")
            for task in ("reach", "push")
            for space in ("jv", "jp", "jt", "cv", "cp")
        ]
    )
    for backend, task, space in points:
        print(json.dumps(measure(backend, task, space, args.episodes)), flush=True)


if __name__ == "__main__":
    main()
