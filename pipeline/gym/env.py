"""The study's environments as Gymnasium environments: one world (`PandaEnv`) and N worlds in one
batched `VectorEnv` (`PandaVectorEnv`), for any RL library.

Both are thin layers over the pipeline's own `PandaVecEnv`, built from the pipeline's config, so the
observations, rewards, success and episode ends are exactly those that training and evaluation use.
As in the TorchRL env (envs/torchrl_env.py): a box lost off the table terminates an episode, the time
limit and a world whose physics blew up truncate it (the last state's value is bootstrapped).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pipeline.compose import load_config
from pipeline.config import Config
from pipeline.envs.single import ConstraintFlags, RewardTerms
from pipeline.envs.tasks import WorldState
from pipeline.envs.vec_env import OBSERVATION_BOUND, PandaVecEnv
from pipeline.robot.limits import CONSTRAINTS

BACKENDS = ("sim", "twin")
VIOLATION_KEYS = tuple(f"viol_{name}" for name in CONSTRAINTS)


def env_config(
    task: str = "reach",
    action_space: str = "jv",
    dr: str | bool | None = None,
    seed: int | None = None,
    overrides: Sequence[str] = (),
    single: bool = False,
) -> Config:
    """The pipeline's validated config for these options; `overrides` are the command line's
    (`task.episode_steps=60`, `action_space.velocity_fraction=0.3`, `sim=...`), applied last. A single
    world steps its physics on one thread (there is nothing to split) unless an override says otherwise."""
    options = [f"task={task}", f"action_space={action_space}"]
    if dr is not None:
        options.append(f"dr={'box' if dr is True else 'none' if dr is False else dr}")
    if seed is not None:
        options.append(f"seed={int(seed)}")
    return load_config(options + (["sim.n_threads=1"] if single else []) + list(overrides))


def make_vec_env(cfg: Config, n_worlds: int, backend: str = "sim", constraints: bool = True) -> PandaVecEnv:
    """The pipeline's batched env for cfg on the training simulation or the twin (the "real" robot)."""
    from pipeline.envs.factory import make_sim_env, make_twin_env

    if backend == "sim":
        return make_sim_env(cfg, n_worlds, cfg.seed, track_constraints=constraints)
    if backend == "twin":
        return make_twin_env(cfg, n_worlds, cfg.seed, track_constraints=constraints)
    raise ValueError(f"backend={backend!r} is unknown; valid: {', '.join(BACKENDS)}")


def _spaces(vec: PandaVecEnv) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    # The env replaces any observation beyond OBSERVATION_BOUND (a blown-up world) by the last finite one.
    obs = gym.spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (vec.task.obs_dim,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (vec.action_space.dim,), np.float32)
    return obs, act


def _step_info(vec: PandaVecEnv, result) -> dict[str, np.ndarray]:
    """Per-world info arrays of one step: success, the task's distances, the constraint flags (when
    tracked), whether the physics blew up or the box was lost, and each reward term."""
    record = result.record
    info = {"success": result.success, "unstable": result.unstable, "object_lost": result.object_lost}
    if "viol" in record:
        world = WorldState(record["q"], record["dq"], record["ee"], record["goal"], record["obj"])
        info |= _distances(vec, world, result.distance)
        flags = record["viol"]
        info["violation"] = np.logical_or.reduce([flags[name] for name in CONSTRAINTS])
        info |= {key: flags[name] for key, name in zip(VIOLATION_KEYS, CONSTRAINTS)}
    else:
        info |= _distances(vec, vec._world(vec.fb))
    info |= {f"reward_{name}": value for name, value in result.reward_terms.items()}
    return info


