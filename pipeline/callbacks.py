"""Hydra callbacks: a multirun opens one MLflow parent run and its jobs nest under it; with
sweep.finish, the study's finishing phase runs after the jobs. Their record is in the sweep folder
(pipeline.runner)."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pipeline import runner
from pipeline.tracking import PARENT_ENV, ensure_experiment, retry

log = logging.getLogger("pipeline.study")


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        runner.clear_sweep(Path(config.hydra.sweep.dir))
        if not config.tracking.enabled:
            return
        from mlflow.tracking import MlflowClient

        # Created here, before any job starts, so parallel jobs never race to initialise the store.
        experiment_id = ensure_experiment(config.tracking.uri, config.tracking.experiment)
        client = MlflowClient(config.tracking.uri)
        overrides = " ".join(config.hydra.overrides.task) if "hydra" in config else ""
        run = retry(client.create_run, experiment_id, run_name=f"sweep {overrides}".strip(), tags={"sweep": overrides})
        os.environ[PARENT_ENV] = run.info.run_id
        self._run = (client, run.info.run_id)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if getattr(self, "_run", None) is None:
            return
        client, run_id = self._run
        failed = runner.failed_jobs(Path(config.hydra.sweep.dir))
        retry(client.set_terminated, run_id, "FAILED" if failed else "FINISHED")
        os.environ.pop(PARENT_ENV, None)


class TuneHistoryCallback(Callback):
    """+sweep=tune: before the sweeper opens its study, rebuild it from tune.history (pipeline/tune.py),
    so a sweep goes on from the trials made before, on this machine or another."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from pipeline.tune import restore_study

        restored = restore_study(config)
        if restored:
            log.info(f"tune: the study goes on from {restored} trials in {config.tune.history}")


def _finish_run(run_dir: str, stages: list[str], parent: str | None) -> str | None:
    """The finishing stages of one run; what went wrong, or None."""
    from omegaconf import OmegaConf

    from pipeline.errors import UserError, one_line

    if parent:
        os.environ[PARENT_ENV] = parent
    try:
        runner.run_stages(OmegaConf.load(Path(run_dir) / "config.yaml"), stages)
        return None
    except UserError as error:  # one failed run must not stop the others; it is reported
        return f"{error.label}: {one_line(str(error))}"
    except Exception as error:
        return one_line(repr(error))


class StudyCallback(Callback):
    """After a multirun with sweep.finish: the remaining stages of every job's run (sweep.finish_stages:
    real evaluation of the selected seeds, replay, for +sweep=paper the gap budget, metrics), in
    parallel; then, with sweep.report, the report."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            self._finish(config, sweep_dir)
        except Exception as error:  # Hydra would only warn: make the multirun fail visibly instead
            log.exception("the study's finishing phase failed")
            runner.record_failure(f"finishing phase: {error!r}", sweep_dir)
            runner.record_outcome("finishing phase", None, f"finishing phase: {error!r}", sweep_dir)

    @staticmethod
    def _finish(config: DictConfig, sweep_dir: Path) -> None:
        from joblib import Parallel, delayed

        sweep = config.sweep
        run_dirs = runner.job_run_dirs(sweep_dir)
        if sweep.finish and run_dirs:
            stages = list(sweep.finish_stages)
            log.info("finishing %d runs: %s", len(run_dirs), ", ".join(stages))
            errors = Parallel(n_jobs=config.hydra.launcher.get("n_jobs", 1))(
                delayed(_finish_run)(d, stages, os.environ.get(PARENT_ENV)) for d in run_dirs
            )
            for run_dir, error in zip(run_dirs, errors):
                job = f"finishing {', '.join(stages)}"
                runner.record_outcome(job, run_dir, error and f"finishing: {error}", sweep_dir)
                if error:
                    log.error("finishing %s failed: %s", run_dir, error)
                    runner.record_failure(f"finishing {run_dir}: {error}", sweep_dir)
        if sweep.report:
            from pipeline.stages.report import run_report

            run_report(config.paths.root, config.report.out_dir, config.report.robustness_glob)
