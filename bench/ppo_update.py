"""How long one PPO minibatch update takes (forward + backward + clip + Adam) for each task's networks,
in fp32 and in bf16 autocast, on the training script's own loss. One JSON line per (task, network,
precision, minibatch size):

    {"task", "network", "precision", "minibatch", "ms_per_update", "threads"}

    python bench/ppo_update.py                          # reach and push, jv and jt networks, 2048
    python bench/ppo_update.py --tasks push --minibatch 2048 4096
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
from tensordict import TensorDict

from pipeline.compose import compose_config
from pipeline.config import validate
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.rl.ppo import autocast, build_agent, cpu_has_fast_bf16


def fake_batch(env: PandaTorchEnv, actor, critic, size: int) -> TensorDict:
    """A minibatch with the fields ClipPPOLoss reads, from the actor itself (values are irrelevant to timing)."""
    obs_dim = env.vec_env.task.obs_dim
    td = TensorDict({"observation": torch.randn(size, obs_dim)}, batch_size=[size])
    with torch.no_grad():
        actor(td)
        critic(td)
    td["advantage"] = torch.randn(size, 1)
    td["value_target"] = torch.randn(size, 1)
    return td


def measure(task: str, space: str, precision: str, size: int, threads: int, repeats: int) -> dict:
    cfg = validate(compose_config([f"task={task}", f"action_space={space}", "tracking=none"]))
    torch.set_num_threads(threads)
    vec_env = make_sim_env(cfg, 2, 0)
    env = PandaTorchEnv(vec_env)
    actor, critic, _, loss_module, _ = build_agent(cfg, env)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=1e-4, eps=1e-5)
    batch = fake_batch(env, actor, critic, size)
    times = []
    for i in range(repeats + 3):  # the first few warm up the kernels
        start = time.perf_counter()
        with autocast(precision):
            losses = loss_module(batch)
        loss = losses["loss_objective"] + losses["loss_critic"]
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(loss_module.parameters(), 1.0)
        optimizer.step()
        if i >= 3:
            times.append(time.perf_counter() - start)
    vec_env.close()
    return {
        "task": task,
        "network": space,
        "precision": precision,
        "minibatch": size,
        "ms_per_update": round(1000 * statistics.median(times), 2),
        "threads": threads,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["reach", "push"])
    parser.add_argument("--spaces", nargs="+", default=["jv", "jt"], help="jt has the two extra 1024-unit layers")
    parser.add_argument("--minibatch", nargs="+", type=int, default=[2048])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    precisions = ["fp32", "bf16"] if cpu_has_fast_bf16() else ["fp32"]
    for task in args.tasks:
        for space in args.spaces:
            for size in args.minibatch:
                for precision in precisions:
                    print(json.dumps(measure(task, space, precision, size, args.threads, args.repeats)), flush=True)


if __name__ == "__main__":
    main()
