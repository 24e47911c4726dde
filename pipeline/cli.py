"""Command-line entry points: `python -m pipeline` (all configured stages) and
`python -m pipeline.stages.<name>` (one stage), both with Hydra's overrides and multirun.

Bad input (pipeline.errors.UserError: a config value, an output folder, the tracking store, a
run folder's files) ends in one line on stderr and exit status 2, before any work where it can be
seen before (`_precheck`); HYDRA_FULL_ERROR=1 shows the traceback instead. A run ends with its
summary table (pipeline.summary), a multirun with one over its runs."""
from __future__ import annotations

import logging
import os
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from pipeline import stages as stage_registry
from pipeline.callbacks import SWEEP, failed_jobs, record_failure, record_outcome
from pipeline.compose import CONF_DIR, normalize_overrides
from pipeline.config import Config, ConfigError, validate
from pipeline.errors import EXIT_BAD_INPUT, UserError, describe_hydra_error, one_line
from pipeline.tracking import Tracker

log = logging.getLogger("pipeline")
#: The run a single (not multi-) run of this process made: its summary is printed at the end.
FINISHED: dict[str, object] = {}
MULTIRUN_FLAGS = ("-m", "--multirun")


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
    """Validate and check the run's inputs (pipeline.preflight), then run the named stages
    (default: cfg.stages) into the run folder. Bad input raises UserError before any work."""
    from pipeline import preflight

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
    if _is_multirun():
        from pipeline.callbacks import record_job

        record_job(run_dir)
    with Tracker(cfg, run_dir) as tracker:
        # Inside the MLflow run, so that a multirun job refused here shows as FAILED there.
        preflight.check_stage_inputs(cfg, names, run_dir)
        for name in names:
            log.info("stage %s -> %s", name, run_dir)
            stage_registry.get(name)(cfg, run_dir, tracker)
    return run_dir


