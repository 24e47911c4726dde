"""Hydra callbacks: a multirun opens one MLflow parent run and its jobs nest under it; each job's
outcome is noted in the sweep folder for the summary the CLI prints at the end."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pipeline.tracking import PARENT_ENV, ensure_experiment, retry

FAILURES = "failed_jobs.txt"
#: One JSON line per job (and per run the finishing phase completes): job, run_dir, error.
OUTCOMES = "outcomes.jsonl"
#: The sweep folder of the multirun this process launched (set when it starts).
SWEEP: dict[str, Path] = {}


def record_failure(description: str, sweep_dir: Path | None = None) -> None:
    """A multirun job, or the study's finishing phase, failed: note it in the sweep folder."""
    if sweep_dir is None:
        from hydra.core.hydra_config import HydraConfig

        sweep_dir = Path(HydraConfig.get().sweep.dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    with open(sweep_dir / FAILURES, "a") as f:
        f.write(description.replace("\n", " ") + "\n")


def record_outcome(job: str, run_dir, error: str | None, sweep_dir: Path | None = None) -> None:
    """A multirun job (or the finishing phase of one run) ended: how, for the summary."""
    if sweep_dir is None:
        from hydra.core.hydra_config import HydraConfig

        sweep_dir = Path(HydraConfig.get().sweep.dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    line = json.dumps({"job": job, "run_dir": str(run_dir) if run_dir else None, "error": error and error[:1500]})
    with open(sweep_dir / OUTCOMES, "a") as f:  # one short append per job: atomic with O_APPEND
        f.write(line + "\n")


def outcomes(sweep_dir: Path) -> list[dict]:
    path = Path(sweep_dir) / OUTCOMES
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def failed_jobs() -> list[str]:
    """What failed in the multirun this process launched (the CLI exits non-zero if anything did)."""
    path = SWEEP.get("dir", Path("/nonexistent")) / FAILURES
    return path.read_text().splitlines() if path.exists() else []


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        SWEEP["dir"] = Path(config.hydra.sweep.dir)
        SWEEP["tracking"] = config.tracking
        for name in (FAILURES, OUTCOMES):  # a rerun of a sweep starts with a clean slate
            (SWEEP["dir"] / name).unlink(missing_ok=True)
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
        retry(client.set_terminated, run_id, "FAILED" if failed_jobs() else "FINISHED")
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
    """The finishing stages of one run; what went wrong, or None."""
    from omegaconf import OmegaConf

    from pipeline.cli import run_stages
    from pipeline.errors import UserError, one_line

    if parent:
        os.environ[PARENT_ENV] = parent
    try:
        run_stages(OmegaConf.load(Path(run_dir) / "config.yaml"), stages)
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
        import logging

        log = logging.getLogger("pipeline.study")
        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            self._finish(config, sweep_dir, log)
        except Exception as error:  # Hydra would only warn: make the multirun fail visibly instead
            log.exception("the study's finishing phase failed")
            record_failure(f"finishing phase: {error!r}", sweep_dir)
            record_outcome("finishing phase", None, f"finishing phase: {error!r}", sweep_dir)

    @staticmethod
    def _finish(config: DictConfig, sweep_dir: Path, log) -> None:
        from joblib import Parallel, delayed

        sweep = config.sweep
        listing = sweep_dir / RUN_LIST
        run_dirs = sorted(set(listing.read_text().split())) if listing.exists() else []
        if sweep.finish and run_dirs:
            log.info("finishing %d runs: %s", len(run_dirs), ", ".join(sweep.finish_stages))
            errors = Parallel(n_jobs=config.hydra.launcher.get("n_jobs", 1))(
                delayed(_finish_run)(d, list(sweep.finish_stages), os.environ.get(PARENT_ENV)) for d in run_dirs)
            for run_dir, error in zip(run_dirs, errors):
                record_outcome(f"finishing {', '.join(sweep.finish_stages)}", run_dir, error and f"finishing: {error}", sweep_dir)
                if error:
                    log.error("finishing %s failed: %s", run_dir, error)
                    record_failure(f"finishing {run_dir}: {error}", sweep_dir)
        if sweep.report:
            from pipeline.stages.report import run_report

            run_report(config.paths.root, config.report.out_dir, config.report.robustness_glob)
