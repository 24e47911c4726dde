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


def env_table(df: pd.DataFrame) -> str:
    keys = ["task", "action_space"]
    rates = df.pivot_table(index=keys, columns="n_envs", values="steps_per_s").round(0).astype(int)
    rates.columns = [f"N={c}" for c in rates.columns]
    fractions = df.pivot_table(index=keys, columns="n_envs", values="fraction_of_bound")
    fractions.columns = [f"N={c}" for c in fractions.columns]
    best = df.loc[df.groupby(keys)["fraction_of_bound"].idxmax()].set_index(keys)
    fractions["best"] = [f"{f:.3f} (N={n})" for f, n in zip(best["fraction_of_bound"], best["n_envs"])]
    # Each space's bound is measured beside it; the table gives the median over the spaces.
    bounds = df.groupby(["task", "n_envs"])["bound_steps_per_s"].median().unstack().astype(int)
    bounds.columns = [f"N={c}" for c in bounds.columns]
    return ("Policy steps per second of the batched TorchRL env (random actions):\n\n" + rates.reset_index().to_markdown(index=False)
            + "\n\nFraction of the physics bound (the median ratio of alternating env and bound segments):\n\n"
            + fractions.round(3).reset_index().to_markdown(index=False)
            + "\n\nPhysics bound (mujoco.rollout, same scene and substeps, 2 threads, constant controls), policy steps/s,"
            " median over the spaces' measurements:\n\n" + bounds.reset_index().to_markdown(index=False))


def repeats_table(df: pd.DataFrame) -> str:
    spread = df.groupby(["task", "action_space", "n_envs"])["fraction_of_bound"].agg(["min", "median", "max", "count"])
    return ("How much one point of the table above varies: the fraction of the bound over repeated measurements"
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
