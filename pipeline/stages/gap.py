"""Stage `gap`: the sim-to-real gap budget of one run -> gap.csv and gap.json, also into MLflow.

The run's policy is evaluated, with eval_real's protocol, on every variant of pipeline/real/gap.py:
the twin as configured, without each factor, the ideal twin, and the ideal twin with each factor alone,
on every twin draw (real.twin.seeds; variants that cannot differ between draws are evaluated once).
gap.csv has one row per (variant, draw), gap.json the means over draws and the budget per factor.
Like eval_real it evaluates only the seeds chosen for the robot (real.select_top_k), and of those the
best real.gap_top_k (null: all); the others get an empty gap.csv and `{"selected": false}`. It needs
the twin (real.backend=twin).

    python -m pipeline.stages.gap action_space=mi_delta_jp
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from pipeline import metrics
from pipeline.config import Config
from pipeline.envs.factory import make_action_space
from pipeline.errors import UserError
from pipeline.evaluation import load_policy
from pipeline.real import gap
from pipeline.real.twin import TwinParams
from pipeline.stages.eval_real import evaluate_twins, selection
from pipeline.stages.metrics import key, table_metrics

CSV, JSON = "gap.csv", "gap.json"
COLUMNS = ["variant", "kind", "factor", "twin_seed", *gap.METRICS, "evaluated_as"]


def measure(cfg: Config, policy, sr_sim: float | None = None) -> tuple[pd.DataFrame, dict]:
    """Every variant on every draw: the rows of gap.csv and the content of gap.json."""
    scene, space = cfg.task.name, make_action_space(cfg)
    v_min, v_max = space.limits()
    draws = TwinParams.draws(dict(cfg.real.twin))
    variants = gap.variants(draws, scene)
    kinds = {v.name: (v.kind, v.factor) for v in variants}
    rows = []
    for number, (params, uses) in enumerate(gap.plan(variants, scene, space.mode == "torque").items()):
        values = table_metrics(evaluate_twins(cfg, policy, [params]), "real", v_min, v_max)
        found = {name: values[key(name, "real")] for name in gap.METRICS}
        for name, seed in uses:
            kind, factor = kinds[name]
            rows.append(
                {"variant": name, "kind": kind, "factor": factor, "twin_seed": seed, **found, "evaluated_as": number}
            )
    variant_at, draw_at = {name: i for i, name in enumerate(kinds)}, {p.seed: i for i, p in enumerate(draws)}
    rows.sort(key=lambda row: (variant_at[row["variant"]], draw_at[row["twin_seed"]]))
    table = pd.DataFrame(rows, columns=COLUMNS)
    summary = gap.summarise(rows)
    return table, {
        "selected": True,
        "draws": [p.seed for p in draws],
        "evaluations": int(table["evaluated_as"].nunique()),
        "sr_sim": sr_sim,
        "variants": summary,
        **gap.budget(summary, scene, sr_sim),
    }


def run(cfg: Config, run_dir: Path, tracker) -> None:
    if cfg.real.backend != "twin":
        raise UserError(
            f"the gap budget varies the twin's factors and needs real.backend=twin, not {cfg.real.backend!r}"
        )
    if not selection(cfg, run_dir, cfg.real.gap_top_k or cfg.real.select_top_k)["selected"]:
        table, result = pd.DataFrame(columns=COLUMNS), {"selected": False}
    else:
        sim = run_dir / "eval_sim.parquet"  # where present, the ideal twin is compared with the simulation too
        sr_sim = metrics.success_rate(pd.read_parquet(sim)) if sim.exists() else None
        table, result = measure(cfg, load_policy(cfg, run_dir), sr_sim)
    for name, write in (
        (CSV, lambda path: table.to_csv(path, index=False)),
        (JSON, lambda path: path.write_text(json.dumps(result, indent=2))),
    ):
        tmp = run_dir / (name + ".tmp")
        write(tmp)
        os.replace(tmp, run_dir / name)
    if result["selected"]:
        flat = {
            f"gap.{name}.{metric}": entry[metric]
            for name, entry in result["variants"].items()
            for metric in gap.METRICS
            if entry[metric] is not None
        }
        flat |= {
            f"gap.{name}.{k}": value
            for name, budget in result["factors"].items()
            for k, value in budget.items()
            if isinstance(value, float)
        }
        tracker.log_metrics(flat)
    for name in (CSV, JSON):
        tracker.log_artifacts(run_dir / name)


if __name__ == "__main__":
    from pipeline.cli import stage_main

    stage_main("gap")
