"""What a run needs beyond valid config values, checked before any work and without writing
anything: an output folder it can write, a tracking store it can reach, a run folder of its own
setup, and the files each of its stages reads (made by an earlier stage, readable, of this setup).
Every check raises UserError naming the bad value or file and what to do."""

from __future__ import annotations

import functools
import os
import socket
import tempfile
from pathlib import Path
from urllib.parse import urlparse

from pipeline import stages
from pipeline.config import Config
from pipeline.errors import UserError, one_line

#: Seconds to wait for a tracking server to accept a connection.
CONNECT_TIMEOUT = 3.0


def check_run(cfg: Config, names: list[str]) -> None:
    """Every check for running stages `names` of cfg."""
    run_dir = Path(cfg.paths.run_dir)
    check_output(cfg)
    check_tracking(cfg.tracking.enabled, cfg.tracking.uri)
    check_run_folder(cfg, run_dir)
    check_stage_inputs(cfg, list(names), run_dir)


def check_output(cfg: Config) -> None:
    root, run_dir = Path(cfg.paths.root), Path(cfg.paths.run_dir)
    inside = run_dir.absolute().is_relative_to(root.absolute())
    writable_folder(run_dir, f"paths.root={root}" if inside else f"paths.run_dir={run_dir}")


def writable_folder(path: Path, what: str) -> None:
    """`path` is a folder that exists or can be made, and can be written; `what` names the value."""
    existing = Path(os.path.abspath(path))
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"{what}: {existing} is a file, not a folder; choose another folder or move the file")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".write-test-", dir=existing))
    except OSError as error:
        raise UserError(
            f"{what} cannot be {'written' if existing == Path(os.path.abspath(path)) else 'created'}: "
            f"writing in {existing} fails ({error.strerror}); choose a folder you can write, e.g. paths.root=outputs"
        ) from error


