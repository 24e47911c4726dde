"""How long one PPO minibatch update takes (forward + backward + clip + Adam) for each task's networks,
in fp32 and in bf16 autocast, on the training script's own loss. One JSON line per (task, network,
precision, minibatch size, optimizer, compile):

    {"task", "network", "precision", "minibatch", "optimizer", "compiled", "ms_per_update", "ms_optimizer",
     "threads", "bf16_units"}

    python bench/ppo_update.py                          # reach and push, jv and jt networks, 2048
    python bench/ppo_update.py --tasks push --minibatch 2048 4096
    python bench/ppo_update.py --tasks push --spaces jv --optimizer plain fused --compile off on
    python bench/ppo_update.py --tasks push --spaces jv --threads 1 --profile

--profile adds "ops": the share of the update's CPU time each of its costliest operators takes
(torch.profiler, self time: aten::mm and aten::addmm the matrix products, aten::tanh the activation).
optimizer: Adam's plain loop over the parameters or its fused kernel (the training's); compiled: the
actor's and critic's MLPs through torch.compile. At --threads 1 timed in the process's CPU seconds
(wall time on an idle machine, and steadier beside other work), else in wall seconds.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time

import torch
from tensordict import TensorDict

from pipeline.compose import compose_config
from pipeline.config import validate
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.rl.ppo import autocast, build_agent, cpu_bf16_units, cpu_has_fast_bf16, make_optimizer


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


def measure(
    task: str,
    space: str,
    precision: str,
    size: int,
    threads: int,
    repeats: int,
    optimizer: str,
    compiled: bool,
    profile: bool = False,
) -> dict:
    clock = time.process_time if threads == 1 else time.perf_counter  # CPU time sums over threads
    cfg = validate(compose_config([f"task={task}", f"action_space={space}", "tracking=none"]))
    torch.set_num_threads(threads)
    vec_env = make_sim_env(cfg, 2, 0)
    env = PandaTorchEnv(vec_env)
    actor, critic, _, loss_module, _ = build_agent(cfg, env)
    if compiled:
        for head in (actor.module[0].module, critic.module):
            head.body.compile()  # in place: the loss keeps the parameters it was built with
    adam = make_optimizer(loss_module, 1e-4, fused=optimizer == "fused")
    batch = fake_batch(env, actor, critic, size)
    times, adam_times = [], []

    def update() -> float:
        with autocast(precision):
            losses = loss_module(batch)
        loss = losses["loss_objective"] + losses["loss_critic"]
        adam.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(loss_module.parameters(), 1.0)
        stepped = clock()
        adam.step()
        return stepped

    for i in range(repeats + 3):  # the first few warm up the kernels
        start = clock()
        stepped = update()
        if i >= 3:
            times.append(clock() - start)
            adam_times.append(clock() - stepped)
    ops = None
    if profile:
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            for _ in range(repeats):
                update()
        events = prof.key_averages()
        total = sum(e.self_cpu_time_total for e in events)
        costliest = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[:6]
        ops = {e.key: round(e.self_cpu_time_total / total, 3) for e in costliest}
    vec_env.close()
    row = {
        "task": task,
        "network": space,
        "precision": precision,
        "minibatch": size,
        "optimizer": optimizer,
        "compiled": compiled,
        "ms_per_update": round(1000 * statistics.median(times), 2),
        "ms_optimizer": round(1000 * statistics.median(adam_times), 2),  # of which Adam's step
        "threads": threads,
        "bf16_units": cpu_bf16_units(),  # amx_bf16 and/or avx512_bf16: bf16's gain differs between them
    }
    if ops is not None:
        row["ops"] = ops
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["reach", "push"])
    parser.add_argument("--spaces", nargs="+", default=["jv", "jt"], help="jt has the two extra 1024-unit layers")
    parser.add_argument("--minibatch", nargs="+", type=int, default=[2048])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--optimizer", nargs="+", choices=["plain", "fused"], default=["fused"])
    parser.add_argument("--compile", nargs="+", choices=["off", "on"], default=["off"])
    parser.add_argument("--profile", action="store_true", help="add each costliest operator's share of the time")
    args = parser.parse_args()
    precisions = ["fp32", "bf16"] if cpu_has_fast_bf16() else ["fp32"]
    for task in args.tasks:
        for space in args.spaces:
            for size, precision, optimizer, compiled in itertools.product(
                args.minibatch, precisions, args.optimizer, args.compile
            ):
                row = measure(
                    task, space, precision, size, args.threads, args.repeats, optimizer, compiled == "on", args.profile
                )
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
