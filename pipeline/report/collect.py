"""Read run folders into tidy tables: one row per run, and the learning curves.

A run folder is `<root>/<task>/<action_space>/seed<k>/` with `metrics.json`, `train.csv` and
`config.yaml`, and where the gap stage ran `gap.json`. Reading never stops at one bad
run: each problem becomes a warning and a line in `Collection.problems`, and the run keeps whatever
could be read. Besides one row per run: `draws`, one row per (run, twin draw) of the real metrics,
and `gap`, one row per (run, twin factor) of its gap budget.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from pipeline.control.action_spaces import SPACES
from pipeline.metrics import REAL_KEYS as DRAW_KEYS

METRIC_KEYS = (
    "sr_sim",
    "sr_real",
    "acc_sim_cm",
    "acc_real_cm",
    "ecv_sim",
    "ecv_real",
    "nte_sim",
    "nte_real",
    "ote_rad",
    "ote_m",
    "er_final",
)
BREAKDOWN_KEYS = ("ecv_breakdown_sim", "ecv_breakdown_real")
DRAW_COLUMNS = ("task", "action_space", "seed", "twin_seed", *DRAW_KEYS)
GAP_COLUMNS = (
    "task",
    "action_space",
    "seed",
    "factor",
    "label",
    "sr_removed",
    "sr_alone",
    "sr_twin_gap",
    "sr_ideal_gap",
)
CURVE_COLUMNS = ("iteration", "frames", "er_mean", "er_std", "success", "seconds")
REQUIRED_CURVE_COLUMNS = ("frames", "er_mean")

TASKS = ("reach", "push")
#: Protocol: per (task, action space), this many of the trained seeds go to real evaluation.
N_EVALUATED = 3

_SEED_DIR = re.compile(r"^seed(\d+)$")


class IncompleteRunWarning(UserWarning):
    """A run folder (or one of its files) could not be read completely."""


@dataclass(frozen=True)
class Collection:
    """What the run folders held: `runs` (one row per run), `curves` (one row per PPO iteration),
    `draws` (one row per run and twin draw), `gap` (one row per run and twin factor)."""

    runs: pd.DataFrame
    curves: pd.DataFrame
    problems: list[str] = field(default_factory=list)
    draws: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=DRAW_COLUMNS))
    gap: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=GAP_COLUMNS))


def describe_space(name: str) -> dict:
    """Family (base space), variant (base/oi/mi), domain and order of an action space name, from the
    registry (a space not registered gets no domain or order, so it never lands in a group)."""
    info = SPACES.describe(name)
    return {key: info[key] for key in ("family", "variant", "domain", "order")}


def space_label(name: str) -> str:
    """The paper's label: `oi_delta_jp` -> `OIΔJP`."""
    return SPACES.describe(name)["label"]


def space_order() -> tuple[str, ...]:
    """The table's row order: the registry's, family by family."""
    return SPACES.names()


def space_sort_key(name: str) -> tuple:
    """Sort action spaces in the registry's row order, unknown ones last by name."""
    order = space_order()
    return (order.index(name), "") if name in order else (len(order), name)


def task_sort_key(name: str) -> tuple:
    return (TASKS.index(name), "") if name in TASKS else (len(TASKS), name)


def find_run_dirs(root: Path) -> list[Path]:
    """All `<root>/<task>/<action_space>/seed<k>` folders, in a stable order."""
    return sorted(p for p in root.glob("*/*/seed*") if p.is_dir() and _SEED_DIR.match(p.name))


def _number(value) -> float:
    """A metric value as float; null, missing and non-numbers become NaN."""
    if isinstance(value, bool) or value is None:
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def read_metrics(path: Path) -> tuple[dict, list[str]]:
    """metrics.json as flat columns: the metric keys, then `ecv_sim_<constraint>` etc."""
    problems: list[str] = []
    if not path.is_file():
        return {}, [f"{path}: missing"]
    try:
        raw = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        return {}, [f"{path}: unreadable ({error})"]
    if not isinstance(raw, dict):
        return {}, [f"{path}: not a JSON object"]
    row = {key: _number(raw.get(key)) for key in METRIC_KEYS}
    bad = [k for k in METRIC_KEYS if raw.get(k) is not None and math.isnan(row[k])]
    if bad:
        problems.append(f"{path}: non-numeric {', '.join(bad)}")
    for key in BREAKDOWN_KEYS:
        breakdown = raw.get(key)
        if isinstance(breakdown, dict):
            domain = key.rsplit("_", 1)[1]
            row.update({f"ecv_{domain}_{c}": _number(v) for c, v in breakdown.items()})
    return row, problems


