"""Command-line entry points: `python -m pipeline` (all configured stages) and
`python -m pipeline.stages.<name>` (one stage), both with Hydra's overrides and multirun.

Bad input (pipeline.errors.UserError) ends in one line on stderr and exit status 2, before any work
where it can be seen before (`_precheck`); HYDRA_FULL_ERROR=1 shows the traceback instead. A run
ends with its summary table (pipeline.summary), a multirun with one over its runs."""

from __future__ import annotations

import logging
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pipeline import runner
from pipeline.compose import CONF_DIR, compose_checked, describe_hydra_error, normalize_overrides
from pipeline.config import Config, ConfigError, validate
from pipeline.errors import UserError, exit_with, one_line
from pipeline.runner import run_stages

__all__ = ["main", "run_stages", "stage_main"]  # run_stages: scripts that call the stages in process

log = logging.getLogger("pipeline")
MULTIRUN_FLAGS = ("-m", "--multirun")


def _job_name() -> str:
    return " ".join(HydraConfig.get().overrides.task)


def _precheck(overrides: list[str], names: list[str] | None) -> tuple[Path, object] | None:
    """Bad input fails here, before Hydra creates any folder (hydra.run.dir lies inside the run
    folder) and before any work: the config of the run is composed, validated and its inputs
    checked (pipeline.preflight). Of a multirun, one job per swept value is composed and validated,
    and its output folder and tracking store checked; what lies in each job's own run folder is
    checked as the job starts, so that one job's missing file fails that job and the sweep goes on. The
    sweep folder and tracking config of a multirun are returned for its summary."""
    flags = {o for o in overrides if o.startswith("-")}
    if flags - set(MULTIRUN_FLAGS):  # --cfg, --help, --info, ...: Hydra's own
        return None
    from pipeline import preflight

    plain = [o for o in overrides if not o.startswith("-")]
    try:
        multirun, sweep_dir, configs = _configs(plain, multirun=bool(flags))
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
        exit_with(error)
    return (sweep_dir, configs[0][1].tracking) if multirun else None


def _configs(overrides: list[str], multirun: bool) -> tuple[bool, Path | None, list[tuple[list[str], Config]]]:
    """Whether this is a multirun, its sweep folder, and the validated configs to check: the run's, or for a multirun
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
    base = compose_checked([o.input_line for o in parsed if not o.is_sweep_override()], hydra_config=True)
    multirun = multirun or str(base.hydra.mode) in ("MULTIRUN", "RunMode.MULTIRUN")
    sweep_dir = Path(OmegaConf.select(base, "hydra.sweep.dir", throw_on_resolution_failure=False) or ".")
    if not multirun:
        with open_dict(base):
            del base["hydra"]
        return False, None, [(overrides, validate(compose_checked(overrides) if swept else base))]
    if not str(base.hydra.sweeper.get("_target_", "")).endswith("BasicSweeper"):
        # Another sweeper (e.g. Optuna) chooses the swept values as it goes: check the fixed ones.
        fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
        with open_dict(base):
            del base["hydra"]
        return True, sweep_dir, [(fixed, validate(base))]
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
                chosen.append((job, validate(compose_checked(job))))
            except UserError as error:
                raise _in_job(error, job, overrides)
            covered |= set(job)
    return True, sweep_dir, chosen


def _in_job(error: UserError, job: list[str], overrides: list[str]) -> UserError:
    """The error of one job of a multirun, named by the job's swept values."""
    swept = [o for o in job if o not in overrides]
    if swept:
        error.args = (f"{error} (in the job {' '.join(swept)})",)
    return error


def _entry(names: list[str] | None):
    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:])]
    sweep = _precheck(sys.argv[1:], names)
    finished: dict[str, object] = {}  # the run of a single (not multi-) run: its summary is printed at the end

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
    def main(dcfg: DictConfig):
        sweep_dir = runner.hydra_sweep_dir()
        run_dir = OmegaConf.select(dcfg, "paths.run_dir", throw_on_resolution_failure=False)
        try:
            if dcfg.sweep.name == "tune":  # an Optuna trial over tune.spaces: its objective goes to the sweeper
                from pipeline.tune import run_trial

                return run_trial(dcfg, sweep_dir)
            run_dir = run_stages(dcfg, names, sweep_dir)
        except UserError as error:
            if sweep_dir is None:
                exit_with(error)
            message = f"{error.label}: {one_line(str(error))}"
            print(message, file=sys.stderr)
            runner.record_failure(f"{_job_name()}: {message}", sweep_dir)
            runner.record_outcome(_job_name(), run_dir, message, sweep_dir)
            return
        except Exception as error:
            if sweep_dir is None:
                raise
            # A failed job is marked FAILED in MLflow (by the Tracker) and logged; the sweep goes on.
            log.error("job failed:\n%s", traceback.format_exc())
            runner.record_failure(f"{_job_name()}: {error!r}", sweep_dir)
            runner.record_outcome(_job_name(), run_dir, one_line(repr(error)), sweep_dir)
            return
        if sweep_dir is not None:
            runner.record_outcome(_job_name(), run_dir, None, sweep_dir)
        else:
            cfg = validate(dcfg)
            finished.update(run_dir=run_dir, cfg=cfg, stages=list(names or cfg.stages))

    main()
    _print_summary(finished, sweep)
    failures = runner.failed_jobs(sweep[0]) if sweep else []
    if failures:
        print(f"{len(failures)} part(s) of the multirun failed:\n  " + "\n  ".join(failures), file=sys.stderr)
        sys.exit(1)


def _print_summary(finished: dict, sweep: tuple[Path, object] | None) -> None:
    from pipeline import summary

    if finished:
        cfg: Config = finished["cfg"]  # type: ignore[assignment]
        print(summary.for_run(Path(finished["run_dir"]), cfg.tracking, finished["stages"]), flush=True)
    elif sweep is not None:
        print(summary.for_sweep(*sweep), flush=True)


def main() -> None:
    _entry(None)


def stage_main(name: str) -> None:
    _entry([name])
