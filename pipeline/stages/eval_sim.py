"""Stage `eval_sim`: the trained policy in the training simulation, by the paper's protocol
(reach: the goal grid; push: chained episodes) -> eval_sim.parquet."""

from __future__ import annotations

from pathlib import Path

from pipeline.config import Config
from pipeline.envs.factory import make_sim_env
from pipeline.evaluation import evaluate, load_policy
from pipeline.trajectories import write_trajectories
from pipeline.video import maybe_record_video

OUTPUT = "eval_sim.parquet"


def run(cfg: Config, run_dir: Path, tracker) -> None:
    policy = load_policy(cfg, run_dir)
    env = make_sim_env(cfg, min(cfg.eval.n_envs, cfg.eval.episodes), seed=cfg.seed + 2, track_constraints=True)
    table = evaluate(cfg, env, policy)
    env.close()
    write_trajectories(table, run_dir / OUTPUT)
    maybe_record_video(cfg, table, run_dir, "sim", tracker)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("eval_sim")
