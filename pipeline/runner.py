"""Running a run's stages, and a multirun's bookkeeping in its sweep folder.

What the CLI, the Hydra callbacks and the tuner share lives here, so that none of them imports the
others. A multirun's state is only in its sweep folder (which jobs ran, how each ended), never in
this process, so parallel jobs, callbacks and the CLI read the same record.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from pipeline import stages as stage_registry
from pipeline.config import ConfigError, validate

log = logging.getLogger("pipeline")

FAILURES = "failed_jobs.txt"
#: One JSON line per job (and per run the finishing phase completes): job, run_dir, error.
OUTCOMES = "outcomes.jsonl"
#: The run folder of each job, one a line, for the study's finishing phase.
RUN_LIST = "run_dirs.txt"


def save_config(dcfg: DictConfig, run_dir: Path) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    resolved = OmegaConf.to_container(dcfg, resolve=True)
    resolved.pop("hydra", None)
    OmegaConf.save(OmegaConf.create(resolved), run_dir / "config.yaml")


def run_stages(dcfg: DictConfig, names: list[str] | None = None, sweep_dir: Path | None = None) -> Path:
    """Validate and check the run's inputs (pipeline.preflight), then run the named stages
    (default: cfg.stages) into the run folder; a job of a multirun notes its run folder in
    `sweep_dir`. Bad input raises UserError before any work."""
    from pipeline import preflight
    from pipeline.tracking import Tracker

    cfg = validate(dcfg)
    names = list(names or cfg.stages)
    bad = [n for n in names if n not in stage_registry.ORDER]
    if bad:
        raise ConfigError(f"unknown stages {bad}; valid: {', '.join(stage_registry.ORDER)}")
    run_dir = Path(cfg.paths.run_dir)
    preflight.check_output(cfg)
    preflight.check_tracking(cfg.tracking.enabled, cfg.tracking.uri)
    preflight.check_run_folder(cfg, run_dir)
    save_config(dcfg, run_dir)
    if sweep_dir is not None:
        record_job(run_dir, sweep_dir)
    with Tracker(cfg, run_dir) as tracker:
        # Inside the MLflow run, so that a multirun job refused here shows as FAILED there.
        preflight.check_stage_inputs(cfg, names, run_dir)
        for name in names:
            log.info("stage %s -> %s", name, run_dir)
            stage_registry.get(name)(cfg, run_dir, tracker)
    return run_dir


def _append(path: Path, line: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:  # one short append per job: atomic with O_APPEND
        f.write(line + "\n")


def clear_sweep(sweep_dir: Path) -> None:
    """A rerun of a sweep starts with a clean slate."""
    for name in (FAILURES, OUTCOMES):
        (Path(sweep_dir) / name).unlink(missing_ok=True)


def record_failure(description: str, sweep_dir: Path) -> None:
    """A multirun job, or the study's finishing phase, failed: note it in the sweep folder."""
    _append(Path(sweep_dir) / FAILURES, description.replace("\n", " "))


def record_outcome(job: str, run_dir, error: str | None, sweep_dir: Path) -> None:
    """A multirun job (or the finishing phase of one run) ended: how, for the summary."""
    line = {"job": job, "run_dir": str(run_dir) if run_dir else None, "error": error and error[:1500]}
    _append(Path(sweep_dir) / OUTCOMES, json.dumps(line))


def record_job(run_dir, sweep_dir: Path) -> None:
    """A multirun job's run folder, for the study's finishing phase."""
    _append(Path(sweep_dir) / RUN_LIST, str(Path(run_dir).resolve()))


def outcomes(sweep_dir: Path) -> list[dict]:
    path = Path(sweep_dir) / OUTCOMES
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def failed_jobs(sweep_dir: Path) -> list[str]:
    """What failed in the multirun of `sweep_dir` (the CLI exits non-zero if anything did)."""
    path = Path(sweep_dir) / FAILURES
    return path.read_text().splitlines() if path.exists() else []


def job_run_dirs(sweep_dir: Path) -> list[str]:
    listing = Path(sweep_dir) / RUN_LIST
    return sorted(set(listing.read_text().split())) if listing.exists() else []


def hydra_sweep_dir() -> Path | None:
    """The sweep folder of the multirun this process runs a job of (None outside a multirun)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        config = HydraConfig.get()
    except ValueError:
        return None
    return Path(config.sweep.dir) if config.mode == RunMode.MULTIRUN else None
