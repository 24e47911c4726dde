"""Hydra callbacks: a multirun opens one MLflow parent run and its jobs nest under it."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pipeline.tracking import PARENT_ENV, ensure_experiment, retry

FAILURES = "failed_jobs.txt"
#: The failed jobs of the last multirun in this process (the CLI exits non-zero when there are any).
FAILED_JOBS: list[str] = []


def record_failure(description: str) -> None:
    """Called by a multirun job that failed: note it in the sweep folder."""
    from hydra.core.hydra_config import HydraConfig

    sweep_dir = Path(HydraConfig.get().sweep.dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    with open(sweep_dir / FAILURES, "a") as f:
        f.write(description.replace("\n", " ") + "\n")


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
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
        failures = Path(config.hydra.sweep.dir) / FAILURES
        FAILED_JOBS[:] = failures.read_text().splitlines() if failures.exists() else []
        if getattr(self, "_run", None) is None:
            return
        client, run_id = self._run
        retry(client.set_terminated, run_id, "FAILED" if FAILED_JOBS else "FINISHED")
        os.environ.pop(PARENT_ENV, None)


RUN_LIST = "run_dirs.txt"


def record_job(run_dir) -> None:
    """Called by each multirun job: note its run folder in the sweep folder for StudyCallback."""
    from hydra.core.hydra_config import HydraConfig

    try:
        sweep_dir = Path(HydraConfig.get().sweep.dir)
    except ValueError:
        return
    sweep_dir.mkdir(parents=True, exist_ok=True)
    with open(sweep_dir / RUN_LIST, "a") as f:  # one short append per job: atomic with O_APPEND
        f.write(f"{Path(run_dir).resolve()}\n")


def _finish_run(run_dir: str, stages: list[str], parent: str | None) -> str | None:
    from omegaconf import OmegaConf

    from pipeline.cli import run_stages

    if parent:
        os.environ[PARENT_ENV] = parent
    try:
        run_stages(OmegaConf.load(Path(run_dir) / "config.yaml"), stages)
        return None
    except Exception as error:  # one failed run must not stop the others; it is reported
        return f"{run_dir}: {error!r}"


class StudyCallback(Callback):
    """After a multirun with sweep.finish: the remaining stages of every job's run (real evaluation
    of the selected seeds, replay, metrics), in parallel; then, with sweep.report, the report."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        import logging

        from joblib import Parallel, delayed

        log = logging.getLogger("pipeline.study")
        sweep = config.get("sweep", {})
        listing = Path(config.hydra.sweep.dir) / RUN_LIST
        run_dirs = sorted(set(listing.read_text().split())) if listing.exists() else []
        if sweep.get("finish", False) and run_dirs:
            log.info("finishing %d runs: %s", len(run_dirs), ", ".join(sweep.finish_stages))
            errors = Parallel(n_jobs=config.hydra.launcher.get("n_jobs", 1))(
                delayed(_finish_run)(d, list(sweep.finish_stages), os.environ.get(PARENT_ENV)) for d in run_dirs)
            for error in filter(None, errors):
                log.error("finishing failed: %s", error)
        if sweep.get("report", False):
            from pipeline.stages.report import run_report

            run_report(config.paths.root, config.report.out_dir, config.report.robustness_glob)
