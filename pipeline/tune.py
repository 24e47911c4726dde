"""One trial of `+sweep=tune` (Hydra's Optuna sweeper): with the trial's hyperparameters, train and
evaluate in simulation each space of `tune.spaces` at the reduced budget `tune.frames`; the objective
Optuna maximises is their mean simulated success (the eval_sim protocol of the task).

The trial is one MLflow run under the sweep's parent run (its hyperparameters as params, each space's
success and the objective as metrics), and each space's training run nests under the trial.
"""

from __future__ import annotations

import os
import statistics
from pathlib import Path

import pandas as pd
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from pipeline import metrics
from pipeline.tracking import PARENT_ENV, ensure_experiment, retry

#: Where a trial's runs go, inside the sweep's paths.root.
TRIAL_DIR = "tune/{task}/trial{number}"


def search_space(cfg: DictConfig, trial) -> None:
    """The Optuna sweeper's custom_search_space: sample this task's tune.tasks.<task>.params into the
    trial, in the sweeper's own syntax and parser. A parameter fixed on the command line (a trial
    user attribute by then) stays fixed."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra_plugins.hydra_optuna_sweeper._impl import create_optuna_distribution_from_override

    params = cfg.tune.tasks[cfg.task.name].params
    overrides = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    for override in overrides:
        name = override.get_key_element()
        if name not in trial.user_attrs:
            trial._suggest(name, create_optuna_distribution_from_override(override))  # as the sweeper's own params


def trial_overrides(dcfg: DictConfig) -> list[str]:
    """The overrides that make this trial: the command line's and the sampled values (not the sweep's
    own, which would start a multirun again)."""
    return [o for o in HydraConfig.get().overrides.task if not o.lstrip("+").startswith("sweep=")]


def space_run(overrides: list[str], space: str, root: Path, frames: int) -> list[str]:
    """The overrides of one space's run in a trial."""
    return overrides + [
        f"action_space={space}",
        f"paths.root={root}",
        f"train.frames={frames}",
        "stages=[train,eval_sim,metrics]",
        "sweep.name=none",
    ]


def run_trial(dcfg: DictConfig, sweep_dir: Path) -> float:
    from hydra import compose

    from pipeline.runner import record_outcome, run_stages

    number = HydraConfig.get().job.num
    root = Path(dcfg.paths.root) / TRIAL_DIR.format(task=dcfg.task.name, number=number)
    overrides = trial_overrides(dcfg)
    trial = _TrialRun(dcfg, f"tune/{dcfg.task.name}/trial{number}", overrides)
    scores: dict[str, float] = {}
    with trial:
        for space in dcfg.tune.spaces:
            cfg = compose(config_name="config", overrides=space_run(overrides, space, root, int(dcfg.tune.frames)))
            run_dir = run_stages(cfg)
            record_outcome(
                f"trial{number} {space}", run_dir, None, sweep_dir
            )  # the sweep's summary lists every space run
            scores[space] = metrics.success_rate(pd.read_parquet(run_dir / "eval_sim.parquet"))
            trial.log({f"sr_sim/{space}": scores[space]})
        objective = statistics.fmean(scores.values())
        trial.log({"objective": objective})
    return objective


class _TrialRun:
    """The trial's MLflow run (nested under the sweep's parent); the space runs nest under it."""

    def __init__(self, dcfg: DictConfig, name: str, overrides: list[str]):
        self.enabled, self.uri, self.experiment = dcfg.tracking.enabled, dcfg.tracking.uri, dcfg.tracking.experiment
        self.name, self.overrides = name, overrides

    def __enter__(self):
        if not self.enabled:
            return self
        from mlflow.entities import Param
        from mlflow.tracking import MlflowClient

        self.client = MlflowClient(self.uri)
        tags = {"tune_trial": self.name} | (
            {"mlflow.parentRunId": os.environ[PARENT_ENV]} if os.environ.get(PARENT_ENV) else {}
        )
        run = retry(self.client.create_run, ensure_experiment(self.uri, self.experiment), run_name=self.name, tags=tags)
        self.run_id, self.parent = run.info.run_id, os.environ.get(PARENT_ENV)
        params = [Param(k.lstrip("+"), v) for k, v in (o.split("=", 1) for o in self.overrides if "=" in o)]
        if params:
            retry(self.client.log_batch, self.run_id, params=params)
        os.environ[PARENT_ENV] = self.run_id
        return self

    def log(self, values: dict[str, float]) -> None:
        if self.enabled:
            for key, value in values.items():
                retry(self.client.log_metric, self.run_id, key, float(value))

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.enabled:
            return
        if self.parent is None:
            os.environ.pop(PARENT_ENV, None)
        else:
            os.environ[PARENT_ENV] = self.parent
        retry(self.client.set_terminated, self.run_id, "FAILED" if exc_type else "FINISHED")
