"""The summary printed at the end of a run or a multirun: our SR, ACC, ECV, NTE and OTE beside the
paper's numbers for that (task, action space), then where the runs are and the MLflow command that
shows them. `run_table`, `sweep_table` and `mlflow_hint` are pure; `for_run` and `for_sweep` read
the run folders (config.yaml, metrics.json) and the sweep's outcomes."""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from pipeline.report.collect import TASKS
from pipeline.report.tables import COLUMNS, Column, load_paper_table

#: The summary's metrics: the paper's table's columns, and NTE (which that table lacks) before OTE.
_NTE = (
    Column("nte_sim", "NTE (sim)", "nte_sim", 1.0, "", 3, "min", TASKS),
    Column("nte_real", "NTE (real)", "nte_real", 1.0, "", 3, "min", TASKS),
)
METRICS = tuple(c for c in COLUMNS if c.key != "ote_rad") + _NTE + tuple(c for c in COLUMNS if c.key == "ote_rad")
#: Where the paper's header leaves it implicit: its ACC is on the robot, its ECV in simulation.
LABELS = {"acc_cm": "ACC (real)", "ecv": "ECV (sim)"}
MISSING = "–"


@dataclass(frozen=True)
class Result:
    """One run as the summary shows it."""

    name: str  # task/action_space/seed<k>, or the job's overrides when it has no run folder
    task: str | None = None
    action_space: str | None = None
    metrics: dict | None = None  # metrics.json; None when the metrics stage did not run
    error: str | None = None  # why it failed; None when it did not


def label(column: Column) -> str:
    name = LABELS.get(column.key, column.header)
    return f"{name} [{column.unit}]" if column.unit else name


def paper_value(paper: pd.DataFrame, task: str | None, space: str | None, key: str) -> tuple[float, float] | None:
    """The paper's (mean, std) of a column for (task, space), None where it has none."""
    row = paper[(paper["task"] == task) & (paper["action_space"] == space)]
    if row.empty or f"{key}_mean" not in row.columns or pd.isna(row[f"{key}_mean"].iloc[0]):
        return None
    return float(row[f"{key}_mean"].iloc[0]), float(row[f"{key}_std"].iloc[0])


def ours(metrics: dict | None, column: Column) -> str:
    value = (metrics or {}).get(column.metric)
    return (
        MISSING
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{value * column.scale:.{column.decimals}f}"
    )


def theirs(paper: pd.DataFrame, result: Result, column: Column, with_std: bool = True) -> str:
    value = paper_value(paper, result.task, result.action_space, column.key)
    if value is None:
        return MISSING
    mean, std = value
    return f"{mean:.{column.decimals}f} ± {std:.{column.decimals}f}" if with_std else f"{mean:.{column.decimals}f}"


def grid(rows: list[list[str]], indent: str = "  ") -> list[str]:
    """Rows as left-aligned columns, the first row a header underlined."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [indent + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    return [lines[0], indent + "  ".join("-" * w for w in widths), *lines[1:]]


def run_table(result: Result, paper: pd.DataFrame) -> list[str]:
    """One run: a line per metric, ours and the paper's (mean ± std over its best 3 of 5 seeds)."""
    lines = [f"{result.name}: ours beside the paper's (mean ± std over its best 3 of 5 seeds)"]
    lines += grid(
        [["metric", "ours", "paper"]] + [[label(c), ours(result.metrics, c), theirs(paper, result, c)] for c in METRICS]
    )
    if result.error:
        lines.append(f"  FAILED: {result.error}")
    elif result.metrics is None:
        lines.append("  no metrics.json: the metrics stage has not run in this folder")
    return lines


