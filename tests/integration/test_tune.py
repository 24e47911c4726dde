"""+sweep=tune: Hydra's Optuna sweeper drives trials; each trial trains every space of tune.spaces,
its objective is their mean simulated success, and MLflow nests space run -> trial -> sweep."""

from __future__ import annotations

import json

import pytest
import yaml
from pipeline_runs import TINY, cli, output

pytestmark = pytest.mark.integration


def test_a_tiny_tune_sweep(tmp_path):
    db = tmp_path / "mlflow.db"
    result = cli(
        [
            "-m",
            "+sweep=tune",
            "hydra.sweeper.n_trials=2",
            "tune.frames=512",
            "tune.spaces=[jv,cp]",
            f"paths.root={tmp_path / 'out'}",
            f"tracking.uri=sqlite:///{db}",
            *TINY,
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert result.returncode == 0, output(result)
    best = yaml.safe_load((tmp_path / "out" / "multirun" / "optimization_results.yaml").read_text())
    # TINY fixes task.ppo.epochs on the command line, which takes it out of the search space.
    assert set(best["best_params"]) == {
        "task.ppo.lr",
        "task.ppo.init_log_std",
        "task.rewards.length_scale",
        "task.rewards.velocity",
        "task.rewards.smoothness",
    }
    assert 0.0 <= best["best_value"] <= 1.0
    for trial in (0, 1):
        for space in ("jv", "cp"):
            assert (
                tmp_path
                / "out"
                / "tune"
                / "reach"
                / f"trial{trial}"
                / "runs"
                / "reach"
                / space
                / "seed0"
                / "eval_sim.parquet"
            ).exists()

    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{db}")
    runs = client.search_runs([client.get_experiment_by_name("action-space-study").experiment_id])
    by_id = {r.info.run_id: r for r in runs}
    trials = [r for r in runs if r.info.run_name.startswith("tune/reach/trial")]
    assert len(trials) == 2
    sweep = {r.data.tags["mlflow.parentRunId"] for r in trials}
    assert len(sweep) == 1 and by_id[sweep.pop()].info.run_name.startswith("sweep")
    for trial in trials:
        assert set(trial.data.metrics) == {"sr_sim/jv", "sr_sim/cp", "objective"}
        assert trial.data.params["task.ppo.lr"]  # the sampled values are the trial's params
        children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == trial.info.run_id]
        assert sorted(r.data.tags["action_space"] for r in children) == ["cp", "jv"]


def test_tune_spaces_are_validated(tmp_path):
    result = cli(
        ["-m", "+sweep=tune", "tune.spaces=[jv,bogus]", "hydra.sweeper.n_trials=1", f"paths.root={tmp_path}", *TINY],
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode != 0
    assert "bogus" in output(result)


def test_a_push_tune_trial_samples_the_push_search_space(tmp_path):
    result = cli(
        [
            "-m",
            "+sweep=tune",
            "task=push",
            "hydra.sweeper.n_trials=1",
            "tune.frames=512",
            "tune.spaces=[jv]",
            f"paths.root={tmp_path / 'out'}",
            "tracking=none",
            *TINY,
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert result.returncode == 0, output(result)
    best = yaml.safe_load((tmp_path / "out" / "multirun" / "optimization_results.yaml").read_text())
    assert {"task.rewards.push", "task.rewards.exact_epsilon"} <= set(best["best_params"])
    assert (
        tmp_path / "out" / "tune" / "push" / "trial0" / "runs" / "push" / "jv" / "seed0" / "eval_sim.parquet"
    ).exists()


def test_a_tune_sweep_goes_on_from_the_trials_in_its_history(tmp_path):
    """A sweep made in parts: the second sweep rebuilds the study from the first one's history line
    (on a fresh root, as on a fresh machine) and numbers its trial after it."""
    history = tmp_path / "tune.jsonl"

    def sweep(root):
        result = cli(
            [
                "-m",
                "+sweep=tune",
                "hydra.sweeper.n_trials=1",
                "tune.frames=512",
                "tune.spaces=[jv]",
                f"tune.history={history}",
                f"paths.root={root}",
                "tracking=none",
                *TINY,
            ],
            cwd=tmp_path,
            timeout=600,
        )
        assert result.returncode == 0, output(result)
        return output(result)

    assert "goes on from" not in sweep(tmp_path / "first")
    assert "tune: the study goes on from 1 trials" in sweep(tmp_path / "second")
    rows = [json.loads(line) for line in history.read_text().splitlines()]
    assert [row["trial"] for row in rows] == [0, 1] and rows[0]["study"] == rows[1]["study"]
    assert set(rows[0]["params"]) >= {"task.ppo.lr", "task.rewards.smoothness"} and rows[0]["spaces"] == ["jv"]
    assert 0.0 <= rows[0]["objective"] <= 1.0 and rows[0]["sr_sim"]["jv"] == rows[0]["objective"]
    assert (tmp_path / "second" / "tune" / "reach" / "trial1" / "runs" / "reach" / "jv" / "seed0").is_dir()
    # A new study starts from the config's own values; the next trial is sampled.
    from pipeline.compose import compose_config

    defaults = compose_config(["+sweep=tune"])
    assert rows[0]["params"]["task.ppo.lr"] == defaults.task.ppo.lr
    assert rows[0]["params"]["task.rewards.smoothness"] == defaults.task.rewards.smoothness
    assert rows[1]["params"]["task.ppo.lr"] != defaults.task.ppo.lr
    # The command line fixes task.ppo.epochs (TINY): it is the study's, not a sampled value.
    assert rows[0]["params"]["task.ppo.epochs"] == rows[1]["params"]["task.ppo.epochs"] == 1
    # The second sweep's study held both trials: its best is the better of the two.
    best = yaml.safe_load((tmp_path / "second" / "multirun" / "optimization_results.yaml").read_text())
    assert best["best_value"] == pytest.approx(max(row["objective"] for row in rows), abs=1e-4)
    assert "task.ppo.epochs" not in best["best_params"]


def test_a_study_is_its_spaces_budget_and_setup():
    from omegaconf import open_dict

    from pipeline.compose import compose_config
    from pipeline.tune import study_key

    base = ["+sweep=tune", "task=push"]
    key = study_key(compose_config(base))
    assert study_key(compose_config(base + ["task.ppo.lr=0.001"])) == key  # a searched value: a trial's own
    assert study_key(compose_config(base + ["tune.frames=1000"])) != key
    assert study_key(compose_config(base + ["tune.spaces=[jv]"])) != key
    assert study_key(compose_config(base + ["task.ppo.gamma=0.995"])) != key  # another setup
    assert study_key(compose_config(base + ["eval.episodes=27"])) != key  # another objective
    assert study_key(compose_config(base + ["sim.n_threads=1", "train.torch_threads=1", "eval.video=true"])) == key
    fixed = compose_config(base + ["task.ppo.lr=0.001"])
    assert study_key(fixed, {"task.ppo.lr"}) != key  # fixed on the command line: part of the study
    # a key added to the config since (config.ADDED_LATER), at its neutral value, leaves the study as it was
    before = compose_config(base)
    with open_dict(before):
        del before.task.ppo["desired_kl"]
    assert study_key(before) == key
    assert study_key(compose_config(base + ["task.ppo.anneal_lr=false", "task.ppo.desired_kl=0.01"])) != key