def _fail(error: UserError) -> None:
    """Bad input: one line on stderr, exit status 2 (the traceback with HYDRA_FULL_ERROR=1)."""
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        raise error
    print(f"{error.label}: {one_line(str(error))}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)


def _precheck(overrides: list[str], names: list[str] | None) -> None:
    """Bad input fails here, before Hydra creates any folder (hydra.run.dir lies inside the run
    folder) and before any work: the config of the run is composed, validated and its inputs
    checked (pipeline.preflight). Of a multirun, one job per swept value is composed and validated,
    and its output folder and tracking store checked; what lies in each job's own run folder is
    checked as the job starts, so that one job's missing file fails that job and the sweep goes on."""
    flags = {o for o in overrides if o.startswith("-")}
    if flags - set(MULTIRUN_FLAGS):  # --cfg, --help, --info, ...: Hydra's own
        return
    from pipeline import preflight

    plain = [o for o in overrides if not o.startswith("-")]
    try:
        multirun, configs = _configs(plain, multirun=bool(flags))
        for job, cfg in configs:
            try:
                if not multirun:
                    preflight.check_run(cfg, names or cfg.stages)
                else:
                    preflight.check_output(cfg)
                    preflight.check_tracking(cfg.tracking.enabled, cfg.tracking.uri)
            except UserError as error:
                raise _in_job(error, job, plain) if multirun else error
    except UserError as error:
        _fail(error)


def _compose(overrides: list[str], hydra_config: bool = False) -> DictConfig:
    """The composed config (with Hydra's settings if asked); Hydra's errors as ConfigError."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException

    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose(config_name="config", overrides=overrides, return_hydra_config=hydra_config)
    except HydraException as error:
        raise ConfigError(describe_hydra_error(error, overrides)) from error


def _configs(overrides: list[str], multirun: bool) -> tuple[bool, list[tuple[list[str], Config]]]:
    """Whether this is a multirun, and the validated configs to check: the run's, or for a multirun
    (basic sweeper) those of a few jobs that between them hold every swept value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException
    from omegaconf import open_dict

    parser = OverridesParser.create()
    try:
        parsed = parser.parse_overrides(overrides)
    except HydraException as error:
        raise ConfigError(describe_hydra_error(error, overrides)) from error
    swept = any(o.is_sweep_override() for o in parsed)
    base = _compose([o.input_line for o in parsed if not o.is_sweep_override()], hydra_config=True)
    multirun = multirun or str(base.hydra.mode) in ("MULTIRUN", "RunMode.MULTIRUN")
    if not multirun:
        with open_dict(base):
            del base["hydra"]
        return False, [(overrides, validate(_compose(overrides) if swept else base))]
    if not str(base.hydra.sweeper.get("_target_", "")).endswith("BasicSweeper"):
        # Another sweeper (e.g. Optuna) chooses the swept values as it goes: check the fixed ones.
        fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
        with open_dict(base):
            del base["hydra"]
        return True, [(fixed, validate(base))]
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    params = [f"{key}={value}" for key, value in (base.hydra.sweeper.get("params") or {}).items()]
    try:
        (jobs,) = BasicSweeper.split_arguments(parser.parse_overrides(params + overrides), None)
    except HydraException as error:
        raise ConfigError(describe_hydra_error(error, overrides)) from error
    covered: set[str] = set()
    chosen = []
    for job in jobs:
        if set(job) - covered:
            try:
                chosen.append((job, validate(_compose(job))))
            except UserError as error:
                raise _in_job(error, job, overrides)
            covered |= set(job)
    return True, chosen


def _in_job(error: UserError, job: list[str], overrides: list[str]) -> UserError:
    """The error of one job of a multirun, named by the job's swept values."""
    swept = [o for o in job if o not in overrides]
    if swept:
        error.args = (f"{error} (in the job {' '.join(swept)})",)
    return error


def _entry(names: list[str] | None):
    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:])]
    _precheck(sys.argv[1:], names)

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
    def main(dcfg: DictConfig):
        multirun = _is_multirun()
        run_dir = OmegaConf.select(dcfg, "paths.run_dir", throw_on_resolution_failure=False)
        try:
            if dcfg.sweep.name == "tune":  # an Optuna trial over tune.spaces: its objective goes to the sweeper
                from pipeline.tune import run_trial

                return run_trial(dcfg)
            run_dir = run_stages(dcfg, names)
        except UserError as error:
            if not multirun:
                _fail(error)
            print(f"{error.label}: {one_line(str(error))}", file=sys.stderr)
            record_failure(f"{_job_name()}: {error.label}: {one_line(str(error))}")
            record_outcome(_job_name(), run_dir, f"{error.label}: {one_line(str(error))}")
            return
        except Exception as error:
            if not multirun:
                raise
            # A failed job is marked FAILED in MLflow (by the Tracker) and logged; the sweep goes on.
            log.error("job failed:\n%s", traceback.format_exc())
            record_failure(f"{_job_name()}: {error!r}")
            record_outcome(_job_name(), run_dir, one_line(repr(error)))
            return
        if multirun:
            record_outcome(_job_name(), run_dir, None)
        else:
            cfg = validate(dcfg)
            FINISHED.update(run_dir=run_dir, cfg=cfg, stages=list(names or cfg.stages))

    main()
    _print_summary()
    failures = failed_jobs()
    if failures:
        print(f"{len(failures)} part(s) of the multirun failed:\n  " + "\n  ".join(failures), file=sys.stderr)
        sys.exit(1)


def _print_summary() -> None:
    from pipeline import summary

    if FINISHED:
        cfg: Config = FINISHED["cfg"]  # type: ignore[assignment]
        print(summary.for_run(Path(FINISHED["run_dir"]), cfg.tracking, FINISHED["stages"]), flush=True)
    elif "dir" in SWEEP:
        print(summary.for_sweep(SWEEP["dir"], SWEEP.get("tracking")), flush=True)


def main() -> None:
    _entry(None)


def stage_main(name: str) -> None:
    _entry([name])
