"""Render docs/benchmarks.md from the JSON lines the benchmarks printed (docs/bench/*.jsonl).

    python bench/env_throughput.py | tee docs/bench/env_throughput.jsonl
    python bench/env_throughput.py --spaces mi_delta_cp oi_delta_cp jv --sizes 256 1024 --repeat 4 \
        | tee docs/bench/env_throughput_repeats.jsonl
    python bench/per_world_models.py | tee docs/bench/per_world_models.jsonl
    python bench/eval.py           | tee docs/bench/eval.jsonl
    python bench/sweep.py          | tee docs/bench/sweep.jsonl
    python bench/learning.py ...   # appends to docs/bench/learning.jsonl itself
    python bench/ppo_update.py     | tee docs/bench/ppo_update.jsonl
    python scripts/render_benchmarks.py
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import pandas as pd

from pipeline.report.tables import replace_between

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "docs" / "bench"
COMMANDS = {
    "env_throughput": "python bench/env_throughput.py",
    "env_throughput_repeats": "python bench/env_throughput.py --spaces mi_delta_cp oi_delta_cp jv --sizes 256 1024 --repeat 4",
    "per_world_models": "python bench/per_world_models.py",
    "eval": "python bench/eval.py",
    "sweep": "python bench/sweep.py",
    "learning": "python bench/learning.py --task reach --spaces all --seeds 0 1 2; python bench/learning.py --task push --spaces all --seeds 0",
    "ppo_update": "python bench/ppo_update.py",
    "reward_terms": "python scripts/reward_terms.py RUN_DIR --window 500000 --label '...' >> docs/bench/reward_terms.jsonl",
    "tune": "python -m pipeline -m +sweep=tune task=push hydra.sweeper.n_trials=4   # appends to docs/bench/tune.jsonl",
}


def load(name: str) -> pd.DataFrame | None:
    path = BENCH / f"{name}.jsonl"
    if not path.exists():
        return None
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.startswith("{")]
    if not rows:
        return None
    if name == "learning":  # push's frames to 80/95% from its binned curve, for rows of before it was stored so
        sys.path.insert(0, str(ROOT / "bench"))
        from learning import with_frames_to

        return with_frames_to(pd.DataFrame(rows))
    return pd.DataFrame(rows)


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
    parts = [
        "Policy steps per second of the batched TorchRL env (random actions):\n\n"
        + rates.reset_index().to_markdown(index=False),
        "Fraction of the physics bound, the issue's: mujoco.rollout of the same scene and substeps, 2 threads, constant"
        " controls (the median ratio of alternating env and bound segments):\n\n"
        + _fractions(df, "fraction_of_bound").to_markdown(index=False),
        "Fraction of the batch bound: mujoco.batch.Batch, the env's own physics engine, on the same scene,"
        " substeps, threads and recorded fields, constant controls:\n\n"
        + _fractions(df, "fraction_of_batch_bound").to_markdown(index=False),
        "Physics bound (mujoco.rollout), policy steps/s, median over the spaces' measurements:\n\n"
        + _bounds(df, "bound_steps_per_s").to_markdown(index=False),
        "Batch bound (mujoco.batch.Batch), policy steps/s, median over the spaces' measurements:\n\n"
        + _bounds(df, "batch_bound_steps_per_s").to_markdown(index=False),
    ]
    return "\n\n".join(parts)


def repeats_table(df: pd.DataFrame) -> str:
    spread = df.groupby(["task", "action_space", "n_envs"])[["fraction_of_bound", "fraction_of_batch_bound"]].agg(
        ["min", "median", "max"]
    )
    spread.columns = [f"{column} {stat}" for column, stat in spread.columns]
    return (
        "How much one point of the table above varies: the fractions of the bounds over repeated measurements"
        " in one run:\n\n" + spread.reset_index().to_markdown(index=False)
    )


@functools.cache
def current_setups(task: str, space: str) -> frozenset[str]:
    """bench/learning.py's setup ids of (task, space) at today's defaults, one a precision that
    train.precision=auto resolves to (composed once per pair): the docs render alike on any machine."""
    sys.path.insert(0, str(ROOT / "bench"))
    from learning import setup_ids

    from pipeline.compose import compose_config

    return setup_ids(compose_config([f"task={task}", f"action_space={space}"]))


def at_current_setup(df: pd.DataFrame) -> pd.Series:
    """Rows whose setup id is their pair's current one (rows without a setup id are not)."""
    current = [
        isinstance(setup, str) and setup in current_setups(task, space)
        for task, space, setup in zip(df["task"], df["action_space"], df.get("setup", [None] * len(df)))
    ]
    return pd.Series(current, index=df.index, dtype=bool)


def at_defaults(df: pd.DataFrame) -> pd.Series:
    """Rows whose run used a pair's defaults: no overrides, or overrides that the defaults have since
    adopted (their setup id is the pair's current one)."""
    return df["overrides"].map(lambda o: not o) | at_current_setup(df)