def read_draws(path: Path) -> list[dict]:
    """metrics.json's `real_draws`: one row per twin draw (none for a run without them)."""
    try:
        draws = json.loads(path.read_text()).get("real_draws") if path.is_file() else None
    except (OSError, ValueError, AttributeError):
        return []  # read_metrics reports the file
    if not isinstance(draws, dict):
        return []
    return [
        {"twin_seed": seed, **{k: _number(values.get(k)) for k in DRAW_KEYS}}
        for seed, values in draws.items()
        if isinstance(values, dict)
    ]


def read_gap(path: Path) -> tuple[list[dict], list[str]]:
    """gap.json's budget: one row per twin factor (none where the gap stage did not run or the seed
    was not chosen for the robot)."""
    if not path.is_file():
        return [], []
    try:
        gap = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        return [], [f"{path}: unreadable ({error})"]
    if not isinstance(gap, dict) or not gap.get("selected"):
        return [], []
    factors = gap.get("factors")
    if not isinstance(factors, dict):
        return [], [f"{path}: no factors"]
    totals = {k: _number(gap.get(k)) for k in ("sr_twin_gap", "sr_ideal_gap")}
    return [
        {
            "factor": name,
            "label": values.get("label", name),
            "sr_removed": _number(values.get("sr_removed")),
            "sr_alone": _number(values.get("sr_alone")),
            **totals,
        }
        for name, values in factors.items()
        if isinstance(values, dict)
    ], []


def read_config(path: Path) -> tuple[dict, list[str]]:
    """The few config keys the report needs: task, action space, seed, velocity fraction."""
    if not path.is_file():
        return {}, [f"{path}: missing"]
    try:
        config = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        return {}, [f"{path}: unreadable ({error})"]
    if not isinstance(config, dict):
        return {}, [f"{path}: not a mapping"]
    task = config.get("task") or {}
    space = config.get("action_space") or {}
    task = task if isinstance(task, dict) else {}
    space = space if isinstance(space, dict) else {}
    return {
        "task": task.get("name"),
        "action_space": space.get("name"),
        "seed": config.get("seed"),
        "velocity_fraction": _number(space.get("velocity_fraction")),
    }, []


def read_curve(path: Path) -> tuple[pd.DataFrame | None, list[str]]:
    """train.csv sorted by frames, or None when it is missing or lacks frames/er_mean."""
    if not path.is_file():
        return None, [f"{path}: missing"]
    try:
        curve = pd.read_csv(path)
    except (OSError, ValueError) as error:
        return None, [f"{path}: unreadable ({error})"]
    lacking = [c for c in REQUIRED_CURVE_COLUMNS if c not in curve.columns]
    if lacking:
        return None, [f"{path}: lacks column(s) {', '.join(lacking)}"]
    curve = curve[[c for c in CURVE_COLUMNS if c in curve.columns]]
    curve = curve.apply(pd.to_numeric, errors="coerce").dropna(subset=list(REQUIRED_CURVE_COLUMNS))
    if curve.empty:
        return None, [f"{path}: no numeric rows"]
    return curve.sort_values("frames").reset_index(drop=True), []


def summarise_curve(curve: pd.DataFrame | None, fraction: float = 0.9) -> dict:
    """Per-run training summaries: mean ER over training (normalised area), max ER, budget, speed.

    `frames_to_converge` is the first frame at which ER climbed `fraction` of the way from its
    first value to its maximum: a scale-free "how fast", comparable across action spaces.
    """
    if curve is None or curve.empty:
        return {k: math.nan for k in ("er_auc", "er_max", "frames_total", "frames_to_converge")}
    frames = curve["frames"].to_numpy(float)
    er = curve["er_mean"].to_numpy(float)
    span = frames[-1] - frames[0]
    # The trapezoid over frames weighs iterations by the data they used, not by their count.
    auc = float(np.trapezoid(er, frames) / span) if span > 0 else float(er.mean())
    threshold = er[0] + fraction * (er.max() - er[0])
    return {
        "er_auc": auc,
        "er_max": float(er.max()),
        "frames_total": float(frames[-1]),
        "frames_to_converge": float(frames[np.argmax(er >= threshold)]),
    }


def read_run(run_dir: Path) -> tuple[dict | None, pd.DataFrame | None, list[str]]:
    """One run: its table row (None when metrics.json is unusable), its curve, its problems."""
    seed_match = _SEED_DIR.match(run_dir.name)
    identity = {
        "task": run_dir.parent.parent.name,
        "action_space": run_dir.parent.name,
        "seed": int(seed_match.group(1)) if seed_match else None,
    }
    metrics, problems = read_metrics(run_dir / "metrics.json")
    config, config_problems = read_config(run_dir / "config.yaml")
    curve, curve_problems = read_curve(run_dir / "train.csv")
    problems += config_problems + curve_problems
    # The folder layout is the interface others write to, so it wins over a disagreeing config.
    for key, value in identity.items():
        if config.get(key) is not None and str(config[key]) != str(value):
            problems.append(f"{run_dir}: config says {key}={config[key]!r}, folder says {value!r}")
    if curve is not None:
        curve = curve.assign(**identity)
    if not metrics:
        return None, curve, problems
    row = {
        **identity,
        **describe_space(identity["action_space"]),
        "velocity_fraction": config.get("velocity_fraction", math.nan),
        "path": str(run_dir),
        **metrics,
        **summarise_curve(curve),
    }
    return row, curve, problems


