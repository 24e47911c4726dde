"""Command-line entry points: `python -m pipeline` (all configured stages) and
`python -m pipeline.stages.<name>` (one stage), both with Hydra's overrides and multirun."""
from __future__ import annotations

import logging
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from pipeline import stages as stage_registry
from pipeline.callbacks import failed_jobs, record_failure
from pipeline.compose import CONF_DIR, normalize_overrides
from pipeline.config import ConfigError, validate
from pipeline.tracking import Tracker

log = logging.getLogger("pipeline")


def _job_name() -> str:
    return " ".join(HydraConfig.get().overrides.task)


def _is_multirun() -> bool:
    try:
        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:
        return False


def save_config(dcfg: DictConfig, run_dir: Path) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    resolved = OmegaConf.to_container(dcfg, resolve=True)
    resolved.pop("hydra", None)
    OmegaConf.save(OmegaConf.create(resolved), run_dir / "config.yaml")


def run_stages(dcfg: DictConfig, names: list[str] | None = None) -> Path:
    """Validate, then run the named stages (default: cfg.stages) into the run folder."""
    cfg = validate(dcfg)
    names = list(names or cfg.stages)
    bad = [n for n in names if n not in stage_registry.ORDER]
    if bad:
        raise ConfigError(f"unknown stages {bad}; valid: {', '.join(stage_registry.ORDER)}")
    run_dir = Path(cfg.paths.run_dir)
    save_config(dcfg, run_dir)
    if _is_multirun():
        from pipeline.callbacks import record_job

        record_job(run_dir)
    with Tracker(cfg, run_dir) as tracker:
        for name in names:
            log.info("stage %s -> %s", name, run_dir)
            stage_registry.get(name)(cfg, run_dir, tracker)
    return run_dir


def _precheck(overrides: list[str]) -> None:
    """A single run's bad input fails here, before Hydra creates its output folder (hydra.run.dir
    lies inside the run folder). Composition errors (an unknown group option) and multiruns are
    left to Hydra, which reports the first with the valid choices and validates each job."""
    if any(o.startswith("-") for o in overrides):  # -m, --cfg, --help, ...
        return
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            dcfg = compose(config_name="config", overrides=overrides, return_hydra_config=True)
    except Exception:
        return
    if str(dcfg.hydra.mode) in ("MULTIRUN", "RunMode.MULTIRUN"):
        return
    with open_dict(dcfg):
        del dcfg["hydra"]
    try:
        validate(dcfg)
    except ConfigError as error:
        print(f"config error: {error}", file=sys.stderr)
        sys.exit(2)


def _entry(names: list[str] | None):
    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:])]
    _precheck(sys.argv[1:])

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
    def main(dcfg: DictConfig):
        try:
            run_stages(dcfg, names)
        except ConfigError as error:
            # Bad input: say so plainly, before any work, and fail the job.
            print(f"config error: {error}", file=sys.stderr)
            if not _is_multirun():
                sys.exit(2)
            record_failure(f"{_job_name()}: config error: {error}")
        except Exception as error:
            if not _is_multirun():
                raise
            # A failed job is marked FAILED in MLflow (by the Tracker) and logged; the sweep goes on.
            log.error("job failed:\n%s", traceback.format_exc())
            record_failure(f"{_job_name()}: {error!r}")

    main()
    failures = failed_jobs()
    if failures:
        print(f"{len(failures)} part(s) of the multirun failed:\n  " + "\n  ".join(failures), file=sys.stderr)
        sys.exit(1)


def main() -> None:
    _entry(None)


def stage_main(name: str) -> None:
    _entry([name])