def learning_table(df: pd.DataFrame) -> str:
    """Per (task, space): the default-config runs of the newest setup that measured that pair (the
    config hash `setup`; rows from before it existed: the newest commit), with the paper's simulated
    success beside; rows made with other overrides are listed after, as experiments."""
    from pipeline.control.action_spaces import ACTION_SPACE_NAMES
    from pipeline.report.tables import load_paper_table

    paper = load_paper_table().set_index(["task", "action_space"])
    df = df.assign(defaults=at_defaults(df))
    rows = []
    for (task, space), runs in df[df["defaults"]].groupby(["task", "action_space"], sort=False):
        key = "setup" if "setup" in runs and pd.notna(runs["setup"].iloc[-1]) else "commit"
        newest = runs[runs[key] == runs[key].iloc[-1]].drop_duplicates("seed", keep="last")  # a seed rerun: its newest
        ref = paper.loc[(task, space)] if (task, space) in paper.index else None
        rows.append(
            {
                "task": task,
                "action_space": space,
                "seeds": " ".join(str(s) for s in newest["seed"]),
                "SR sim [%] (median, min)": f"{100 * newest['sr_sim'].median():.0f} ({100 * newest['sr_sim'].min():.0f})",
                "paper SR sim [%]": f"{ref['sr_sim_mean']:.0f} ± {ref['sr_sim_std']:.0f}" if ref is not None else "",
                "budget [frames]": f"{newest['frames'].max():.0f}",
                "frames to 95% (median)": _median_or_dash(newest["frames_to_95"]),
                "train s (median)": f"{newest['seconds'].median():.0f}",
                "frames/s": f"{newest['frames_per_s'].median():.0f}",
                "precision": ",".join(sorted(set(newest["precision"]))),
                "commit": newest["commit"].iloc[-1],
                "current defaults": "yes"
                if key == "setup" and newest["setup"].iloc[-1] in current_setups(task, space)
                else "no",
            }
        )
    order = {name: i for i, name in enumerate(ACTION_SPACE_NAMES)}
    table = pd.DataFrame(rows)
    if not table.empty:
        table = table.sort_values(
            ["task", "action_space"], key=lambda c: c.map(order) if c.name == "action_space" else c
        )
    parts = [table.to_markdown(index=False) if not table.empty else "No default-config runs yet."]
    experiments = df[~df["defaults"]]
    if not experiments.empty:
        shown = experiments.assign(overrides=experiments["overrides"].map(" ".join))[
            ["task", "action_space", "seed", "overrides", "sr_sim", "frames_to_95", "seconds", "precision", "commit"]
        ]
        parts += [
            "",
            "Experiments (runs with overrides the defaults do not have, in the order they were made):",
            "",
            shown.to_markdown(index=False),
        ]
    return "\n".join(parts)


RERUN_KEY = ["task", "action_space", "seed", "setup", "precision", "bf16_units", "threads"]


def reruns_table(df: pd.DataFrame) -> str:
    """Runs made again at other commits with the same setup, seed, precision, CPU kind and threads:
    whether they ended where the first did (final success, frames to 80% and 95%), i.e. whether the
    commits between changed what the pipeline learns."""
    known = df.dropna(subset=["setup", "bf16_units", "threads"])
    rows = []
    for key, runs in known.groupby(RERUN_KEY, sort=False):
        if runs["commit"].nunique() < 2:
            continue
        outcome = ["sr_sim", "frames_to_80", "frames_to_95"]
        same = bool((runs[outcome].nunique(dropna=False) == 1).all())  # a missing value matches only a missing one
        rows.append(
            dict(zip(RERUN_KEY[:3], key[:3]))
            | {
                "commits": " ".join(runs["commit"]),
                "SR sim [%]": " ".join(f"{100 * v:.1f}" for v in runs["sr_sim"]),
                "frames to 95%": " ".join("–" if pd.isna(v) else f"{v:.0f}" for v in runs["frames_to_95"]),
                "same outcome": "yes" if same else "no",
            }
        )
    if not rows:
        return "No run made again at another commit yet."
    table = pd.DataFrame(rows)
    same = (table["same outcome"] == "yes").sum()
    return f"{same} of {len(table)} reruns ended exactly where their first run did.\n\n" + table.to_markdown(
        index=False
    )


def precision_table(df: pd.DataFrame) -> str:
    """Seeds trained in both precisions at today's setup (train.precision changes the setup id, so each
    precision has its own): the final simulated success of each, the newest run of either, and bf16's
    difference. A bf16 update rounds differently, so its run follows another trajectory from the first
    update on; the table shows how far that moves a result, beside what a seed does."""
    from pipeline.report.collect import space_sort_key

    newest = df[at_current_setup(df)].drop_duplicates(["task", "action_space", "seed", "precision"], keep="last")
    sr = newest.pivot_table(index=["task", "action_space", "seed"], columns="precision", values="sr_sim")
    if not {"fp32", "bf16"} <= set(sr.columns) or sr[["fp32", "bf16"]].dropna().empty:
        return "No seed trained in both precisions at today's setup yet."
    both = (100 * sr[["fp32", "bf16"]].dropna()).reset_index()
    both["order"] = both["action_space"].map(space_sort_key)
    both = both.sort_values(["task", "order", "seed"]).drop(columns="order")
    both["bf16 - fp32 [points]"] = both["bf16"] - both["fp32"]
    summary = []
    for task, runs in both.groupby("task", sort=False):
        diff = runs["bf16 - fp32 [points]"]
        summary.append(
            f"{task}, {len(runs)} in both precisions: bf16 - fp32 a median {diff.median():+.1f} points "
            f"({diff.min():+.1f} to {diff.max():+.1f})"
        )
    table = both.rename(columns={"fp32": "SR sim fp32 [%]", "bf16": "SR sim bf16 [%]"}).round(1)
    return "; ".join(summary) + ".\n\n" + table.to_markdown(index=False)


