"""Stage `eval_real`: the policy on the real robot -> eval_real.parquet.

real.backend=twin runs the paper's protocol on the twin; real.backend=log takes trajectories that a
physical robot recorded (any stack, the trajectory schema) from real.log_path.
"""
from __future__ import annotations

from pathlib import Path

from pipeline.config import Config
from pipeline.envs.factory import make_twin_env
from pipeline.evaluation import evaluate, load_policy
from pipeline.trajectories import read_trajectories, write_trajectories
from pipeline.video import maybe_record_video

OUTPUT = "eval_real.parquet"


def run(cfg: Config, run_dir: Path, tracker) -> None:
    if cfg.real.backend == "log":
        table = read_trajectories(cfg.real.log_path, task=cfg.task.name, action_dim=None)
    else:
        policy = load_policy(cfg, run_dir)
        env = make_twin_env(cfg, min(cfg.eval.n_envs, cfg.eval.episodes), seed=cfg.seed + 3)
        table = evaluate(cfg, env, policy)
        env.close()
    write_trajectories(table, run_dir / OUTPUT)
    maybe_record_video(cfg, table, run_dir, "real", tracker)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("eval_real")
