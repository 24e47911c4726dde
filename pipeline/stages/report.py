"""Stage `report`: the study's table, figures and claims from the run folders -> outputs/report/.

A study-level stage (not per run): `python -m pipeline.stages.report [paths.root=...]`. It reads
`<paths.root>/runs` and the velocity-limit sweep's roots (report.robustness_glob).
"""

from __future__ import annotations

import glob
import logging
from pathlib import Path

from omegaconf import DictConfig

log = logging.getLogger("pipeline.report")


def run_report(root: str, out_dir: str, robustness_glob: str) -> dict:
    from pipeline.report import write_report

    robustness = sorted(glob.glob(robustness_glob))
    result = write_report([Path(root) / "runs"], out_dir, robustness_roots=robustness)
    log.info(
        "report: %d runs (%d in the velocity-limit sweep) -> %s", result["n_runs"], result["n_robustness_runs"], out_dir
    )
    return result


def main() -> None:
    import sys

    import hydra

    from pipeline.compose import CONF_DIR, normalize_overrides

    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:])]
    _precheck(sys.argv[1:])

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
    def _main(cfg: DictConfig) -> None:
        run_report(cfg.paths.root, cfg.report.out_dir, cfg.report.robustness_glob)

    _main()


def _precheck(overrides: list[str]) -> None:
    """Bad input in one line and exit 2 (as pipeline.cli): the overrides compose and the report's
    folder can be written."""
    if any(o.startswith("-") for o in overrides):
        return
    from pipeline.compose import compose_checked
    from pipeline.errors import UserError, exit_with
    from pipeline.preflight import writable_folder

    try:
        cfg = compose_checked(overrides)
        writable_folder(Path(cfg.report.out_dir), f"report.out_dir={cfg.report.out_dir}")
    except UserError as error:
        exit_with(error)


if __name__ == "__main__":
    main()
