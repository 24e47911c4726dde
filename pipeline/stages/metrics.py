"""Stage `metrics`: SR, ACC, ECV (with its per-constraint breakdown), NTE, OTE and ER from the run
folder's files alone -> metrics.json, and into MLflow with the run folder as artifacts.

A metric whose inputs are absent (e.g. no real evaluation for a seed outside the best 3) is null.
A real evaluation on several twin draws (eval_real.parquet's `twin_seed`) gives each real metric per
draw (`real_draws`), their mean (`sr_real`, ...) and their std over draws (`sr_real_std`, ...; null
for one draw); a table without the column (real=log) is one draw.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pandas as pd

from pipeline import metrics as m
from pipeline.config import Config
from pipeline.envs.factory import make_action_space
from pipeline.trajectories import TWIN_SEED

OUTPUT = "metrics.json"
ARTIFACTS = (
    "config.yaml",
    "train.csv",
    "metrics.json",
    "eval_sim.parquet",
    "eval_real.parquet",
    "replay.parquet",
    "checkpoint.pt",
)


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else float(value)


def key(metric: str, label: str) -> str:
    """The metrics.json name of a table metric in one world: key("acc_all_cm", "real") = "acc_real_all_cm"."""
    first, _, rest = metric.partition("_")
    return "_".join([first, label, *([rest] if rest else [])])


def table_metrics(table: pd.DataFrame | None, label: str, v_min, v_max) -> dict:
    """SR, ACC, ECV and NTE of one trajectory table, named by `key(metric, label)`, and ECV's breakdown."""
    if table is None:
        return {key(name, label): None for name in m.TABLE_METRICS} | {f"ecv_breakdown_{label}": None}
    values = {
        "sr": m.success_rate(table),
        "acc_cm": m.accuracy_cm(table, successful_only=True),
        "acc_all_cm": m.accuracy_cm(table, successful_only=False),
        "ecv": m.ecv(table),
        "nte": m.nte(table, v_min, v_max),
    }
    return {key(name, label): values[name] for name in m.TABLE_METRICS} | {
        f"ecv_breakdown_{label}": m.ecv_breakdown(table)
    }


def real_metrics(real: pd.DataFrame, replayed: pd.DataFrame | None, v_min, v_max) -> dict:
    """The real metrics of one draw: table_metrics and OTE against its replay."""
    out = table_metrics(real, "real", v_min, v_max)
    out["ote_rad"], out["ote_m"] = ote_against_replay(real, replayed)
    return out


def ote_against_replay(real: pd.DataFrame, replayed: pd.DataFrame | None) -> tuple:
    """OTE of the real episodes against their replay; (None, None) without one. A push episode ends
    where its box leaves the table, on the robot and in the replay each at its own step: each episode
    is compared up to the first of the two ends, and a replay shorter for any other reason still fails."""
    if replayed is None:
        return None, None
    real_end = replayed["episode"].map(real.groupby("episode")["step"].max())
    replayed = replayed[real_end.notna() & (replayed["step"] <= real_end)]
    if not len(replayed):
        return None, None
    if "object_lost" in replayed:
        lost_at = replayed[replayed["object_lost"].astype(bool)].groupby("episode")["step"].min()
        real = real[~(real["step"] > real["episode"].map(lost_at))]  # NaN (box kept) compares False: kept
    return m.ote(real, replayed)


def _mean(values):
    finite = [v for v in values if v is not None and not math.isnan(v)]
    return sum(finite) / len(finite) if finite else None


def _std(values):
    finite = [v for v in values if v is not None and not math.isnan(v)]
    if len(finite) < 2:
        return None
    mean = sum(finite) / len(finite)
    return math.sqrt(sum((v - mean) ** 2 for v in finite) / (len(finite) - 1))


def over_draws(per_draw: dict) -> dict:
    """The real metrics as the mean over draws, with `<key>_std` (over draws) and `real_draws`."""
    draws = list(per_draw.values())
    out = {name: _mean([d[name] for d in draws]) for name in m.REAL_KEYS}
    out |= {f"{name}_std": _std([d[name] for d in draws]) for name in m.REAL_KEYS}
    breakdowns = [d["ecv_breakdown_real"] for d in draws]
    out["ecv_breakdown_real"] = {name: _mean([b[name] for b in breakdowns]) for name in breakdowns[0]}
    out["real_draws"] = per_draw
    return out


def compute(run_dir: Path, v_min, v_max) -> dict:
    """Every metric of the run folder (pure in its files)."""
    run_dir = Path(run_dir)

    def read(name):
        # A missing file or an empty table (a seed not chosen for the real robot): no metrics from it.
        path = run_dir / name
        table = pd.read_parquet(path) if path.exists() else None
        return table if table is not None and len(table) else None

    sim, real, replayed = read("eval_sim.parquet"), read("eval_real.parquet"), read("replay.parquet")
    train = pd.read_csv(run_dir / "train.csv") if (run_dir / "train.csv").exists() else None
    out: dict = table_metrics(sim, "sim", v_min, v_max)
    if real is None:
        out |= table_metrics(None, "real", v_min, v_max) | {"ote_rad": None, "ote_m": None}
    elif TWIN_SEED in real.columns:
        out |= over_draws(
            {
                str(seed): real_metrics(rows, replayed, v_min, v_max)
                for seed, rows in real.groupby(TWIN_SEED, sort=False)
            }
        )
    else:
        out |= real_metrics(real, replayed, v_min, v_max)
    out["er_final"] = (
        m.er_final(train.dropna(subset=["er_mean"]), last=1)
        if train is not None and train["er_mean"].notna().any()
        else None
    )
    return _clean(out)


def run(cfg: Config, run_dir: Path, tracker) -> None:
    v_min, v_max = make_action_space(cfg).limits()
    result = compute(run_dir, v_min, v_max)
    tmp = run_dir / (OUTPUT + ".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, run_dir / OUTPUT)
    flat = {k: v for k, v in result.items() if isinstance(v, float)}
    for label in ("sim", "real"):
        for name, value in (result.get(f"ecv_breakdown_{label}") or {}).items():
            flat[f"ecv_{label}.{name}"] = value
    for seed, draw in (result.get("real_draws") or {}).items():
        flat |= {f"{name}.twin{seed}": value for name, value in draw.items() if isinstance(value, float)}
    tracker.log_metrics(flat)
    for name in ARTIFACTS:
        tracker.log_artifacts(run_dir / name)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("metrics")
