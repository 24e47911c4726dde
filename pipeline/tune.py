"""One trial of `+sweep=tune` (Hydra's Optuna sweeper): with the trial's hyperparameters, train and
evaluate in simulation each space of `tune.spaces` at the reduced budget `tune.frames`; the objective
Optuna maximises is their mean simulated success (the eval_sim protocol of the task).

The trial is one MLflow run under the sweep's parent run (its hyperparameters as params, each space's
success and the objective as metrics), and each space's training run nests under the trial.

A sweep is made in parts: each finished trial appends its JSON line to `tune.history`
(docs/bench/tune.jsonl by default), and a sweep's start rebuilds its Optuna study from the lines of the
same search (`study_key`), so that the next `python -m pipeline -m +sweep=tune ...`, on this machine
or a fresh one, goes on with the trials already made instead of starting over.
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
import time
from pathlib import Path

import pandas as pd
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from pipeline import metrics
from pipeline.config import drop_added_later, drop_speed_only
from pipeline.tracking import PARENT_ENV, ensure_experiment, retry

#: Where a trial's runs go, inside the sweep's paths.root.
TRIAL_DIR = "tune/{task}/trial{number}"
#: Set by restore_study at the sweep's start for its trials: the study's key, and the number of trials
#: restored from the history (the sweep's job k is the study's trial TRIALS_BEFORE + k).
STUDY_ENV, TRIALS_BEFORE_ENV = "PIPELINE_TUNE_STUDY", "PIPELINE_TUNE_TRIALS_BEFORE"
#: The config sections a trial's outcome depends on besides its sampled values (and tune.spaces/frames).
SETUP_SECTIONS = ("task", "controller", "sim", "dr", "train", "eval")
#: Their keys besides the speed-only ones (config.py SPEED_ONLY) that leave a trial's outcome as it is:
#: the budget (tune.frames sets it) and the videos.
NOT_SETUP = {"train": ("frames",), "eval": ("video", "video_episodes", "video_fps")}


def search_space(cfg: DictConfig, trial) -> None:
    """The Optuna sweeper's custom_search_space: sample this task's tune.tasks.<task>.params into the
    trial, in the sweeper's own syntax and parser. A parameter fixed on the command line (a trial
    user attribute by then) stays fixed."""
    for name, distribution in _distributions(cfg).items():
        if name not in trial.user_attrs:
            trial._suggest(name, distribution)  # as the sweeper's own params


def searched(dcfg: DictConfig):
    """This task's search space, tune.tasks.<task>.params: key -> the sweeper's syntax."""
    return dcfg.tune.tasks[dcfg.task.name].params


def fixed_params(dcfg: DictConfig) -> set[str]:
    """The searched keys that the sweep's command line fixes (its primary config's overrides)."""
    given = {o.split("=", 1)[0].lstrip("+~") for o in dcfg.hydra.overrides.task if "=" in o}
    return given & set(searched(dcfg))


def study_key(dcfg: DictConfig, fixed: set[str] = frozenset()) -> str:
    """What makes trials one study: the task, tune.spaces and tune.frames, the search space, and every
    other value of the setup (the keys the command line fixes included), the searched keys left out."""
    from omegaconf import OmegaConf

    params = dict(searched(dcfg))
    setup = {name: OmegaConf.to_container(dcfg[name], resolve=True) for name in SETUP_SECTIONS}
    for key in set(params) - set(fixed):
        *parents, leaf = key.split(".")
        section = setup
        for name in parents:
            section = section.get(name, {})
        section.pop(leaf, None)
    drop_speed_only(setup)
    drop_added_later(setup)  # a key added since, at the value that reproduces the time before it
    for section, keys in NOT_SETUP.items():
        for key in keys:
            setup[section].pop(key, None)
    key = {"spaces": list(dcfg.tune.spaces), "frames": int(dcfg.tune.frames), "params": params, "setup": setup}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]


def history_path(dcfg: DictConfig) -> Path | None:
    """tune.history, relative paths from the directory the command was started in (None: no history)."""
    if not dcfg.tune.get("history"):
        return None
    path = Path(str(dcfg.tune.history))
    if not path.is_absolute():
        from hydra.utils import get_original_cwd

        try:
            path = Path(get_original_cwd()) / path
        except ValueError:  # outside a Hydra app
            path = Path.cwd() / path
    return path


def history(dcfg: DictConfig, key: str) -> list[dict]:
    """The finished trials of study `key` in tune.history, in the order they were made."""
    path = history_path(dcfg)
    if path is None or not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [row for row in rows if row.get("study") == key]


def restore_study(dcfg: DictConfig) -> int:
    """At a tune sweep's start (TuneHistoryCallback): rebuild this study from its lines in tune.history
    into the storage the sweeper then opens (hydra.sweeper.storage: restored_storage), so the sampler goes
    on from the trials already made; returns their number. A new study's first trial is the config's own
    values (those inside the search space): the baseline that the sampled trials have to beat."""
    import optuna

    fixed = fixed_params(dcfg)
    key = study_key(dcfg, fixed)
    rows = history(dcfg, key)
    os.environ[STUDY_ENV], os.environ[TRIALS_BEFORE_ENV] = key, str(len(rows))
    distributions = {k: d for k, d in _distributions(dcfg).items() if k not in fixed}
    storage = optuna.storages.InMemoryStorage()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=dcfg.hydra.sweeper.study_name, storage=storage, direction="maximize")
    for row in rows:
        study.add_trial(
            optuna.trial.create_trial(
                params={k: v for k, v in row["params"].items() if k in distributions},
                distributions={k: d for k, d in distributions.items() if k in row["params"]},
                value=row["objective"],
            )
        )
    if not rows:
        from omegaconf import OmegaConf

        current = {key: OmegaConf.select(dcfg, key) for key in distributions}
        study.enqueue_trial(
            {k: v for k, v in current.items() if distributions[k]._contains(distributions[k].to_internal_repr(v))}
        )
    _RESTORED["storage"] = storage
    return len(rows)


#: The storage restore_study filled, for the sweeper (one sweep a process).
_RESTORED: dict = {}


def restored_storage():
    """hydra.sweeper.storage of +sweep=tune: the study restore_study rebuilt from the history (None, a
    fresh in-memory study, when no callback restored one). In memory, not an SQLite file: the pinned
    optuna (2.10, for hydra-optuna-sweeper) cannot create its tables with today's SQLAlchemy."""
    return _RESTORED.get("storage")