def select_evaluated(
    runs: pd.DataFrame, k: int = N_EVALUATED, by: Iterable[str] = ("task", "action_space")
) -> pd.Series:
    """Protocol: within each group, the k runs with the best `er_final` are the evaluated policies.

    Selection is by `er_final` alone (ties broken by the lower seed), not by which runs happen to
    have real-robot numbers, so the table's sim and real columns cover the same policies.
    """
    if runs.empty:
        return pd.Series(dtype=bool, index=runs.index)
    ranked = runs.assign(_neg_er=-runs["er_final"]).sort_values(["_neg_er", "seed"], na_position="last")
    rankable = ranked["er_final"].notna()
    position = ranked[rankable].groupby(list(by), dropna=False, sort=False).cumcount()
    chosen = position.index[position < k]
    return runs.index.isin(chosen)


def as_roots(roots) -> list[Path]:
    if isinstance(roots, (str, Path)):
        return [Path(roots)]
    return [Path(r) for r in roots]


def collect(roots, k: int = N_EVALUATED, by: Iterable[str] = ("task", "action_space")) -> Collection:
    """Read every run folder under `roots`; mark the evaluated policies (`evaluated` column)."""
    rows, curves, problems, draws, gaps = [], [], [], [], []
    seen: dict[tuple, str] = {}
    for root in as_roots(roots):
        if not root.is_dir():
            problems.append(f"{root}: runs root does not exist")
            continue
        for run_dir in find_run_dirs(root):
            row, curve, run_problems = read_run(run_dir)
            problems += run_problems
            # A sweep repeats (task, space, seed) at other velocity limits; that is no duplicate.
            fraction = row["velocity_fraction"] if row else math.nan
            key = (
                run_dir.parent.parent.name,
                run_dir.parent.name,
                run_dir.name,
                None if math.isnan(fraction) else round(fraction, 9),
            )
            if key in seen:
                problems.append(f"{run_dir}: duplicate of {seen[key]}, skipped")
                continue
            seen[key] = str(run_dir)
            if row is None:
                problems.append(f"{run_dir}: skipped (no usable metrics.json)")
            else:
                rows.append(row)
                identity = {k: row[k] for k in ("task", "action_space", "seed")}
                draws += [identity | draw for draw in read_draws(run_dir / "metrics.json")]
                gap, gap_problems = read_gap(run_dir / "gap.json")
                gaps += [identity | factor for factor in gap]
                problems += gap_problems
            if curve is not None:
                curves.append(curve)
    for problem in problems:
        warnings.warn(problem, IncompleteRunWarning, stacklevel=2)
    runs = pd.DataFrame(rows, columns=_run_columns(rows))
    runs = sort_runs(runs)
    runs["evaluated"] = select_evaluated(runs, k=k, by=by)
    curve_table = (
        pd.concat(curves, ignore_index=True)
        if curves
        else pd.DataFrame(columns=["task", "action_space", "seed", *CURVE_COLUMNS])
    )
    return Collection(
        runs=runs,
        curves=curve_table,
        problems=problems,
        draws=pd.DataFrame(draws, columns=DRAW_COLUMNS),
        gap=pd.DataFrame(gaps, columns=GAP_COLUMNS),
    )


def _run_columns(rows: list[dict]) -> list[str]:
    """Fixed columns first (so an empty table still has them), then any breakdown columns."""
    fixed = [
        "task",
        "action_space",
        "seed",
        "family",
        "variant",
        "domain",
        "order",
        "velocity_fraction",
        "path",
        *METRIC_KEYS,
        "er_auc",
        "er_max",
        "frames_total",
        "frames_to_converge",
    ]
    extra = sorted({k for row in rows for k in row} - set(fixed))
    return fixed + extra


def sort_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """Rows in the paper's order: task, then action space, then seed."""
    order = sorted(
        range(len(runs)),
        key=lambda i: (
            task_sort_key(runs["task"].iat[i]),
            space_sort_key(runs["action_space"].iat[i]),
            runs["seed"].iat[i],
        ),
    )
    return runs.iloc[order].reset_index(drop=True)
