"""Environment throughput: policy steps per second of the batched TorchRL env, for each action space
and task at several N, beside the physics bound (mujoco.rollout of the same scene with 2 threads, the
same substeps, constant controls). Prints one JSON object per line:

    {"task", "action_space", "n_envs", "steps_per_s", "bound_steps_per_s", "fraction_of_bound"}

    python bench/env_throughput.py            # 13 spaces x 2 tasks x N in {1, 16, 64, 256, 1024}
    python bench/env_throughput.py --quick    # jv at N=64 on both tasks
    python bench/env_throughput.py --spaces mi_delta_cp --sizes 256 --repeat 5   # how much a point varies

The env and its bound are timed in alternating segments of 0.3 s, so that both see the
same machine: on a shared 2-core VM a rate drifts by 30% within seconds, while their ratio holds;
fraction_of_bound is the median of the segment pairs' ratios.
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

BURST = 10  # policy steps of the untimed warm-up that sizes the segments


class PhysicsBound:
    """Bare physics: the scene stepped by mujoco.rollout, the same substeps, constant controls."""

    def __init__(self, cfg, n_envs: int):
        self.model = load_scene(cfg.task.name, 1.0 / cfg.sim.physics_hz)
        self.substeps = round(cfg.sim.physics_hz / cfg.sim.policy_hz)
        self.n_envs = n_envs
        self.data = [mujoco.MjData(self.model) for _ in range(cfg.sim.n_threads)]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.data[0].qpos[:7] = [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
        if cfg.task.name == "push":
            self.data[0].qpos[7:10] = [0.5, 0.0, cfg.task.object_half_size]
        mujoco.mj_forward(self.model, self.data[0])
        state = np.zeros(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data[0], state, spec)
        self.state = np.tile(state, (n_envs, 1))
        self.control = np.zeros((n_envs, self.substeps, self.model.nu))
        self.out_state = np.zeros((n_envs, self.substeps, state.size))
        self.out_sensor = np.zeros((n_envs, self.substeps, self.model.nsensordata))
        self.models = [self.model] * n_envs
        self.pool = rollout.Rollout(nthread=cfg.sim.n_threads)

    def run(self, steps: int) -> None:
        for _ in range(steps):
            self.pool.rollout(self.models, self.data, self.state, self.control, state=self.out_state,
                              sensordata=self.out_sensor, nstep=self.substeps, skip_checks=True)
            self.state = np.ascontiguousarray(self.out_state[:, -1])

    def close(self) -> None:
        self.pool.close()


class RandomActions:
    """The TorchRL env stepped with uniform random actions (step_and_maybe_reset, as a collector does)."""

    def __init__(self, cfg, n_envs: int):
        self.env = PandaTorchEnv(make_sim_env(cfg, n_envs, seed=0))
        self.td = self.env.reset()
        self.generator = torch.Generator().manual_seed(0)

    def run(self, steps: int) -> None:
        for _ in range(steps):
            self.td["action"] = torch.rand(self.env.action_spec.shape, generator=self.generator) * 2 - 1
            _, self.td = self.env.step_and_maybe_reset(self.td)

    def close(self) -> None:
        self.env.vec_env.close()


def interleaved_rates(a, b, n_envs: int, seconds: float, segment: float = 0.3) -> tuple[float, float, float]:
    """Steps/s of a and b (objects with run(steps)) over alternating segments of about `segment` seconds
    each, `seconds` in all, and the median over the segment pairs of a's rate over b's. Segments that
    long keep the bound's threads and caches as warm as one continuous run does (bursts of 50 steps cost
    it 15%); the order alternates (a b, b a, ...) so neither always runs right after the other; a first,
    untimed pair sizes the segments; the median ignores a pair that another tenant of the machine
    disturbed. The totals (first two values) and the median ratio need not divide exactly."""
    chunk = []
    for runner in (a, b):  # warm up and size the segments
        start = time.perf_counter()
        runner.run(BURST)
        chunk.append(max(BURST, int(BURST * segment / (time.perf_counter() - start))))
    elapsed, steps, ratios = [0.0, 0.0], [0, 0], []
    while sum(elapsed) < seconds or len(ratios) < 3:
        rates = [0.0, 0.0]
        for i in ((0, 1) if len(ratios) % 2 == 0 else (1, 0)):
            start = time.perf_counter()
            (a, b)[i].run(chunk[i])
            took = time.perf_counter() - start
            elapsed[i] += took
            steps[i] += chunk[i]
            rates[i] = chunk[i] / took
            chunk[i] = max(BURST, int(chunk[i] * segment / took))
        ratios.append(rates[0] / rates[1])
    return steps[0] * n_envs / elapsed[0], steps[1] * n_envs / elapsed[1], float(np.median(ratios))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="jv at N=64 on both tasks only")
    parser.add_argument("--seconds", type=float, default=4.0, help="measuring time per point (env and bound together)")
    parser.add_argument("--spaces", nargs="+", choices=ACTION_SPACE_NAMES, help="only these action spaces")
    parser.add_argument("--sizes", nargs="+", type=int, help="only these N")
    parser.add_argument("--repeat", type=int, default=1, help="measure each point this many times (adds a 'repeat' key)")
    args = parser.parse_args()
    spaces = ["jv"] if args.quick else (args.spaces or list(ACTION_SPACE_NAMES))
    sizes = [64] if args.quick else (args.sizes or [1, 16, 64, 256, 1024])
    torch.set_num_threads(1)
    for task in ("reach", "push"):
        for n_envs in sizes:
            bound = PhysicsBound(load_config([f"task={task}"]), n_envs)
            for space in spaces:
                env = RandomActions(load_config([f"task={task}", f"action_space={space}"]), n_envs)
                for repeat in range(args.repeat):
                    rate, bound_rate, fraction = interleaved_rates(env, bound, n_envs, args.seconds)
                    row = {"task": task, "action_space": space, "n_envs": n_envs, "steps_per_s": round(rate),
                           "bound_steps_per_s": round(bound_rate), "fraction_of_bound": round(fraction, 3)}
                    print(json.dumps(row | ({"repeat": repeat} if args.repeat > 1 else {})), flush=True)
                env.close()
            bound.close()


if __name__ == "__main__":
    main()