def tpe_sampler(seed: int | None = None, **options):
    """hydra.sweeper.sampler of +sweep=tune: Optuna's TPE, its seed offset by the trials restore_study
    restored, so that a sweep going on from earlier parts does not draw their random values again."""
    import optuna

    restored = int(os.environ.get(TRIALS_BEFORE_ENV, 0))
    return optuna.samplers.TPESampler(seed=None if seed is None else seed + restored, **options)


def _distributions(dcfg: DictConfig) -> dict:
    """The search space's Optuna distributions, parsed as the sweeper parses them (see search_space)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra_plugins.hydra_optuna_sweeper._impl import create_optuna_distribution_from_override

    params = searched(dcfg)
    overrides = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    return {o.get_key_element(): create_optuna_distribution_from_override(o) for o in overrides}


def append_history(dcfg: DictConfig, number: int, scores: dict[str, float], objective: float, seconds: float) -> None:
    """One finished trial's line in tune.history, written at once (a sweep cut short keeps it)."""
    from omegaconf import OmegaConf

    path = history_path(dcfg)
    if path is None:
        return
    params = {key: OmegaConf.select(dcfg, key) for key in searched(dcfg)}
    row = {
        "study": os.environ.get(STUDY_ENV) or study_key(dcfg),
        "task": dcfg.task.name,
        "trial": number,
        "params": params,
        "objective": round(objective, 4),
        "sr_sim": {space: round(value, 4) for space, value in scores.items()},
        "spaces": list(dcfg.tune.spaces),
        "frames": int(dcfg.tune.frames),
        "seconds": round(seconds, 1),
        "date": time.strftime("%Y-%m-%d"),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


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

    number = int(os.environ.get(TRIALS_BEFORE_ENV, 0)) + HydraConfig.get().job.num  # the study's trial number
    started = time.time()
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
    append_history(dcfg, number, scores, objective, time.time() - started)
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
