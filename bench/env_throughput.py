"""Environment throughput: policy steps per second of the batched TorchRL env, for each action space
and task at several N, beside the physics bound measured in the same run (mujoco.rollout of the same
scene with 2 threads, the same substeps, constant controls). Prints one JSON object per line:

    {"task", "action_space", "n_envs", "steps_per_s", "bound_steps_per_s", "fraction_of_bound"}

    python bench/env_throughput.py            # 13 spaces x 2 tasks x N in {1, 16, 64, 256}
    python bench/env_throughput.py --quick    # jv at N=64 on both tasks
"""
from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
import torch
from mujoco import rollout

from pipeline.compose import load_config
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.robot.model import load_scene


def physics_bound(cfg, n_envs: int, seconds: float) -> float:
    """Policy steps/s of bare physics: the scene stepped by mujoco.rollout, constant controls."""
    model = load_scene(cfg.task.name, 1.0 / cfg.sim.physics_hz)
    substeps = round(cfg.sim.physics_hz / cfg.sim.policy_hz)
    data = [mujoco.MjData(model) for _ in range(cfg.sim.n_threads)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data[0].qpos[:7] = [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
    if cfg.task.name == "push":
        data[0].qpos[7:10] = [0.5, 0.0, cfg.task.object_half_size]
    mujoco.mj_forward(model, data[0])
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data[0], state, spec)
    initial = np.tile(state, (n_envs, 1))
    control = np.zeros((n_envs, substeps, model.nu))
    out_state = np.zeros((n_envs, substeps, state.size))
    out_sensor = np.zeros((n_envs, substeps, model.nsensordata))
    models = [model] * n_envs
    with rollout.Rollout(nthread=cfg.sim.n_threads) as pool:
        pool.rollout(models, data, initial, control, state=out_state, sensordata=out_sensor)
        calls, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            pool.rollout(models, data, initial, control, state=out_state, sensordata=out_sensor, nstep=substeps, skip_checks=True)
            initial = np.ascontiguousarray(out_state[:, -1])
            calls += 1
        return calls * n_envs / (time.perf_counter() - start)


def env_rate(cfg, n_envs: int, seconds: float) -> float:
    env = PandaTorchEnv(make_sim_env(cfg, n_envs, seed=0))
    td = env.reset()
    generator = torch.Generator().manual_seed(0)
    shape = env.action_spec.shape
    for _ in range(5):
        td["action"] = torch.rand(shape, generator=generator) * 2 - 1
        _, td = env.step_and_maybe_reset(td)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        td["action"] = torch.rand(shape, generator=generator) * 2 - 1
        _, td = env.step_and_maybe_reset(td)
        steps += 1
    rate = steps * n_envs / (time.perf_counter() - start)
    env.vec_env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="jv at N=64 on both tasks only")
    parser.add_argument("--seconds", type=float, default=1.5, help="measuring time per point")
    args = parser.parse_args()
    spaces = ["jv"] if args.quick else list(ACTION_SPACE_NAMES)
    sizes = [64] if args.quick else [1, 16, 64, 256]
    torch.set_num_threads(1)
    for task in ("reach", "push"):
        for n_envs in sizes:
            bound = physics_bound(load_config([f"task={task}"]), n_envs, args.seconds)
            for space in spaces:
                rate = env_rate(load_config([f"task={task}", f"action_space={space}"]), n_envs, args.seconds)
                print(json.dumps({"task": task, "action_space": space, "n_envs": n_envs, "steps_per_s": round(rate),
                                  "bound_steps_per_s": round(bound), "fraction_of_bound": round(rate / bound, 3)}), flush=True)


if __name__ == "__main__":
    main()