def readme_learning_table(df: pd.DataFrame) -> str:
    """The README's Results table: per space, both tasks' simulated success at the current defaults
    (median and min over the seeds measured), beside the paper's; '–' where no run is at the defaults."""
    from pipeline.control.action_spaces import ACTION_SPACE_NAMES
    from pipeline.report.collect import space_label, space_sort_key
    from pipeline.report.tables import load_paper_table

    paper = load_paper_table().set_index(["task", "action_space"])
    current = df[at_defaults(df)]
    lines = [
        "| space | reach SR sim [%] | seeds | paper | push SR sim [%] | seeds | paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for space in sorted(ACTION_SPACE_NAMES, key=space_sort_key):
        cells = [space_label(space)]
        for task in ("reach", "push"):
            runs = current[(current["task"] == task) & (current["action_space"] == space)]
            if "setup" in runs:
                runs = runs[runs["setup"].isin(current_setups(task, space))].drop_duplicates("seed", keep="last")
            else:
                runs = runs.iloc[0:0]
            sr = 100 * runs["sr_sim"]
            cells += [
                f"{sr.median():.0f}" + (f" (min {sr.min():.0f})" if len(sr) > 1 else "") if len(sr) else "–",
                " ".join(str(s) for s in sorted(runs["seed"])) or "–",
            ]
            ref = paper.loc[(task, space)] if (task, space) in paper.index else None
            cells.append(f"{ref['sr_sim_mean']:.0f} ± {ref['sr_sim_std']:.0f}" if ref is not None else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tune_table(df: pd.DataFrame) -> str:
    """Each +sweep=tune study's trials (pipeline/tune.py's history lines): the objective, each space's
    simulated success and the trial's values, the best trial marked; trial 0 of a study is the config's
    own values, the baseline."""
    parts = []
    for study, trials in df.groupby("study", sort=False):
        trials = trials.sort_values("trial")
        first = trials.iloc[0]
        best = trials.loc[trials["objective"].idxmax()]
        parts += [
            f"Study {study}: task {first['task']}, spaces {', '.join(first['spaces'])} at {first['frames']:,} frames; "
            f"{len(trials)} trials, the best trial {best['trial']} ({best['objective']:.3f}).",
            "",
        ]
        table = pd.DataFrame(
            {
                "trial": [f"**{t}**" if t == best["trial"] else str(t) for t in trials["trial"]],
                "objective": trials["objective"].round(3),
            }
        )
        for space in first["spaces"]:
            table[f"SR {space}"] = [row[space] for row in trials["sr_sim"]]
        for key in first["params"]:
            table[key.rsplit(".", 1)[-1]] = [
                f"{row[key]:.3g}" if isinstance(row[key], float) else row[key] for row in trials["params"]
            ]
        table["s"] = trials["seconds"].round().astype(int).to_numpy()
        table["date"] = trials["date"].to_numpy()
        parts += [table.to_markdown(index=False), ""]
    return "\n".join(parts).rstrip()


def _median_or_dash(values: pd.Series) -> str:
    """The median where every run reached the level, else how many did."""
    reached = values.dropna()
    if len(reached) < len(values):
        return f"{len(reached)}/{len(values)} reached"
    return f"{reached.median():.0f}"


def main() -> None:
    machine = "2 cores, 24 GiB, no GPU (the project's development machine)"
    parts = [
        "# Benchmarks",
        "",
        f"Measured on {machine}. Regenerate: run the commands below, then "
        "`python scripts/render_benchmarks.py`. Raw JSON lines: `docs/bench/`.",
        "",
    ]
    for name, command in COMMANDS.items():
        df = load(name)
        parts += [f"## {name}", "", f"`{command}`", ""]
        if df is None:
            parts += ["Not measured yet.", ""]
            continue
        render = {
            "env_throughput": env_table,
            "env_throughput_repeats": repeats_table,
            "learning": lambda d: (
                learning_table(d)
                + "\n\n### Reruns\n\n"
                + reruns_table(d)
                + "\n\n### bf16 against fp32\n\n"
                + precision_table(d)
            ),
            "tune": tune_table,
        }.get(name, lambda d: d.to_markdown(index=False))
        parts += [render(df), ""]
    (ROOT / "docs" / "benchmarks.md").write_text("\n".join(parts))
    learning = load("learning")
    if learning is not None:
        readme = ROOT / "README.md"
        readme.write_text(replace_between(readme.read_text(), "learning-table", readme_learning_table(learning)))


if __name__ == "__main__":
    main()
