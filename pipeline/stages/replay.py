"""Stage `replay`: the actions recorded on the real robot, replayed open-loop in the training
simulation from the same initial states -> replay.parquet (OTE compares it with eval_real.parquet).

Works on the twin's output and on a `log` file alike: it needs only the trajectory table. The
replay simulation uses the scene's nominal box (no domain randomisation): OTE measures the gap of
the robot's dynamics and control, not of one random draw of the box.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import Config
from pipeline.envs.factory import make_sim_env
from pipeline.envs.tasks import EpisodeStart
from pipeline.evaluation import run_episodes
from pipeline.robot.limits import N_JOINTS
from pipeline.trajectories import read_trajectories, write_trajectories

INPUT, OUTPUT = "eval_real.parquet", "replay.parquet"


def replay(cfg: Config, real: pd.DataFrame) -> pd.DataFrame:
    """Open-loop replay of every episode of `real` in the training simulation."""
    nominal = dataclasses.replace(cfg, dr=dataclasses.replace(cfg.dr, enabled=False))
    episodes = np.sort(real["episode"].unique())
    n_worlds = max(1, min(cfg.eval.n_envs, len(episodes)))
    env = make_sim_env(nominal, n_worlds, seed=cfg.seed + 4, track_constraints=True)
    actions = [c for c in real.columns if c.startswith("a_")]
    tables = []
    for first in range(0, len(episodes), n_worlds):
        ids = episodes[first : first + n_worlds]
        rows = real[real["episode"].isin(ids)].sort_values(["episode", "step"])
        heads = rows.groupby("episode").head(1).set_index("episode").loc[ids]
        start = EpisodeStart(
            heads[[f"start_q_{j}" for j in range(N_JOINTS)]].to_numpy(),
            heads[["goal_x", "goal_y", "goal_z"]].to_numpy(),
            heads[["start_obj_x", "start_obj_y", "start_obj_z"]].to_numpy() if "start_obj_x" in heads else None,
        )
        steps = rows["step"].max() + 1
        recorded = np.zeros((n_worlds, steps, len(actions)))
        for i, episode in enumerate(ids):
            episode_rows = rows[rows["episode"] == episode]
            recorded[i, episode_rows["step"].to_numpy()] = episode_rows[actions].to_numpy()
        active = np.zeros(n_worlds, bool)
        active[: len(ids)] = True
        clock = iter(range(steps))

        def open_loop(_obs):
            return recorded[:, next(clock)]

        env.episode_steps = steps
        tables.append(run_episodes(env, open_loop, start, ids, active))
    env.close()
    return pd.concat(tables, ignore_index=True)


def run(cfg: Config, run_dir: Path, tracker) -> None:
    real = read_trajectories(run_dir / INPUT, cfg.task.name)
    # A seed not chosen for the real robot has an empty table: its replay is empty too.
    write_trajectories(replay(cfg, real) if len(real) else real.iloc[0:0], run_dir / OUTPUT)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("replay")
