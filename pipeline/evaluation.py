"""Run a policy for whole episodes on a PandaVecEnv and record the trajectory table (pipeline/trajectories.py).

Used by the evaluation stages (simulation and real robot), by training's periodic grid evaluation
and by the replay. Protocols:
- reach: a fixed grid of goals spanning the goal box, `episodes` episodes cycling over it;
- push: chained episodes, the object starting where it ended; the object is put back to a fresh
  random start only when it left the allowed area or the policy failed to move it in the episode
  (the paper's reset rule). A box that left the table (`object_lost`) ends its episode at that step
  and counts as having left the area.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pipeline.envs.tasks import EpisodeStart
from pipeline.envs.vec_env import PandaVecEnv
from pipeline.robot.limits import CONSTRAINTS, N_JOINTS
from pipeline.trajectories import OBJECT_QUAT

Policy = Callable[[np.ndarray], np.ndarray]  # observations (N, obs_dim) -> actions (N, k)


class EpisodeAborted(Exception):
    """A backend stopped the episode (a physical robot's reflex, lost connection or failed safety
    check): `reason` in plain words; `rows` the trajectory recorded up to then, the aborted episode's
    rows last, filled in by the evaluation loops as the exception passes them; `episodes` the ids of
    the episodes it cut short."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason
        self.rows: pd.DataFrame | None = None
        self.episodes: list[int] = []

    def prepend(self, tables: list[pd.DataFrame]) -> None:
        """Put the tables recorded before this one's in front of its rows."""
        self.rows = (
            pd.concat([*tables, *([] if self.rows is None else [self.rows])], ignore_index=True)
            if tables
            else self.rows
        )


def deterministic_policy(actor_head: torch.nn.Module) -> Policy:
    """The mean action of a GaussianHead, clipped to [-1, 1]."""

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        loc, _ = actor_head(torch.as_tensor(obs, dtype=torch.float32))
        return loc.clamp(-1.0, 1.0).numpy().astype(np.float64)

    return act


def reach_grid(goal_low, goal_high, points_per_axis) -> np.ndarray:
    """Goals on a regular grid spanning the goal box: (prod(points), 3)."""
    axes = [
        np.linspace(lo, hi, n) if n > 1 else np.array([(lo + hi) / 2])
        for lo, hi, n in zip(goal_low, goal_high, points_per_axis)
    ]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _columns(prefix: str, array: np.ndarray) -> dict[str, np.ndarray]:
    return {f"{prefix}_{i}": array[:, i] for i in range(array.shape[1])}


def _rows(record: dict, episode: np.ndarray, step: int) -> dict[str, np.ndarray]:
    """One policy step of N worlds in the trajectory schema."""
    n = len(episode)
    rows = {"episode": episode.copy(), "step": np.full(n, step)}
    for key in ("a", "target", "feedback", "next_feedback", "q", "dq", "tau"):
        rows |= _columns(key, record[key])
    for key, array in (("ee", record["ee"]), ("goal", record["goal"]), ("obj", record["obj"])):
        if array is not None:
            rows |= {f"{key}_{axis}": array[:, i] for i, axis in enumerate("xyz")}
    if record["obj_quat"] is not None:
        rows |= {column: record["obj_quat"][:, i] for i, column in enumerate(OBJECT_QUAT)}
    rows["reward"], rows["success"] = record["reward"], record["success"]
    rows |= {f"viol_{name}": record["viol"][name] for name in CONSTRAINTS}
    rows["violation"] = np.any([record["viol"][name] for name in CONSTRAINTS], axis=0)
    rows["unstable"] = record["unstable"]
    rows["object_lost"] = record["object_lost"]
    return rows


def _start_columns(start: EpisodeStart, active: np.ndarray) -> dict[str, np.ndarray]:
    """How each episode began (constant over its rows): what a replay needs to start from."""
    n = len(active)
    q = np.zeros((n, N_JOINTS))
    q[active] = start.q
    columns = _columns("start_q", q)
    if start.obj is not None:
        obj = np.zeros((n, 3))
        obj[active] = start.obj
        columns |= {f"start_obj_{axis}": obj[:, i] for i, axis in enumerate("xyz")}
    return columns


