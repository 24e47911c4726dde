"""+sweep=tune's search space: each task samples its own tune.tasks.<task>.params, and a value fixed
on the command line stays out of it (no training: an in-memory Optuna study)."""

from __future__ import annotations

import optuna
import pytest

from pipeline.compose import compose_config
from pipeline.tune import search_space

optuna.logging.set_verbosity(optuna.logging.WARNING)


@pytest.mark.parametrize("task", ["reach", "push"])
def test_each_task_samples_its_own_search_space(task):
    cfg = compose_config(["+sweep=tune", f"task={task}"])
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    search_space(cfg, trial)
    declared = cfg.tune.tasks[task]
    assert set(trial.params) == set(declared.params)
    assert list(cfg.tune.spaces) == list(declared.spaces) and cfg.tune.frames == declared.frames


def test_the_push_search_holds_the_push_reward_and_budget():
    cfg = compose_config(["+sweep=tune", "task=push"])
    assert "task.rewards.push" in cfg.tune.tasks.push.params
    assert "task.rewards.push" not in cfg.tune.tasks.reach.params  # reach has no box
    assert cfg.tune.frames > compose_config(["+sweep=tune", "task=reach"]).tune.frames


def test_a_value_fixed_on_the_command_line_is_not_sampled():
    cfg = compose_config(["+sweep=tune", "task=push"])
    trial = optuna.create_study().ask()
    trial.set_user_attr("task.ppo.epochs", 4)  # what the sweeper does with a command-line override
    search_space(cfg, trial)
    assert "task.ppo.epochs" not in trial.params and "task.ppo.lr" in trial.params


def test_sampled_values_lie_in_their_declared_ranges():
    cfg = compose_config(["+sweep=tune", "task=push"])
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(20):
        trial = study.ask()
        search_space(cfg, trial)
        assert 1e-4 <= trial.params["task.ppo.lr"] <= 1e-3
        assert trial.params["task.ppo.epochs"] in range(3, 11)  # range(3, 10) of the Optuna sweeper: 3 to 10
        assert 2.0 <= trial.params["task.rewards.push"] <= 10.0


def test_a_sweep_going_on_from_earlier_trials_draws_new_random_values(monkeypatch):
    from pipeline.tune import TRIALS_BEFORE_ENV, tpe_sampler

    def first_draw(restored: int) -> float:
        monkeypatch.setenv(TRIALS_BEFORE_ENV, str(restored))
        study = optuna.create_study(sampler=tpe_sampler(seed=0, n_startup_trials=6))
        return study.ask().suggest_float("x", 0.0, 1.0)

    assert first_draw(0) == first_draw(0)  # seeded: a sweep is reproducible
    assert first_draw(4) != first_draw(0)  # the part after four trials does not repeat the first part
