"""+sweep=tune: Hydra's Optuna sweeper drives trials; each trial trains every space of tune.spaces,
its objective is their mean simulated success, and MLflow nests space run -> trial -> sweep."""

from __future__ import annotations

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
