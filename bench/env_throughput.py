"""Environment throughput: policy steps per second of the batched TorchRL env, for each action space
and task at several N, beside the physics bound (mujoco.rollout of the same scene with 2 threads, the
same substeps, constant controls). Prints one JSON object per line:

    {"task", "action_space", "n_envs", "steps_per_s", "bound_steps_per_s", "fraction_of_bound",
     "batch_bound_steps_per_s", "fraction_of_batch_bound"}

The env steps its physics with mujoco.batch.Batch, which runs this scene faster than mujoco.rollout;
the second bound is that engine's bare rate (same scene, threads, substeps and recorded fields, constant
controls, one shared model), so fraction_of_batch_bound says what the env adds to the bare physics of
the resting scene: its own work, and whatever more a moving, resetting arm costs the physics.

    python bench/env_throughput.py            # 13 spaces x 2 tasks x N in {1, 16, 64, 256, 1024}
    python bench/env_throughput.py --quick    # jv at N=64 on both tasks
    python bench/env_throughput.py --spaces mi_delta_cp --sizes 256 --repeat 5   # how much a point varies
    python bench/env_throughput.py --gym --tasks reach --spaces jv   # one Gymnasium env (gymnasium.make), N=1

With --gym the env is the single Gymnasium env of pipeline/gym (one world, the info dict with its
constraint flags and distances, reset outside nothing: as a user's loop steps it), rows with "env": "gymnasium"
and "steps_only_per_s": the same steps with the resets' time left out, as ../shared/peers/peer_throughput.py
times its peers' steps_per_s (compare like with like).

The env and its bounds are timed in alternating segments of 0.3 s, so that all see the
same machine: on a shared 2-core VM a rate drifts by 30% within seconds, while their ratio holds;
a fraction is the median over rounds of the env's segment rate over the bound's.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
import torch
from mujoco import rollout
from mujoco.batch import Batch

from pipeline.compose import load_config
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.robot.model import load_scene

BURST = 10  # policy steps of the untimed warm-up that sizes the segments


def _resting_scene(cfg) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The task's scene with the arm at q_def (and the box on the table), forwarded."""
    model = load_scene(cfg.task.name, 1.0 / cfg.sim.physics_hz)
    data = mujoco.MjData(model)
    data.qpos[:7] = [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
    if cfg.task.name == "push":
        data.qpos[7:10] = [0.5, 0.0, cfg.task.object_half_size]
    mujoco.mj_forward(model, data)
    return model, data


class PhysicsBound:
    """Bare physics, the issue's bound: the scene stepped by mujoco.rollout, the same substeps, constant controls."""

    def __init__(self, cfg, n_envs: int):
        self.model, data = _resting_scene(cfg)
        self.substeps = round(cfg.sim.physics_hz / cfg.sim.policy_hz)
        self.data = [data] + [mujoco.MjData(self.model) for _ in range(cfg.sim.n_threads - 1)]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.zeros(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, data, state, spec)
        self.state = np.tile(state, (n_envs, 1))
        self.control = np.zeros((n_envs, self.substeps, self.model.nu))
        self.out_state = np.zeros((n_envs, self.substeps, state.size))
        self.out_sensor = np.zeros((n_envs, self.substeps, self.model.nsensordata))
        self.models = [self.model] * n_envs
        self.pool = rollout.Rollout(nthread=cfg.sim.n_threads)

    def run(self, steps: int) -> None:
        for _ in range(steps):
            self.pool.rollout(
                self.models,
                self.data,
                self.state,
                self.control,
                state=self.out_state,
                sensordata=self.out_sensor,
                nstep=self.substeps,
                skip_checks=True,
            )
            self.state = np.ascontiguousarray(self.out_state[:, -1])

    def close(self) -> None:
        self.pool.close()


class BatchBound:
    """Bare physics on the env's engine: mujoco.batch.Batch of the scene, the same substeps, threads and
    recorded fields as the env's backend, constant controls."""

    def __init__(self, cfg, n_envs: int):
        model, data = _resting_scene(cfg)
        self.substeps = round(cfg.sim.physics_hz / cfg.sim.policy_hz)
        self.batch = Batch(model, n_envs, nthread=max(1, cfg.sim.n_threads))  # as the env backend
        self.batch.bind("qpos")[:] = data.qpos
        self.control = np.zeros((n_envs, self.substeps, model.nu))
        self.records = None

    def run(self, steps: int) -> None:
        for _ in range(steps):
            self.records = self.batch.rollout(
                self.substeps, self.control, record=("qpos", "qvel", "sensordata"), out=self.records
            )

    def close(self) -> None:
        self.batch = None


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


class GymnasiumSingle:
    """One Gymnasium env (gymnasium.make, one world) stepped with uniform random actions, reset when an
    episode ends, as a user's loop does."""

    def __init__(self, task: str, space: str):
        import gymnasium

        import pipeline.gym  # noqa: F401  (registers the ids)

        self.env = gymnasium.make(f"ActionSpaceStudy/Panda{task.capitalize()}-v0", action_space=space)
        self.env.reset(seed=0)
        self.actions = (
            np.random.default_rng(0).uniform(-1, 1, (4096, self.env.action_space.shape[0])).astype(np.float32)
        )
        self.i = 0
        # Its own clock of what run() did: all of it, and the resets in it (which ../shared/peers'
        # benchmark keeps out of its steps_per_s: steps_only_per_s below is that rate).
        self.steps, self.seconds, self.reset_seconds = 0, 0.0, 0.0

    def run(self, steps: int) -> None:
        env, actions = self.env, self.actions
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[self.i % len(actions)])
            self.i += 1
            if terminated or truncated:
                reset_start = time.perf_counter()
                env.reset()
                self.reset_seconds += time.perf_counter() - reset_start
        self.seconds += time.perf_counter() - start
        self.steps += steps

    def steps_only_per_s(self) -> float:
        """Steps per second with the resets' time left out, as the peers' benchmark times a step."""
        return self.steps / (self.seconds - self.reset_seconds)

    def close(self) -> None:
        self.env.close()


