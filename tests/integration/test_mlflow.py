"""MLflow tracking of a Hydra multirun: parallel joblib jobs share one SQLite store; each
job is one run named <task>/<action_space>/seed<k> nested under the sweep's parent run, with the
resolved config as params, ER as a step metric over frames, the final metrics and the run folder as
artifacts. A job that fails ends its MLflow run FAILED and the other jobs still finish."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest
from mlflow.tracking import MlflowClient
from pipeline_runs import RUN_FILES, TINY, cli, output

pytestmark = pytest.mark.integration

SPACES = ("jv", "cv", "jp", "oi_delta_jv")
PARENT = "mlflow.parentRunId"


def _runs(client: MlflowClient, experiment: str):
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None, f"no MLflow experiment {experiment!r}"
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    parents = [r for r in runs if PARENT not in r.data.tags]
    children = [r for r in runs if PARENT in r.data.tags]
    return parents, children


def _artifacts(client: MlflowClient, run_id: str, path: str | None = None) -> dict[str, int]:
    out = {}
    for info in client.list_artifacts(run_id, path):
        if info.is_dir:
            out |= _artifacts(client, run_id, info.path)
        else:
            out[info.path] = info.file_size
    return out


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """One multirun of 4 jobs, 4 at a time, into one SQLite store."""
    tmp = tmp_path_factory.mktemp("mlflow_sweep")
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    result = cli(
        [
            "-m",
            f"action_space={','.join(SPACES)}",
            "seed=0",
            "hydra.launcher.n_jobs=4",
            f"tracking.uri={uri}",
            f"paths.root={tmp / 'out'}",
            "sim.n_threads=1",
            *TINY,
        ],
        cwd=tmp,
        timeout=420,
    )
    assert result.returncode == 0, output(result)
    return tmp, uri, result


def test_sweep_jobs_are_nested_finished_runs(sweep):
    tmp, uri, result = sweep
    client = MlflowClient(uri)
    parents, children = _runs(client, "action-space-study")
    assert len(parents) == 1, [r.info.run_name for r in parents]
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert sorted(r.info.run_name for r in children) == sorted(f"reach/{s}/seed0" for s in SPACES), output(result)
    for run in children:
        assert run.data.tags[PARENT] == parent.info.run_id
        assert run.info.status == "FINISHED", run.info.run_name


@pytest.mark.parametrize("space", SPACES)
def test_run_holds_config_curve_metrics_and_artifacts(sweep, space):
    tmp, uri, _ = sweep
    client = MlflowClient(uri)
    _, children = _runs(client, "action-space-study")
    (run,) = [r for r in children if r.info.run_name == f"reach/{space}/seed0"]
    run_dir = tmp / "out" / "runs" / "reach" / space / "seed0"

    # Params: the resolved config.
    params = run.data.params
    assert params["action_space.name"] == space and params["task.name"] == "reach" and params["seed"] == "0"
    assert params["train.frames"] == "2048" and params["task.ppo.n_envs"] == "16" and params["sim.n_threads"] == "1"
    assert params["paths.run_dir"] == str(run_dir)

    # ER curve: one point per iteration that finished episodes, stepped by frames.
    train = pd.read_csv(run_dir / "train.csv").dropna(subset=["er_mean"])
    history = sorted(client.get_metric_history(run.info.run_id, "er_mean"), key=lambda m: m.step)
    assert [m.step for m in history] == list(train["frames"])
    assert [m.value for m in history] == pytest.approx(list(train["er_mean"]), rel=1e-6)

    # Final metrics: those of metrics.json, the per-constraint ECV included.
    metrics = json.loads((run_dir / "metrics.json").read_text())
    logged = run.data.metrics
    for key in ("sr_sim", "sr_real", "ecv_sim", "ecv_real", "nte_sim", "nte_real", "ote_rad", "ote_m", "er_final"):
        assert metrics[key] is not None
        assert logged[key] == pytest.approx(metrics[key], rel=1e-9), key
    for name, value in metrics["ecv_breakdown_real"].items():
        assert logged[f"ecv_real.{name}"] == pytest.approx(value)

    # Artifacts: the run folder's files, as written.
    artifacts = _artifacts(client, run.info.run_id)
    for name in RUN_FILES:
        assert name in artifacts, f"{name} not logged; got {sorted(artifacts)}"
        assert artifacts[name] == (run_dir / name).stat().st_size, name


def test_failed_job_is_marked_failed_and_others_finish(sweep, tmp_path):
    """Two jobs on the `log` backend: jv's log exists (the sweep's own twin trajectories), cv's does
    not, so the cv job fails in eval_real."""
    src, uri, _ = sweep
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(src / "out" / "runs" / "reach" / "jv" / "seed0" / "eval_real.parquet", logs / "jv.parquet")
    result = cli(
        [
            "-m",
            "action_space=jv,cv",
            "hydra.launcher.n_jobs=2",
            "stages=[eval_real,replay,metrics]",
            "real=log",
            f"real.log_path={logs}/${{action_space.name}}.parquet",
            f"tracking.uri={uri}",
            "tracking.experiment=failing",
            f"paths.root={tmp_path / 'out'}",
            "sim.n_threads=1",
            *TINY,
        ],
        cwd=tmp_path,
        timeout=300,
    )
    client = MlflowClient(uri)
    parents, children = _runs(client, "failing")
    status = {r.info.run_name: r.info.status for r in children}
    assert status == {"reach/jv/seed0": "FINISHED", "reach/cv/seed0": "FAILED"}, output(result)
    assert len(parents) == 1 and all(r.data.tags[PARENT] == parents[0].info.run_id for r in children)
    # The sweep went on, but it did fail: the parent run says so and the command exits non-zero.
    assert parents[0].info.status == "FAILED"
    assert result.returncode == 1, output(result)
    text = result.stdout + result.stderr
    assert "cv.parquet" in text, output(result)  # the failure is reported, naming the missing file
    # The job that succeeded computed its metrics from the log.
    finished = json.loads((tmp_path / "out" / "runs" / "reach" / "jv" / "seed0" / "metrics.json").read_text())
    original = json.loads((src / "out" / "runs" / "reach" / "jv" / "seed0" / "metrics.json").read_text())
    assert finished["ote_rad"] == pytest.approx(original["ote_rad"], rel=1e-9)
    assert not (tmp_path / "out" / "runs" / "reach" / "cv" / "seed0" / "metrics.json").exists()
    # The summary at the end: both runs, the failed one with why, and the command that shows them.
    summary = result.stdout[result.stdout.index("2 runs, 1 failed") :]
    assert "reach/jv/seed0  ok" in summary and "reach/cv/seed0  FAILED" in summary, summary
    assert (
        f"reach/cv/seed0: error: real.log_path={logs}/cv.parquet: trajectory file {logs}/cv.parquet does not exist"
        in summary
    )
    assert f"mlflow ui --backend-store-uri {uri}" in summary, summary


def _open_store(uri: str, barrier) -> str:
    from pipeline.tracking import ensure_experiment

    barrier.wait()  # every job opens the fresh database at the same moment
    return ensure_experiment(uri, "together")


def test_jobs_that_open_a_fresh_sqlite_store_at_once_all_get_the_experiment(tmp_path):
    """Two pipelines started together in one folder both create the tables of its new mlflow.db; without
    the lock in pipeline.tracking one of them failed with 'duplicate column name'."""
    import multiprocessing

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    context = multiprocessing.get_context("fork")  # mlflow is imported already: the jobs start at once
    with context.Manager() as manager:
        barrier = manager.Barrier(2)
        with context.Pool(2) as pool:
            ids = pool.starmap(_open_store, [(uri, barrier)] * 2)
    assert len(set(ids)) == 1