def sweep_table(results: list[Result], paper: pd.DataFrame) -> list[str]:
    """A multirun: a line per run, each metric as `ours (paper's mean)`, then why runs failed."""
    failed = [r for r in results if r.error]
    lines = [
        f"{len(results)} run{'s' * (len(results) != 1)}, {len(failed)} failed; each cell is ours (the paper's mean)"
    ]
    header = ["run", "status"] + [label(c) for c in METRICS]
    rows = []
    for r in results:
        cells = [
            ours(r.metrics, c)
            + (f" ({theirs(paper, r, c, with_std=False)})" if paper_value(paper, r.task, r.action_space, c.key) else "")
            for c in METRICS
        ]
        rows.append([r.name, "FAILED" if r.error else "ok" if r.metrics else "no metrics"] + cells)
    lines += grid([header] + rows)
    if failed:
        lines += ["failed:"] + [f"  {r.name}: {r.error}" for r in failed]
    return lines


def mlflow_hint(enabled: bool, uri: str, experiment: str, mlflow: str = "mlflow") -> str:
    """How to see the runs in MLflow: the `mlflow ui` command on the store in use, or the server."""
    if not enabled:
        return "MLflow: off (tracking=none)"
    if uri.startswith(("http://", "https://")):
        return f"MLflow: open {uri} (experiment {experiment})"
    return f"MLflow: {mlflow} ui --backend-store-uri {uri}   (experiment {experiment})"


def mlflow_executable() -> str:
    """The mlflow command of this environment, relative to the working folder where it lies inside."""
    path = Path(sys.executable).parent / "mlflow"
    if not path.exists():
        return "mlflow"
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def load(run_dir: Path, name: str | None = None, error: str | None = None) -> Result:
    """A run folder as a Result (its config.yaml names it; metrics.json if there)."""
    from omegaconf import OmegaConf

    run_dir = Path(run_dir)
    task = space = None
    if (run_dir / "config.yaml").is_file():
        config = OmegaConf.load(run_dir / "config.yaml")
        task, space, seed = (OmegaConf.select(config, k) for k in ("task.name", "action_space.name", "seed"))
        name = f"{task}/{space}/seed{seed}"
    metrics = None
    if (run_dir / "metrics.json").is_file():
        try:
            metrics = json.loads((run_dir / "metrics.json").read_text())
        except ValueError:
            error = error or f"{run_dir / 'metrics.json'} is not JSON"
    return Result(name or str(run_dir), task, space, metrics, error)


def for_run(run_dir: Path, tracking, stages: list[str]) -> str:
    """The summary of one finished run of `stages`."""
    result = load(run_dir)
    lines = run_table(result, load_paper_table())
    if result.metrics is not None and "metrics" not in stages:
        lines.append(f"  (metrics.json is from an earlier run of the metrics stage; this one ran {', '.join(stages)})")
    lines += [
        f"Run folder: {run_dir}",
        mlflow_hint(tracking.enabled, tracking.uri, tracking.experiment, mlflow_executable()),
    ]
    return "\n".join(["", *lines])


def for_sweep(sweep_dir: Path, tracking) -> str:
    """The summary of a multirun: its jobs' runs (the finishing phase's errors with them)."""
    from pipeline.runner import outcomes

    by_run: dict[str, list[dict]] = {}
    for outcome in outcomes(sweep_dir):
        by_run.setdefault(outcome["run_dir"] or outcome["job"], []).append(outcome)
    results = []
    for key, ended in by_run.items():
        error = "; ".join(o["error"] for o in ended if o["error"]) or None
        results.append(
            load(Path(key), error=error) if Path(key).is_dir() else Result(ended[0]["job"] or key, error=error)
        )
    results.sort(key=lambda r: r.name)
    run_dirs = [k for k in by_run if Path(k).is_dir()]
    lines = sweep_table(results, load_paper_table()) if results else ["no job of the multirun ran"]
    lines.append(
        f"Run folders: {os.path.commonpath(run_dirs) if run_dirs else '-'}   (sweep folder, with each job's log: {sweep_dir})"
    )
    if tracking is not None:
        lines.append(mlflow_hint(tracking.enabled, tracking.uri, tracking.experiment, mlflow_executable()))
    return "\n".join(["", *lines])
