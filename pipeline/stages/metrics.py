"""Stage `metrics`: SR, ACC, ECV (with its per-constraint breakdown), NTE, OTE and ER from the run
folder's files alone -> metrics.json, and into MLflow with the run folder as artifacts.

A metric whose inputs are absent (e.g. no real evaluation for a seed outside the best 3) is null.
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

OUTPUT = "metrics.json"
ARTIFACTS = ("config.yaml", "train.csv", "metrics.json", "eval_sim.parquet", "eval_real.parquet", "replay.parquet", "checkpoint.pt")


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else float(value)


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
    out: dict = {}
    for label, table in (("sim", sim), ("real", real)):
        out[f"sr_{label}"] = m.success_rate(table) if table is not None else None
        out[f"acc_{label}_cm"] = m.accuracy_cm(table, successful_only=True) if table is not None else None
        out[f"acc_{label}_all_cm"] = m.accuracy_cm(table, successful_only=False) if table is not None else None
        out[f"ecv_{label}"] = m.ecv(table) if table is not None else None
        out[f"nte_{label}"] = m.nte(table, v_min, v_max) if table is not None else None
        out[f"ecv_breakdown_{label}"] = m.ecv_breakdown(table) if table is not None else None
    out["ote_rad"], out["ote_m"] = m.ote(real, replayed) if real is not None and replayed is not None else (None, None)
    out["er_final"] = m.er_final(train.dropna(subset=["er_mean"]), last=1) if train is not None and train["er_mean"].notna().any() else None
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
    tracker.log_metrics(flat)
    for name in ARTIFACTS:
        tracker.log_artifacts(run_dir / name)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("metrics")
