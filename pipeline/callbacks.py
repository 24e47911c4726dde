"""Hydra callbacks: a multirun opens one MLflow parent run and its jobs nest under it."""
from __future__ import annotations

import os
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from pipeline.tracking import PARENT_ENV, ensure_experiment, retry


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
        if getattr(self, "_run", None) is None:
            return
        client, run_id = self._run
        retry(client.set_terminated, run_id, "FINISHED")
        os.environ.pop(PARENT_ENV, None)
