"""Tiny end-to-end runs: all five stages for every action space on reach and for jv and cv on push,
in-process through `pipeline.runner.run_stages`. Checks the run folder (README: What a run writes), metrics.json's keys
and ranges, the trajectory tables' schema, and that the files agree with each other."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from pipeline.compose import compose_config
from pipeline.config import validate
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_action_space
from pipeline.report import collect
from pipeline.robot.limits import CONSTRAINTS
from pipeline.runner import run_stages
from pipeline.trajectories import validate_trajectories

pytestmark = pytest.mark.smoke

EPISODES, EPISODE_STEPS, FRAMES, BATCH = 4, 20, 2048, 16 * 16
TINY = [
    f"train.frames={FRAMES}",
    "task.ppo.n_envs=16",
    "task.ppo.steps_per_env=16",
    "task.ppo.minibatches=2",
    "task.ppo.epochs=1",
    f"eval.episodes={EPISODES}",
    "eval.n_envs=4",
    f"task.episode_steps={EPISODE_STEPS}",
    "train.eval_every=1",
    "train.checkpoint_every=1",
    "train.progress=none",
    "train.torch_threads=1",
]
CASES = [("reach", space) for space in ACTION_SPACE_NAMES] + [("push", "jv"), ("push", "cv")]
RUN_FILES = (
    "config.yaml",
    "checkpoint.pt",
    "train.csv",
    "eval_sim.parquet",
    "eval_real.parquet",
    "replay.parquet",
    "metrics.json",
)
TABLES = ("eval_sim.parquet", "eval_real.parquet", "replay.parquet")
METRIC_KEYS = collect.METRIC_KEYS + collect.BREAKDOWN_KEYS  # what the report reads from metrics.json


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    """MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory: keep them out of the repo."""
    monkeypatch.chdir(tmp_path)


def _finite(value) -> bool:
    return isinstance(value, float) and math.isfinite(value)


@pytest.mark.parametrize("task,space", CASES, ids=[f"{t}-{s}" for t, s in CASES])
def test_end_to_end(tmp_path, task, space):
    dcfg = compose_config([f"task={task}", f"action_space={space}", f"paths.root={tmp_path}", "tracking=none", *TINY])
    run_dir = run_stages(dcfg)

    assert run_dir == tmp_path / "runs" / task / space / "seed0"
    for name in RUN_FILES:
        assert (run_dir / name).is_file() and (run_dir / name).stat().st_size > 0, f"{name} missing or empty"

    # config.yaml: the resolved config, loadable as a valid config again.
    saved = OmegaConf.load(run_dir / "config.yaml")
    assert saved.action_space.name == space and saved.task.name == task
    assert saved.paths.run_dir == str(run_dir)  # resolved, no ${...} left
    cfg = validate(saved)
    action_dim = make_action_space(cfg).dim

    # train.csv: one row per PPO iteration.
    train = pd.read_csv(run_dir / "train.csv")
    iterations = math.ceil(FRAMES / BATCH)
    assert list(train["iteration"]) == list(range(1, iterations + 1))
    assert list(train["frames"]) == [BATCH * i for i in range(1, iterations + 1)]
    assert train["er_mean"].notna().any()

    # The trajectory tables: schema, and every evaluated episode complete.
    tables = {}
    draws = len(cfg.real.twin["seeds"])  # eval_real runs every twin draw, and replay replays each of its episodes
    for name in TABLES:
        table = pd.read_parquet(run_dir / name)
        validate_trajectories(table, task, action_dim=action_dim, source=name)
        episodes = EPISODES * (1 if name == "eval_sim.parquet" else draws)
        assert sorted(table["episode"].unique()) == list(range(episodes)), name
        assert (
            table.groupby("episode")["step"].apply(sorted).map(list) == [list(range(EPISODE_STEPS))] * episodes
        ).all(), name
        assert np.isfinite(table[[f"q_{j}" for j in range(7)]].to_numpy()).all(), name
        tables[name] = table
    # The replay starts where the real episodes started and plays the same actions.
    real, replayed = (
        tables[n].sort_values(["episode", "step"]).reset_index(drop=True)
        for n in ("eval_real.parquet", "replay.parquet")
    )
    actions = [f"a_{i}" for i in range(action_dim)]
    np.testing.assert_array_equal(replayed[actions].to_numpy(), real[actions].to_numpy())
    np.testing.assert_array_equal(
        replayed[["goal_x", "goal_y", "goal_z"]].to_numpy(), real[["goal_x", "goal_y", "goal_z"]].to_numpy()
    )

    # metrics.json: every key the README lists, each in its valid range.
    metrics = json.loads((run_dir / "metrics.json").read_text())
    missing = [k for k in METRIC_KEYS if k not in metrics]
    assert not missing, f"metrics.json lacks {missing}"
    for label in ("sim", "real"):
        sr = metrics[f"sr_{label}"]
        assert _finite(sr) and 0.0 <= sr <= 1.0
        acc = metrics[f"acc_{label}_cm"]
        assert (acc is None) == (sr == 0.0), f"acc_{label}_cm={acc} with sr={sr}"  # null exactly when nothing succeeded
        assert acc is None or (_finite(acc) and acc >= 0.0)
        ecv = metrics[f"ecv_{label}"]
        assert _finite(ecv) and 0.0 <= ecv <= 1.0
        breakdown = metrics[f"ecv_breakdown_{label}"]
        assert set(breakdown) == set(CONSTRAINTS)
        assert all(_finite(v) and 0.0 <= v <= 1.0 for v in breakdown.values())
        # Any-violation fraction: at least the largest single constraint's, at most their sum.
        assert max(breakdown.values()) - 1e-12 <= ecv <= min(1.0, sum(breakdown.values())) + 1e-12
        assert _finite(metrics[f"nte_{label}"]) and metrics[f"nte_{label}"] >= 0.0
        # The metrics agree with the table they came from.
        table = tables[f"eval_{label}.parquet"]
        final = table.sort_values("step").groupby("episode").tail(1)
        assert sr == pytest.approx(final["success"].astype(float).mean())
        assert ecv == pytest.approx(table["violation"].astype(float).mean())
    # OTE: the twin is not the training simulation, so replaying its actions open-loop diverges.
    assert _finite(metrics["ote_rad"]) and metrics["ote_rad"] > 0.0
    assert _finite(metrics["ote_m"]) and metrics["ote_m"] > 0.0
    assert _finite(metrics["er_final"])
    assert metrics["er_final"] == pytest.approx(float(train["er_mean"].dropna().iloc[-1]))


def test_push_training_chains_episodes_from_chain_episodes_after(tmp_path):
    """task.chain_episodes_after: the batches collected before that many frames start their boxes afresh,
    every later one by the chaining rule (train.csv's `chained`); reach has no box to chain."""
    after = 3 * BATCH
    for task, expected in (("push", [0, 0, 0] + [1] * (FRAMES // BATCH - 3)), ("reach", [0] * (FRAMES // BATCH))):
        overrides = [f"task={task}", "stages=[train]", f"paths.root={tmp_path}", "tracking=none", *TINY]
        if task == "push":
            overrides += ["task.chain_episodes=true", f"task.chain_episodes_after={after}"]
        run_dir = run_stages(compose_config(overrides))
        assert pd.read_csv(run_dir / "train.csv")["chained"].tolist() == expected, task