def interleaved_rates(runners, n_envs: int, seconds: float, segment: float = 0.3) -> tuple[list[float], list[float]]:
    """Steps/s of each runner (objects with run(steps)) over alternating segments of about `segment`
    seconds each, `seconds` in all, and for each runner after the first the median over the rounds of
    the first one's rate over its rate. Segments that long keep the physics threads and caches as warm
    as one continuous run does (bursts of 50 steps cost a bound 15%); the order alternates (forward,
    backward, ...) so that no runner always follows the same one; a first, untimed round sizes the
    segments; the median ignores a round that another tenant of the machine disturbed. The totals and
    the median ratios need not divide exactly."""
    chunk = []
    for runner in runners:  # warm up and size the segments
        start = time.perf_counter()
        runner.run(BURST)
        chunk.append(max(BURST, int(BURST * segment / (time.perf_counter() - start))))
    k = len(runners)
    elapsed, steps, ratios = [0.0] * k, [0] * k, []
    while sum(elapsed) < seconds or len(ratios) < 3:
        rates = [0.0] * k
        for i in range(k) if len(ratios) % 2 == 0 else reversed(range(k)):
            start = time.perf_counter()
            runners[i].run(chunk[i])
            took = time.perf_counter() - start
            elapsed[i] += took
            steps[i] += chunk[i]
            rates[i] = chunk[i] / took
            chunk[i] = max(BURST, int(chunk[i] * segment / took))
        ratios.append([rates[0] / rate for rate in rates[1:]])
    totals = [s * n_envs / e for s, e in zip(steps, elapsed)]
    return totals, [float(x) for x in np.median(np.array(ratios), axis=0)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="jv at N=64 on both tasks only")
    parser.add_argument("--seconds", type=float, default=6.0, help="measuring time per point (env and bounds together)")
    parser.add_argument("--spaces", nargs="+", choices=ACTION_SPACE_NAMES, help="only these action spaces")
    parser.add_argument("--sizes", nargs="+", type=int, help="only these N")
    parser.add_argument(
        "--repeat", type=int, default=1, help="measure each point this many times (adds a 'repeat' key)"
    )
    parser.add_argument("--gym", action="store_true", help="the single Gymnasium env (N=1) instead of the TorchRL env")
    parser.add_argument("--tasks", nargs="+", choices=("reach", "push"), default=("reach", "push"))
    args = parser.parse_args()
    spaces = ["jv"] if args.quick else (args.spaces or list(ACTION_SPACE_NAMES))
    sizes = [1] if args.gym else [64] if args.quick else (args.sizes or [1, 16, 64, 256, 1024])
    torch.set_num_threads(1)
    for task in args.tasks:
        for n_envs in sizes:
            task_cfg = load_config([f"task={task}"])
            bound, batch_bound = PhysicsBound(task_cfg, n_envs), BatchBound(task_cfg, n_envs)
            for space in spaces:
                env = (
                    GymnasiumSingle(task, space)
                    if args.gym
                    else RandomActions(load_config([f"task={task}", f"action_space={space}"]), n_envs)
                )
                for repeat in range(args.repeat):
                    (rate, bound_rate, batch_rate), (fraction, batch_fraction) = interleaved_rates(
                        [env, bound, batch_bound], n_envs, args.seconds
                    )
                    row = {
                        "task": task,
                        "action_space": space,
                        "n_envs": n_envs,
                        "steps_per_s": round(rate),
                        "bound_steps_per_s": round(bound_rate),
                        "fraction_of_bound": round(fraction, 3),
                        "batch_bound_steps_per_s": round(batch_rate),
                        "fraction_of_batch_bound": round(batch_fraction, 3),
                    }
                    if args.gym:
                        row |= {"env": "gymnasium", "steps_only_per_s": round(env.steps_only_per_s())}
                    print(json.dumps(row | ({"repeat": repeat} if args.repeat > 1 else {})), flush=True)
                env.close()
            bound.close(), batch_bound.close()


if __name__ == "__main__":
    main()
