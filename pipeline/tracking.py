"""MLflow tracking: one MLflow run per run folder, nested under a sweep's parent run.

The run id is kept in the run folder (`mlflow_run_id`), so a resumed or re-run stage logs into the
same MLflow run. A multirun's parent run id reaches the jobs through PIPELINE_MLFLOW_PARENT_RUN
(set by pipeline.callbacks.MlflowSweepCallback). SQLite is shared by parallel jobs: every call is
retried when the database is momentarily locked, and the first access, which creates the tables of a
fresh database, is made by one job at a time.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from pipeline.config import Config

PARENT_ENV = "PIPELINE_MLFLOW_PARENT_RUN"
RUN_ID_FILE = "mlflow_run_id"
log = logging.getLogger(__name__)


def retry(call: Callable, *args, attempts: int = 8, **kwargs):
    """Call an MLflow function, retrying on transient errors (SQLite 'database is locked')."""
    for attempt in range(attempts):
        try:
            return call(*args, **kwargs)
        except Exception as error:  # mlflow wraps sqlalchemy's OperationalError in MlflowException
            if attempt == attempts - 1 or "locked" not in str(error).lower() and "busy" not in str(error).lower():
                raise
            time.sleep(0.2 * (2**attempt) * (1 + random.random()))


def flatten(prefix: str, value: Any) -> dict[str, str]:
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            out |= flatten(f"{prefix}.{key}" if prefix else str(key), item)
        return out
    return {prefix: str(value)[:6000]}


def run_name(cfg: Config) -> str:
    return f"{cfg.task.name}/{cfg.action_space.name}/seed{cfg.seed}"


@contextlib.contextmanager
def _one_job_at_a_time(uri: str):
    """A lock file beside a SQLite database: two jobs that open a fresh one at once would both create
    its tables, and the second would fail ("duplicate column name"). Other stores need no lock."""
    if not uri.startswith("sqlite:///"):
        yield
        return
    with open(f"{uri.removeprefix('sqlite:///')}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def ensure_experiment(uri: str, name: str) -> str:
    import mlflow

    mlflow.set_tracking_uri(uri)
    with _one_job_at_a_time(uri):
        experiment = retry(mlflow.get_experiment_by_name, name)
    if experiment is not None:
        return experiment.experiment_id
    try:
        return retry(mlflow.create_experiment, name)
    except Exception:  # another job created it first
        return retry(mlflow.get_experiment_by_name, name).experiment_id


class Tracker:
    """Context manager around one MLflow run; every method is a no-op when tracking is disabled."""

    def __init__(self, cfg: Config, run_dir: Path):
        self.enabled = cfg.tracking.enabled
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.run_id: str | None = None

    def __enter__(self) -> Tracker:
        if not self.enabled:
            return self
        from mlflow.tracking import MlflowClient

        experiment_id = ensure_experiment(self.cfg.tracking.uri, self.cfg.tracking.experiment)
        self.client = MlflowClient(self.cfg.tracking.uri)
        id_file = self.run_dir / RUN_ID_FILE
        if id_file.exists():
            self.run_id = id_file.read_text().strip()
            retry(self.client.update_run, self.run_id, status="RUNNING")
        else:
            tags = {"task": self.cfg.task.name, "action_space": self.cfg.action_space.name, "seed": str(self.cfg.seed)}
            if os.environ.get(PARENT_ENV):
                tags["mlflow.parentRunId"] = os.environ[PARENT_ENV]
            run = retry(self.client.create_run, experiment_id, run_name=run_name(self.cfg), tags=tags)
            self.run_id = run.info.run_id
            self.run_dir.mkdir(parents=True, exist_ok=True)
            id_file.write_text(self.run_id)
            params = flatten("", OmegaConf.to_container(OmegaConf.structured(self.cfg), resolve=True))
            from mlflow.entities import Param

            items = [Param(k, v) for k, v in params.items()]
            for i in range(0, len(items), 100):
                retry(self.client.log_batch, self.run_id, params=items[i : i + 100])
        return self

    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        if not self.enabled:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, step or 0) for k, v in metrics.items() if v is not None and v == v]
        if items:
            retry(self.client.log_batch, self.run_id, metrics=items)

    def log_artifacts(self, path: Path, artifact_path: str | None = None) -> None:
        if not self.enabled:
            return
        path = Path(path)
        if path.is_dir():
            retry(self.client.log_artifacts, self.run_id, str(path), artifact_path)
        elif path.exists():
            retry(self.client.log_artifact, self.run_id, str(path), artifact_path)

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.enabled and self.run_id is not None:
            retry(self.client.set_terminated, self.run_id, "FAILED" if exc_type else "FINISHED")
