"""Stage `eval_real`: the policy on the real robot -> eval_real.parquet (and selection.json).

real.backend=twin runs the paper's protocol on every twin draw (real.twin.seeds), one table with the
draw's seed in column `twin_seed` and episode ids numbered on across draws; real.backend=log takes
trajectories that a physical robot recorded (any stack, the trajectory schema) from real.log_path;
real.backend=franka drives a Franka Research 3 (pipeline/real/franka.py): the same protocol, one
episode at a time, an `aborted` column, and franka.json saying how it went. With
real.select_top_k set (the paper's sweep: 3), only the best k of real.select_seeds by final training
reward are evaluated; the others get an empty table, so their real metrics are null.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from pipeline import metrics
from pipeline.config import Config
from pipeline.envs.factory import make_action_space, make_twin_env
from pipeline.errors import UserError
from pipeline.evaluation import evaluate, load_policy
from pipeline.real.twin import TwinParams
from pipeline.trajectories import TWIN_SEED, read_trajectories, required_columns, write_trajectories
from pipeline.video import maybe_record_video

OUTPUT, SELECTION, FRANKA = "eval_real.parquet", "selection.json", "franka.json"
ABORTED = "aborted"  # real=franka: the episode was cut short (reflex, lost connection, failed check, Ctrl-C)


def selection(cfg: Config, run_dir: Path, k: int | None = None) -> dict:
    """Whether this seed is among the best k (default real.select_top_k) of its siblings by final reward."""
    k = cfg.real.select_top_k if k is None else k
    if k is None:
        return {"selected": True, "top_k": None}
    rewards = {}
    for seed in cfg.real.select_seeds:
        log = run_dir.parent / f"seed{seed}" / "train.csv"
        if not log.exists():
            raise UserError(
                f"real.select_top_k={k} picks the best of seeds {list(cfg.real.select_seeds)} and needs every one "
                f"trained; {log} is missing: train it first (python -m pipeline -m seed=... stages=[train])"
            )
        table = pd.read_csv(log).dropna(subset=["er_mean"])
        rewards[seed] = metrics.er_final(table) if len(table) else float("-inf")
    best = sorted(rewards, key=lambda s: (-rewards[s], s))[:k]
    return {"selected": cfg.seed in best, "top_k": k, "best_seeds": best, "er_final_by_seed": rewards}


def evaluate_twins(cfg: Config, policy, draws: list) -> pd.DataFrame:
    """The paper's protocol on each twin of `draws` (TwinParams), the same starts and sensor noise on
    each: one table, `twin_seed` naming the draw, episode ids unique over the draws."""
    tables = []
    for i, params in enumerate(draws):
        env = make_twin_env(cfg, min(cfg.eval.n_envs, cfg.eval.episodes), seed=cfg.seed + 3, params=params)
        table = evaluate(cfg, env, policy)
        env.close()
        tables.append(table.assign(episode=table["episode"] + i * cfg.eval.episodes, **{TWIN_SEED: params.seed}))
    return pd.concat(tables, ignore_index=True)


def evaluate_franka(cfg: Config, run_dir: Path, ask=input) -> pd.DataFrame:
    """The protocol on the physical robot (or its dry run: the state read and checked, nothing moved).
    An aborted evaluation writes what it recorded, its episode marked `aborted`, then raises UserError
    with the reason in plain words; franka.json says how it went either way."""
    import signal

    from pipeline.evaluation import EpisodeAborted
    from pipeline.real.franka import is_interactive, make_franka_env

    f = cfg.real.franka
    if f.confirm and not f.dry_run and ask is input and not is_interactive():
        raise UserError(
            "real.franka.confirm=true asks the operator before each move and needs a terminal; "
            "run it at one, or set real.franka.confirm=false to run unattended"
        )
    policy = None if f.dry_run else load_policy(cfg, run_dir)
    empty = pd.DataFrame({column: pd.Series(dtype="float64") for column in required_columns(cfg.task.name)})
    env = make_franka_env(cfg, ask=ask)
    report = {"host": f.host, "dry_run": bool(f.dry_run)}
    previous = signal.getsignal(signal.SIGINT)
    try:
        report["state"] = env.backend.state_report()
        if f.dry_run:
            report["status"] = "dry run: nothing moved"
            table = empty
        else:
            signal.signal(signal.SIGINT, env.backend.interrupt)
            try:
                table = evaluate(cfg, env, policy).assign(**{ABORTED: False})
                report["status"] = "completed"
            except EpisodeAborted as aborted:
                table = empty if aborted.rows is None else aborted.rows
                table = table.assign(**{ABORTED: table["episode"].isin(aborted.episodes)})
                report |= {"status": "aborted", "reason": aborted.reason, "aborted_episodes": aborted.episodes}
    finally:
        signal.signal(signal.SIGINT, previous)
        env.close()
        if "status" in report:
            report["episodes"] = int(table["episode"].nunique()) if len(table) else 0
            (run_dir / FRANKA).write_text(json.dumps(report, indent=2))
    if report["status"] == "aborted":
        write_trajectories(table, run_dir / OUTPUT)
        raise UserError(
            f"eval_real on the robot stopped: {report['reason']}. Saved {len(table)} steps of "
            f"{report['episodes']} episodes to {run_dir / OUTPUT} (episodes {report['aborted_episodes']} "
            f"marked aborted); replay and metrics run on it as it is"
        )
    return table


def run(cfg: Config, run_dir: Path, tracker) -> None:
    chosen = selection(cfg, run_dir)
    (run_dir / SELECTION).write_text(json.dumps(chosen, indent=2))
    if not chosen["selected"]:
        table = pd.DataFrame({column: pd.Series(dtype="float64") for column in required_columns(cfg.task.name)})
    elif cfg.real.backend == "log":
        table = read_trajectories(
            cfg.real.log_path, task=cfg.task.name, action_dim=make_action_space(cfg).dim, finite=True
        )
    elif cfg.real.backend == "franka":
        table = evaluate_franka(cfg, run_dir)
    else:
        table = evaluate_twins(cfg, load_policy(cfg, run_dir), TwinParams.draws(dict(cfg.real.twin)))
    write_trajectories(table, run_dir / OUTPUT)
    if len(table):
        maybe_record_video(cfg, table, run_dir, "real", tracker)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("eval_real")
