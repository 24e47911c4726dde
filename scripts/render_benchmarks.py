"""Render docs/benchmarks.md from the JSON lines the benchmarks printed (docs/bench/*.jsonl).

    python bench/env_throughput.py | tee docs/bench/env_throughput.jsonl
    python bench/env_throughput.py --spaces mi_delta_cp oi_delta_cp jv --sizes 256 1024 --repeat 4 \
        | tee docs/bench/env_throughput_repeats.jsonl
    python bench/per_world_models.py | tee docs/bench/per_world_models.jsonl
    python bench/train_reach.py    | tee docs/bench/train_reach.jsonl
    python bench/eval.py           | tee docs/bench/eval.jsonl
    python bench/sweep.py          | tee docs/bench/sweep.jsonl
    python scripts/render_benchmarks.py
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "docs" / "bench"
COMMANDS = {
    "env_throughput": "python bench/env_throughput.py",
    "env_throughput_repeats": "python bench/env_throughput.py --spaces mi_delta_cp oi_delta_cp jv --sizes 256 1024 --repeat 4",
    "per_world_models": "python bench/per_world_models.py",
    "train_reach": "python bench/train_reach.py --spaces jv; python bench/train_reach.py --spaces oi_delta_jv mi_delta_jv jp cv --seeds 0",
    "eval": "python bench/eval.py",
    "sweep": "python bench/sweep.py",
}


def load(name: str) -> pd.DataFrame | None:
    path = BENCH / f"{name}.jsonl"
    if not path.exists():
        return None
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.startswith("{")]
    return pd.DataFrame(rows) if rows else None


def _fractions(df: pd.DataFrame, column: str) -> pd.DataFrame:
    keys = ["task", "action_space"]
    fractions = df.pivot_table(index=keys, columns="n_envs", values=column)
    fractions.columns = [f"N={c}" for c in fractions.columns]
    best = df.loc[df.groupby(keys)[column].idxmax()].set_index(keys)
    fractions["best"] = [f"{f:.3f} (N={n})" for f, n in zip(best[column], best["n_envs"])]
    return fractions.round(3).reset_index()


def _bounds(df: pd.DataFrame, column: str) -> pd.DataFrame:
    # Each space's bound is measured beside it; the table gives the median over the spaces.
    bounds = df.groupby(["task", "n_envs"])[column].median().unstack().astype(int)
    bounds.columns = [f"N={c}" for c in bounds.columns]
    return bounds.reset_index()


def env_table(df: pd.DataFrame) -> str:
    keys = ["task", "action_space"]
    rates = df.pivot_table(index=keys, columns="n_envs", values="steps_per_s").round(0).astype(int)
    rates.columns = [f"N={c}" for c in rates.columns]
    parts = ["Policy steps per second of the batched TorchRL env (random actions):\n\n" + rates.reset_index().to_markdown(index=False),
             "Fraction of the physics bound, the issue's: mujoco.rollout of the same scene and substeps, 2 threads, constant"
             " controls (the median ratio of alternating env and bound segments):\n\n" + _fractions(df, "fraction_of_bound").to_markdown(index=False),
             "Fraction of the batch bound: mujoco.batch.Batch, the env's own physics engine, on the same scene,"
             " substeps, threads and recorded fields, constant controls:\n\n"
             + _fractions(df, "fraction_of_batch_bound").to_markdown(index=False),
             "Physics bound (mujoco.rollout), policy steps/s, median over the spaces' measurements:\n\n"
             + _bounds(df, "bound_steps_per_s").to_markdown(index=False),
             "Batch bound (mujoco.batch.Batch), policy steps/s, median over the spaces' measurements:\n\n"
             + _bounds(df, "batch_bound_steps_per_s").to_markdown(index=False)]
    return "\n\n".join(parts)


def repeats_table(df: pd.DataFrame) -> str:
    spread = df.groupby(["task", "action_space", "n_envs"])[["fraction_of_bound", "fraction_of_batch_bound"]].agg(["min", "median", "max"])
    spread.columns = [f"{column} {stat}" for column, stat in spread.columns]
    return ("How much one point of the table above varies: the fractions of the bounds over repeated measurements"
            " in one run:\n\n" + spread.reset_index().to_markdown(index=False))


def main() -> None:
    machine = "2 cores, 24 GiB, no GPU (the project's development machine)"
    parts = ["# Benchmarks", "", f"Measured on {machine}. Regenerate: run the commands below, then "
             "`python scripts/render_benchmarks.py`. Raw JSON lines: `docs/bench/`.", ""]
    for name, command in COMMANDS.items():
        df = load(name)
        parts += [f"## {name}", "", f"`{command}`", ""]
        if df is None:
            parts += ["Not measured yet.", ""]
            continue
        render = {"env_throughput": env_table, "env_throughput_repeats": repeats_table}.get(name, lambda d: d.to_markdown(index=False))
        parts += [render(df), ""]
    (ROOT / "docs" / "benchmarks.md").write_text("\n".join(parts))


if __name__ == "__main__":
    main()