@functools.lru_cache(maxsize=8)
def check_tracking(enabled: bool, uri: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """The MLflow store of tracking.uri is one MLflow knows, and can be reached or created."""
    if not enabled:
        return
    from mlflow.exceptions import MlflowException
    from mlflow.tracking._tracking_service.utils import _tracking_store_registry as registry
    from mlflow.utils.uri import get_uri_scheme

    try:
        registry.get_store_builder(uri)
    except MlflowException as error:
        schemes = ", ".join(f"{s}://" for s in registry._registry if s and s not in ("file",))
        raise UserError(
            f"tracking.uri={uri!r} is not a store MLflow knows (its scheme {urlparse(uri).scheme!r} is unknown); "
            f"valid: a folder, file:FOLDER, {schemes}; e.g. tracking.uri=sqlite:///mlflow.db, or tracking=none"
        ) from error
    scheme = get_uri_scheme(uri)
    if scheme in ("", "file"):
        from mlflow.utils.file_utils import local_file_uri_to_path

        writable_folder(Path(local_file_uri_to_path(uri)), f"tracking.uri={uri}")
    elif scheme == "sqlite":
        _check_sqlite(uri)
    elif scheme in ("http", "https"):
        _check_server(uri, scheme, timeout)


def _check_sqlite(uri: str) -> None:
    from sqlalchemy.engine import make_url

    database = make_url(uri).database
    if not database or database == ":memory:":
        return
    path = Path(database)
    if path.exists() and not path.is_file():
        raise UserError(
            f"tracking.uri={uri}: {path} is a folder, not an SQLite file; name a file, e.g. sqlite:///mlflow.db"
        )
    if not path.absolute().parent.is_dir():
        raise UserError(
            f"tracking.uri={uri}: the folder {path.absolute().parent} does not exist (SQLite does not create "
            f"folders); create it or use e.g. tracking.uri=sqlite:///mlflow.db"
        )
    if not path.exists():
        writable_folder(path.absolute().parent, f"tracking.uri={uri}")


def _check_server(uri: str, scheme: str, timeout: float) -> None:
    parsed = urlparse(uri)
    host, port = parsed.hostname, parsed.port or (443 if scheme == "https" else 80)
    if not host:
        raise UserError(f"tracking.uri={uri!r} names no host; e.g. tracking.uri=http://127.0.0.1:5000")
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as error:
        reason = "no answer" if isinstance(error, socket.timeout) else (error.strerror or str(error))
        raise UserError(
            f"tracking.uri={uri}: no MLflow server at {host}:{port} ({reason} within {timeout:g} s); start one "
            f"(mlflow server --host {host} --port {port}) or use tracking.uri=sqlite:///mlflow.db or tracking=none"
        ) from error


def check_run_folder(cfg: Config, run_dir: Path) -> None:
    """A run folder that exists holds a run of this task, action space and seed."""
    saved = run_dir / "config.yaml"
    if not saved.is_file():
        return
    from omegaconf import OmegaConf

    try:
        old = OmegaConf.load(saved)
        theirs = {key: OmegaConf.select(old, path) for key, path in _IDENTITY.items()}
    except Exception as error:
        raise UserError(
            f"{saved} is not a run's config ({one_line(str(error))[:120]}); delete {run_dir} "
            f"or choose another paths.root"
        ) from error
    ours = {key: OmegaConf.select(OmegaConf.structured(cfg), path) for key, path in _IDENTITY.items()}
    if theirs != ours:
        raise UserError(
            f"{run_dir} holds the run {_describe(theirs)} (its config.yaml), not {_describe(ours)}; "
            f"choose another paths.root or paths.run_dir, or delete the folder"
        )


_IDENTITY = {"task": "task.name", "action_space": "action_space.name", "seed": "seed"}


def _describe(identity: dict) -> str:
    return " ".join(f"{key}={value}" for key, value in identity.items())


def check_stage_inputs(cfg: Config, names: list[str], run_dir: Path) -> None:
    """Each stage finds the files it reads, made by an earlier stage now or before, and they are
    readable and of this setup."""
    made: set[str] = set()
    have = lambda filename: filename in made or (run_dir / filename).is_file()  # noqa: E731
    for position, name in enumerate(names):
        for filename in stages.inputs(name, cfg.real.backend):
            if have(filename):
                continue
            maker = stages.maker(filename)
            if maker in names[position + 1 :]:
                raise UserError(
                    f"stages={names}: {name} reads {filename}, which {maker} makes after it; "
                    f"list stages in the order {', '.join(stages.ORDER)}"
                )
            raise UserError(
                f"stage {name} needs {run_dir / filename}, which stage {maker} makes: run {maker} first "
                f"(stages=[{maker},{name}] with the same overrides)"
            )
        if name == "metrics" and not any(have(f) for f in stages.METRICS_SOURCES):
            raise UserError(
                f"stage metrics has nothing to compute from in {run_dir} (none of "
                f"{', '.join(stages.METRICS_SOURCES)}): run the stages before it first"
            )
        if name == "eval_real":
            _check_real_inputs(cfg, run_dir, own_trained=have("train.csv"))
        made |= set(stages.OUTPUTS[name])
    _check_checkpoint(cfg, names, run_dir)


def _check_real_inputs(cfg: Config, run_dir: Path, own_trained: bool) -> None:
    k = cfg.real.select_top_k
    if k is not None:
        for seed in cfg.real.select_seeds:
            log = run_dir.parent / f"seed{seed}" / "train.csv"
            if not (seed == cfg.seed and own_trained) and not log.is_file():
                raise UserError(
                    f"real.select_top_k={k} picks the best of seeds {list(cfg.real.select_seeds)} and needs "
                    f"every one trained; {log} is missing: train it first, or set real.select_top_k=null"
                )
    if cfg.real.backend == "log":
        from pipeline.envs.factory import make_action_space
        from pipeline.trajectories import read_trajectories

        try:
            read_trajectories(cfg.real.log_path, cfg.task.name, make_action_space(cfg).dim, finite=True)
        except UserError as error:
            raise UserError(f"real.log_path={cfg.real.log_path}: {error}") from error


def _check_checkpoint(cfg: Config, names: list[str], run_dir: Path) -> None:
    """An existing checkpoint is readable and of this setup: train resumes it, the evaluations load it."""
    path = run_dir / "checkpoint.pt"
    if not path.exists():
        return
    if "train" in names:
        from pipeline import checkpoint

        saved = checkpoint.load(path)["fingerprint"]
        from pipeline.rl.ppo import fingerprint

        if saved != fingerprint(cfg):
            raise UserError(
                f"{run_dir} holds a checkpoint of another setup (task, action space, controller, sim, dr, seed "
                f"or the simulation's state layout differ from this config's), which train would resume; "
                f"delete the folder or choose another paths.root to start afresh"
            )
    elif any(path.name in stages.inputs(name, cfg.real.backend) for name in names):
        from pipeline.evaluation import load_policy

        load_policy(cfg, run_dir)