def _distances(vec: PandaVecEnv, world: WorldState, distance: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The distance success is judged on (reach: end effector to goal; push: box to goal; `distance` where
    the step computed it) and, on push, the end effector's distance to the box."""
    out = {"distance": vec.task.task_distance(world) if distance is None else distance}
    if vec.task.has_object:
        out["ee_object_distance"] = np.linalg.norm(world.ee - world.obj, axis=-1)
    return out


def _reseed(vec: PandaVecEnv, seed: int) -> None:
    """reset(seed=...): the episodes' starts, and on the twin its sensor noise and its 16/17-tick clock
    (pipeline/real/twin.py), so that a seeded reset starts the same episode every time."""
    vec.seed(int(seed))
    backend = vec.backend
    if hasattr(backend, "noise") and hasattr(backend, "_policy_steps"):
        backend.noise, backend._policy_steps = np.random.default_rng(int(seed)), 0


def _reset_info(vec: PandaVecEnv) -> dict[str, np.ndarray]:
    return {"success": vec.task.success(vec._world(vec.fb))} | _distances(vec, vec._world(vec.fb))


class PandaEnv(gym.Env):
    """One world of (task, action space) on the training simulation or the twin.

    Options as the pipeline's config: `task`, `action_space` (one of the 13), `dr` (a conf/dr group,
    or True/False), `seed` (the config's seed: the episodes' starts until reset(seed=...) reseeds),
    `overrides` (any command-line override), `backend` ("sim" or "twin"), `constraints` (False leaves
    the constraint flags out of `info`, for speed), or a ready `config`.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        task: str = "reach",
        action_space: str = "jv",
        dr: str | bool | None = None,
        seed: int | None = None,
        overrides: Sequence[str] = (),
        backend: str = "sim",
        constraints: bool = True,
        config: Config | None = None,
    ):
        self.config = config if config is not None else env_config(task, action_space, dr, seed, overrides, single=True)
        self.vec = make_vec_env(self.config, 1, backend, constraints)
        # Bit-identical to the batched functions for one world, faster (tests/unit/test_single_world.py).
        self.vec.constraint_violations = self._constraint_flags = ConstraintFlags()
        self.vec.reward_terms_and_sum = RewardTerms(self.vec.task).reward_terms_and_sum
        self.observation_space, self.action_space = _spaces(self.vec)
        self._dim = self.vec.action_space.dim
        self._reward_keys = tuple("reward_" + name for name in self.vec.task.reward_names)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """options: {"goal": (3,)} fixes the episode's goal, {"object": (3,)} push's box position (else
        the task samples them, as in training)."""
        super().reset(seed=seed)
        if seed is not None:
            _reseed(self.vec, seed)
        start = None
        if options and ("goal" in options or "object" in options):
            fixed = {"goal": np.asarray(options["goal"], float).reshape(1, 3)} if "goal" in options else {}
            if "object" in options:
                if not self.vec.task.has_object:
                    raise ValueError(f"options['object'] needs the push task, this env's is {self.vec.task.name}")
                fixed["obj"] = np.asarray(options["object"], float).reshape(1, 3)
            start = self.vec.task.sample_start(self.vec.rng, 1, **fixed)
        obs = self.vec.reset(None, start)
        return obs[0].astype(np.float32), {key: value[0] for key, value in _reset_info(self.vec).items()}

    def step(self, action):
        vec = self.vec
        result = vec.step(np.asarray(action, dtype=np.float64).reshape(1, self._dim))
        terminated = bool(result.object_lost[0])
        # _step_info's keys for one world, as Python scalars (built directly: this is per-step cost).
        info = {"success": bool(result.success[0]), "unstable": bool(result.unstable[0]), "object_lost": terminated}
        record = result.record
        if "viol" in record:
            flags = self._constraint_flags.as_bools(record["viol"])
            info["violation"] = any(flags)
            info.update(zip(VIOLATION_KEYS, flags))
            info["distance"] = float(result.distance[0])
            ee, obj = record["ee"], record["obj"]
        else:
            world = vec._world(vec.fb)
            info["distance"] = float(vec.task.task_distance(world)[0])
            ee, obj = world.ee, world.obj
        if vec.task.has_object:
            info["ee_object_distance"] = float(np.linalg.norm(ee[0] - obj[0]))
        info.update(zip(self._reward_keys, map(np.ndarray.item, result.reward_terms.values())))
        return (
            result.obs[0].astype(np.float32),
            float(result.reward[0]),
            terminated,
            bool(result.done[0]) and not terminated,
            info,
        )

    def close(self):
        if self.vec is not None:
            self.vec.close()
            self.vec = None


class PandaVectorEnv(VectorEnv):
    """N worlds as one Gymnasium `VectorEnv` over one batched `PandaVecEnv`: one physics call steps
    them all. Autoreset as Gymnasium 1.x defines it (`autoreset_mode`): NEXT_STEP (the default, as
    SyncVectorEnv), SAME_STEP (`final_obs`, `final_info` in info) or DISABLED (reset with
    options={"reset_mask": mask}). Other options as `PandaEnv`; `seed` in reset() reseeds all worlds."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 64,
        task: str = "reach",
        action_space: str = "jv",
        dr: str | bool | None = None,
        seed: int | None = None,
        overrides: Sequence[str] = (),
        backend: str = "sim",
        constraints: bool = True,
        config: Config | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ):
        self.config = config if config is not None else env_config(task, action_space, dr, seed, overrides)
        self.vec = make_vec_env(self.config, int(num_envs), backend, constraints)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.vec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = dict(self.metadata, autoreset_mode=self.autoreset_mode)
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed={seed!r}: the worlds share one random stream, give one int (or None)")
        super().reset(seed=seed)
        if seed is not None:
            _reseed(self.vec, seed)
        mask = None if not options or "reset_mask" not in options else np.asarray(options["reset_mask"], bool)
        if mask is not None and mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}")
        self.vec.reset(mask)
        self._autoreset[mask if mask is not None else slice(None)] = False
        return self.vec.obs.astype(np.float32), _with_masks(_reset_info(self.vec))

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        result = self.vec.step(actions)
        obs, reward = result.obs, result.reward.copy()
        terminated = result.object_lost.copy()
        truncated = result.done & ~terminated
        info = _step_info(self.vec, result)
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset.any():
            # The worlds whose episode ended in the last step start anew instead; this step's action and
            # physics in them are discarded (they stepped with the others in one batched call).
            again = self._autoreset
            obs = np.where(again[:, None], self.vec.reset(again), obs)  # the others keep this step's observation
            reward[again], terminated[again], truncated[again] = 0.0, False, False
            fresh = _reset_info(self.vec)
            for key, value in info.items():
                value = value.copy()
                value[again] = fresh[key][again] if key in fresh else False
                info[key] = value
            ended = terminated | truncated
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final_obs = obs.astype(np.float32)
            final_info = _with_masks({key: value.copy() for key, value in info.items()})
            obs = np.where(ended[:, None], self.vec.reset(ended), obs)
            info |= {
                "final_obs": final_obs,
                "_final_obs": ended.copy(),
                "final_info": final_info,
                "_final_info": ended.copy(),
            }
        self._autoreset = (
            ended.copy() if self.autoreset_mode != AutoresetMode.SAME_STEP else np.zeros(self.num_envs, bool)
        )
        return obs.astype(np.float32), reward, terminated, truncated, _with_masks(info)

    def close_extras(self, **kwargs):
        if self.vec is not None:
            self.vec.close()
            self.vec = None


def _with_masks(info: dict) -> dict:
    """Gymnasium's vector info layout: each key's array beside `_key`, which worlds it holds (all)."""
    out = {}
    for key, value in info.items():
        out[key] = value
        if not key.startswith("_") and f"_{key}" not in info:
            out[f"_{key}"] = np.ones(len(value) if not isinstance(value, dict) else _length(value), bool)
    return out


def _length(info: dict) -> int:
    return next(len(v) for k, v in info.items() if not k.startswith("_"))