def run_episodes(
    env: PandaVecEnv, policy: Policy, start: EpisodeStart, episode_ids: np.ndarray, active: np.ndarray | None = None
) -> pd.DataFrame:
    """One episode in each active world from `start` (rows for the active worlds); the table of
    every policy step. An episode whose object left the table ends at that step (its world steps on,
    unrecorded). Requires an env built with track_constraints=True."""
    active = np.ones(env.n_worlds, bool) if active is None else active
    start_columns = _start_columns(start, active)
    tables = []
    recording = active.copy()
    try:
        obs = env.reset(active, start)
        for step in range(env.episode_steps):
            result = env.step(policy(obs))
            rows = _rows(result.record, np.full(env.n_worlds, -1), step) | start_columns
            rows["episode"][active] = episode_ids
            tables.append(pd.DataFrame({k: v[recording] for k, v in rows.items()}))
            recording &= ~result.record["object_lost"]
            obs = result.obs
            if not recording.any():
                break
    except EpisodeAborted as aborted:
        aborted.episodes = [int(e) for e in episode_ids]
        aborted.prepend(tables)
        raise
    return pd.concat(tables, ignore_index=True)


def load_policy(cfg, run_dir) -> Policy:
    """The deterministic policy of a run's checkpoint."""
    from torchrl.data import Bounded

    from pipeline import checkpoint
    from pipeline.envs.factory import make_action_space, make_task
    from pipeline.rl.networks import make_agent
    from pipeline.rl.ppo import network_sizes

    torch.set_num_threads(1)  # batches of a few dozen observations: one thread is fastest, and never stalls
    from pipeline.errors import UserError

    path = Path(run_dir) / "checkpoint.pt"
    state = checkpoint.load(path)  # UserError when missing or unreadable
    dim = make_action_space(cfg).dim
    actor, _, _ = make_agent(
        make_task(cfg).obs_dim, dim, network_sizes(cfg), cfg.task.ppo.init_log_std, Bounded(-1.0, 1.0, (dim,))
    )
    try:
        actor.load_state_dict(state["actor"])
    except RuntimeError as error:  # other layer sizes: another task, action space or task.network
        raise UserError(
            f"checkpoint {path} holds a policy of another setup than task={cfg.task.name} "
            f"action_space={cfg.action_space.name} task.network={list(cfg.task.network)} "
            f"(its layers do not fit); evaluate it with the overrides it was trained with"
        ) from error
    return deterministic_policy(actor.module[0].module)


def evaluate(cfg, env: PandaVecEnv, policy: Policy) -> pd.DataFrame:
    """The paper's evaluation protocol for cfg's task on env (simulation or real robot)."""
    if cfg.task.name == "reach":
        goals = reach_grid(cfg.task.goal_low, cfg.task.goal_high, cfg.task.eval_grid)
        return evaluate_reach(env, policy, goals, cfg.eval.episodes)
    return evaluate_push(env, policy, cfg.eval.episodes)


def evaluate_reach(env: PandaVecEnv, policy: Policy, goals: np.ndarray, episodes: int) -> pd.DataFrame:
    """`episodes` episodes cycling over the goal grid, env.n_worlds at a time."""
    goal_sequence = goals[np.arange(episodes) % len(goals)]
    tables = []
    for first in range(0, episodes, env.n_worlds):
        ids = np.arange(first, min(first + env.n_worlds, episodes))
        active = np.zeros(env.n_worlds, bool)
        active[: len(ids)] = True
        start = env.task.sample_start(env.rng, len(ids), goal=goal_sequence[ids])
        try:
            tables.append(run_episodes(env, policy, start, ids, active))
        except EpisodeAborted as aborted:
            aborted.prepend(tables)
            raise
    return pd.concat(tables, ignore_index=True)


def evaluate_push(env: PandaVecEnv, policy: Policy, episodes: int) -> pd.DataFrame:
    """Chained push episodes in each world: the object starts where the last episode left it, and is
    reset only when it left the goal area (by more than the task's area_margin, task.max_eval_distance)
    or did not move in the episode (Push.next_objects)."""
    task = env.task
    n = env.n_worlds
    objects = task.sample_object(env.rng, n)
    tables, next_id = [], 0
    while next_id < episodes:
        count = min(n, episodes - next_id)
        active = np.zeros(n, bool)
        active[:count] = True
        start = task.sample_start(env.rng, count, obj=objects[:count])
        try:
            table = run_episodes(env, policy, start, np.arange(next_id, next_id + count), active)
        except EpisodeAborted as aborted:
            aborted.prepend(tables)
            raise
        tables.append(table)
        final = table.loc[table.groupby("episode")["step"].idxmax()].sort_values("episode")
        end = final[["obj_x", "obj_y", "obj_z"]].to_numpy()
        objects[:count] = task.next_objects(env.rng, objects[:count], end, final["object_lost"].to_numpy(bool))
        next_id += count
    return pd.concat(tables, ignore_index=True)


def final_success(env: PandaVecEnv, policy: Policy, start: EpisodeStart) -> np.ndarray:
    """Success of one episode from `start` in every world, without recording the trajectory."""
    obs = env.reset(None, start)
    for _ in range(env.episode_steps):
        result = env.step(policy(obs))
        obs = result.obs
    return result.success.copy()
