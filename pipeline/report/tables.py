"""The paper's table `tab:sim2real` from our runs, the paper's numbers beside ours.

Cells are mean ± std over the evaluated policies (the best 3 of 5 seeds by `er_final`), the sim
columns over the same policies as the real ones, in the paper's units (SR and ECV in percent). A real
column's cell, where the runs were evaluated on several twin draws, is the mean over seeds and draws
± the std over every (seed, draw) pair, so its spread shows both.
The best value of each column is bold: the highest SR, the lowest ACC, ECV and OTE, compared as
printed, so ties are all bold as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from pipeline.report.collect import (
    DRAW_KEYS,
    TASKS,
    describe_space,
    space_label,
    space_order,
    space_sort_key,
    task_sort_key,
)

PAPER_TABLE = Path(__file__).parent / "reference" / "paper_table.csv"
TASK_TITLES = {"reach": "Reaching", "push": "Pushing"}


@dataclass(frozen=True)
class Column:
    """One column of the table: where its numbers come from and how they are shown."""

    key: str  # also the prefix of the paper's `<key>_mean`, `<key>_std` columns
    header: str
    metric: str  # column of the runs table
    scale: float  # runs-table value -> paper unit
    unit: str
    decimals: int
    best: str  # "max" or "min"
    tasks: tuple[str, ...]


COLUMNS = (
    Column("sr_sim", "SR (sim)", "sr_sim", 100.0, "%", 0, "max", TASKS),
    Column("sr_real", "SR (real)", "sr_real", 100.0, "%", 0, "max", TASKS),
    # The paper's ACC is missing exactly where nothing ran on the real robot: it is real accuracy.
    Column("acc_cm", "ACC", "acc_real_cm", 1.0, "cm", 2, "min", TASKS),
    # JT push has an ECV but was never run on the real robot: the paper's ECV is the simulated one.
    Column("ecv", "ECV", "ecv_sim", 100.0, "%", 0, "min", TASKS),
    Column("ote_rad", "OTE", "ote_rad", 1.0, "rad", 2, "min", ("reach",)),
)


def columns_for(task: str) -> list[Column]:
    """The paper's columns for a task (OTE is reported for reaching only)."""
    return [c for c in COLUMNS if task in c.tasks]


def load_paper_table(path: Path = PAPER_TABLE) -> pd.DataFrame:
    """The transcribed paper table: one row per (task, action space), empty cells as NaN."""
    return pd.read_csv(path)


def _rounded(value: float, decimals: int) -> float:
    """The value as the table prints it, so 'best' means best as a reader sees it."""
    return float(f"{value:.{decimals}f}") if not math.isnan(value) else math.nan


def _best_mask(values: pd.Series, column: Column) -> pd.Series:
    shown = values.map(lambda v: _rounded(v, column.decimals))
    if shown.isna().all():
        return pd.Series(False, index=values.index)
    target = shown.max() if column.best == "max" else shown.min()
    return shown == target


def cell_values(chosen: pd.DataFrame, metric: str, draws: pd.DataFrame | None) -> tuple[float, list[float], int]:
    """(mean, the values the std is taken over, number of seeds with a value) of one cell: per seed its
    value; for a real metric of a run with twin draws, its per-draw values (the seed's value is their mean)."""
    per_seed, spread = [], []
    for _, run in chosen.iterrows():
        if math.isnan(run[metric]):
            continue
        per_seed.append(run[metric])
        mine = None
        if draws is not None and metric in DRAW_KEYS and len(draws):
            mine = draws[
                (draws["task"] == run["task"])
                & (draws["action_space"] == run["action_space"])
                & (draws["seed"] == run["seed"])
            ][metric].dropna()
        spread += list(mine) if mine is not None and len(mine) else [run[metric]]
    mean = sum(per_seed) / len(per_seed) if per_seed else math.nan
    return mean, spread, len(per_seed)


def build_table(
    runs: pd.DataFrame, paper: pd.DataFrame, ddof: int = 1, draws: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Long table, one row per (task, action space, column): ours, the paper's, and which is best.

    Tasks are those with runs; spaces are the paper's 13 plus any others we ran, in the paper's order.
    `draws` (collect's per-draw table) widens the real columns' std to seeds and twin draws.
    """
    rows = []
    evaluated = runs[runs["evaluated"]] if not runs.empty else runs
    for task in sorted(runs["task"].unique(), key=task_sort_key):
        in_task = runs[runs["task"] == task]
        spaces = sorted(set(space_order()) | set(in_task["action_space"]), key=space_sort_key)
        for space in spaces:
            trained = in_task[in_task["action_space"] == space]
            chosen = evaluated[(evaluated["task"] == task) & (evaluated["action_space"] == space)]
            reference = paper[(paper["task"] == task) & (paper["action_space"] == space)]
            for column in columns_for(task):
                mean, spread, n = cell_values(chosen, column.metric, draws)
                spread = pd.Series(spread, dtype=float) * column.scale
                rows.append(
                    {
                        "task": task,
                        "action_space": space,
                        "label": space_label(space),
                        "column": column.key,
                        "header": column.header,
                        "unit": column.unit,
                        "n_runs": len(trained),
                        "n_evaluated": len(chosen),
                        "n": n,
                        "n_values": len(spread),
                        "mean": mean * column.scale,
                        "std": spread.std(ddof=ddof) if len(spread) > ddof else math.nan,
                        "paper_mean": _paper_value(reference, column.key, "mean"),
                        "paper_std": _paper_value(reference, column.key, "std"),
                    }
                )
    table = pd.DataFrame(
        rows,
        columns=[
            "task",
            "action_space",
            "label",
            "column",
            "header",
            "unit",
            "n_runs",
            "n_evaluated",
            "n",
            "n_values",
            "mean",
            "std",
            "paper_mean",
            "paper_std",
        ],
    )
    return _mark_best(table)


def _paper_value(reference: pd.DataFrame, key: str, stat: str) -> float:
    name = f"{key}_{stat}"
    if reference.empty or name not in reference.columns:
        return math.nan
    return float(reference[name].iloc[0])


def _mark_best(table: pd.DataFrame) -> pd.DataFrame:
    """Add `best` (ours) and `paper_best`, per task and column."""
    table = table.assign(best=False, paper_best=False)
    by_key = {c.key: c for c in COLUMNS}
    for (_, key), cells in table.groupby(["task", "column"], sort=False):
        table.loc[cells.index, "best"] = _best_mask(cells["mean"], by_key[key])
        table.loc[cells.index, "paper_best"] = _best_mask(cells["paper_mean"], by_key[key])
    return table


def missing_pieces(table: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    """Plain-language list of what the table could not fill."""
    notes = [f"task `{t}`: no runs" for t in TASKS if t not in set(runs.get("task", []))]
    for (task, space), cells in table.groupby(["task", "action_space"], sort=False):
        n_runs, n_eval = int(cells["n_runs"].iloc[0]), int(cells["n_evaluated"].iloc[0])
        if n_runs == 0:
            notes.append(f"{task}/{space}: no runs")
            continue
        if n_eval == 0:
            notes.append(f"{task}/{space}: {n_runs} run(s) but none with er_final, so none evaluated")
            continue
        empty = cells[(cells["n"] == 0) & cells["paper_mean"].notna()]["header"].tolist()
        if empty:
            notes.append(f"{task}/{space}: no values for {', '.join(empty)}")
    return notes


def _cell(mean: float, std: float, decimals: int) -> str:
    if math.isnan(mean):
        return ""
    if math.isnan(std):
        return f"{mean:.{decimals}f}"
    return f"{mean:.{decimals}f} ± {std:.{decimals}f}"


def _decimals(key: str) -> int:
    return next(c.decimals for c in COLUMNS if c.key == key)


def to_markdown(table: pd.DataFrame, notes: list[str] = ()) -> str:
    """One Markdown table per task, ours then the paper's value in each column."""
    lines = [
        "# Sim-to-real transfer evaluation (paper Table `tab:sim2real`)",
        "",
        "Ours: mean ± std over the evaluated policies (best 3 seeds by final simulated reward); "
        "**bold** is the best of each column (highest SR, lowest ACC/ECV/OTE). "
        "SR and ECV in percent, ACC (real robot) in cm, OTE in rad; ECV is the simulated one. "
        "`n` is evaluated/trained runs. Real columns of runs evaluated on several twin draws: the mean "
        "over seeds and draws ± the std over every (seed, draw) pair.",
        "",
    ]
    if table.empty:
        lines.append("No runs were found, so there is nothing to tabulate.")
    for task, rows in table.groupby("task", sort=False):
        keys = list(dict.fromkeys(rows["column"]))
        headers = {r["column"]: f"{r['header']} [{r['unit']}]" for _, r in rows.iterrows()}
        lines += [f"## {TASK_TITLES.get(task, task)}", ""]
        lines.append("| Action space | n | " + " | ".join(f"{headers[k]} | paper" for k in keys) + " |")
        lines.append("|---|---|" + "---|---|" * len(keys))
        for space, cells in rows.groupby("action_space", sort=False):
            first = cells.iloc[0]
            parts = [first["label"], f"{first['n_evaluated']}/{first['n_runs']}"]
            for key in keys:
                cell = cells[cells["column"] == key].iloc[0]
                d = _decimals(key)
                ours = _cell(cell["mean"], cell["std"], d) or "–"
                if cell["best"]:
                    ours = f"**{ours}**"
                if 0 < cell["n"] < cell["n_evaluated"]:
                    ours += f" (n={cell['n']})"
                paper = _cell(cell["paper_mean"], cell["paper_std"], d) or "–"
                parts += [ours, f"**{paper}**" if cell["paper_best"] else paper]
            lines.append("| " + " | ".join(parts) + " |")
        lines.append("")
    if notes:
        lines += ["## Missing or skipped", "", *[f"- {n}" for n in notes], ""]
    return "\n".join(lines)


def _latex_label(space: str) -> str:
    info = describe_space(space)
    if info["domain"] is None:
        return space.replace("_", r"\_")
    return space_label(space).replace("Δ", r"$\Delta$")


def _latex_cell(mean: float, std: float, decimals: int, bold: bool) -> str:
    text = _cell(mean, std, decimals).replace("±", r"\pm")
    if not text:
        return "--"
    return rf"$\mathbf{{{text}}}$" if bold else f"${text}$"


def to_latex(table: pd.DataFrame) -> str:
    """A booktabs table laid out as the paper's: tasks side by side, families separated by rules."""
    if table.empty:
        return "% No runs were found, so there is nothing to tabulate.\n"
    tasks = list(dict.fromkeys(table["task"]))
    keys = {t: list(dict.fromkeys(table[table["task"] == t]["column"])) for t in tasks}
    headers = dict(zip(table["column"], table["header"]))
    units = dict(zip(table["column"], table["unit"]))
    arrows = {c.key: r"$\uparrow$" if c.best == "max" else r"$\downarrow$" for c in COLUMNS}
    spec = "l" + "".join("c" * len(keys[t]) for t in tasks)
    lines = [
        r"\begin{table*}",
        r"\centering",
        r"\caption{Sim-to-real transfer evaluation (our runs): mean $\pm$ std over the evaluated policies; "
        r"SR and ECV in \%, ACC in cm, OTE in rad. The paper's values are in table.csv and table.md.}",
        r"\label{tab:sim2real-ours}",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        r"\textbf{Action space} & "
        + " & ".join(rf"\multicolumn{{{len(keys[t])}}}{{c}}{{\textbf{{{TASK_TITLES.get(t, t)}}}}}" for t in tasks)
        + r" \\",
    ]
    start = 2
    rules = []
    for t in tasks:
        rules.append(rf"\cmidrule(lr){{{start}-{start + len(keys[t]) - 1}}}")
        start += len(keys[t])
    lines.append(" ".join(rules))
    lines.append(
        " & "
        + " & ".join(
            rf"\textbf{{{headers[k]}}} [{units[k]}] {arrows[k]}".replace("%", r"\%") for t in tasks for k in keys[t]
        )
        + r" \\"
    )
    lines.append(r"\midrule")
    spaces = sorted(set(table["action_space"]), key=space_sort_key)
    previous_family = None
    for space in spaces:
        family = describe_space(space)["family"]
        if previous_family is not None and family != previous_family:
            lines.append(r"\midrule")
        previous_family = family
        cells = [_latex_label(space)]
        for t in tasks:
            for k in keys[t]:
                row = table[(table["task"] == t) & (table["action_space"] == space) & (table["column"] == k)]
                if row.empty:
                    cells.append("--")
                    continue
                r = row.iloc[0]
                cells.append(_latex_cell(r["mean"], r["std"], _decimals(k), bool(r["best"])))
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table*}", ""]
    return "\n".join(lines)


def write_tables(table: pd.DataFrame, out_dir: Path, notes: list[str] = ()) -> dict[str, Path]:
    """table.md, table.tex and table.csv (ours and the paper's side by side) into out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"table_md": out_dir / "table.md", "table_tex": out_dir / "table.tex", "table_csv": out_dir / "table.csv"}
    paths["table_md"].write_text(to_markdown(table, notes))
    paths["table_tex"].write_text(to_latex(table))
    table.to_csv(paths["table_csv"], index=False)
    return paths


# --- the gap budget ------------------------------------------------------------------------------

GAP_TOTALS = (("sr_ideal_gap", "sim - ideal twin"), ("sr_twin_gap", "ideal twin - twin"))


def gap_table(gap: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """Success lost per (task, action space, factor) in percentage points, mean over the evaluated
    seeds that have a gap budget: `removed` (SR gained by removing it from the twin) and `alone` (SR
    lost by adding it alone to the ideal twin), with the totals and the seeds averaged."""
    columns = [
        "task",
        "action_space",
        "label",
        "factor",
        "factor_label",
        "n",
        "removed",
        "alone",
        *(k for k, _ in GAP_TOTALS),
    ]
    if gap.empty:
        return pd.DataFrame(columns=columns)
    evaluated = runs[runs["evaluated"]][["task", "action_space", "seed"]] if len(runs) else runs
    rows = gap.merge(evaluated, on=["task", "action_space", "seed"])
    if rows.empty:
        return pd.DataFrame(columns=columns)
    order = list(dict.fromkeys(rows["factor"]))  # as pipeline.real.twin.FACTORS lists them
    table = (
        rows.groupby(["task", "action_space", "factor"], sort=False)
        .agg(
            factor_label=("label", "first"),
            n=("seed", "nunique"),
            removed=("sr_removed", "mean"),
            alone=("sr_alone", "mean"),
            **{k: (k, "mean") for k, _ in GAP_TOTALS},
        )
        .reset_index()
    )
    for key in ("removed", "alone", *(k for k, _ in GAP_TOTALS)):
        table[key] *= 100.0
    table["label"] = table["action_space"].map(space_label)
    table = table.assign(
        _t=table["task"].map(task_sort_key),
        _s=table["action_space"].map(space_sort_key),
        _f=table["factor"].map(order.index),
    )
    return table.sort_values(["_t", "_s", "_f"]).drop(columns=["_t", "_s", "_f"])[columns].reset_index(drop=True)


def gap_markdown(table: pd.DataFrame) -> str:
    """One Markdown table per task: per space, each factor's `removed / alone` in percentage points."""
    lines = [
        "# The sim-to-real gap budget",
        "",
        "Success (percentage points) each twin factor costs, mean over the evaluated seeds with a gap "
        "budget (`python -m pipeline.stages.gap`): **removed** = SR of the twin without the factor minus "
        "SR of the twin; **alone** = SR of the ideal twin (every factor off) minus SR of the ideal twin "
        "with only this factor. Positive: the factor costs success. `sim - ideal twin` is what the twin's "
        "own structure costs (1 kHz controller, gravity from the nominal model); `ideal twin - twin` is "
        "what the factors cost together, interactions included. Factors: pipeline/real/twin.py, "
        "docs/real_robot.md.",
        "",
    ]
    if table.empty:
        return "\n".join(lines + ["No run has a gap budget: run the gap stage (stages=[...,gap]).", ""])
    for task, in_task in table.groupby("task", sort=False):
        factors = list(dict.fromkeys(in_task["factor"]))
        labels = dict(zip(in_task["factor"], in_task["factor_label"]))
        lines += [
            f"## {TASK_TITLES.get(task, task)}",
            "",
            "| Action space | n | "
            + " | ".join(h for _, h in GAP_TOTALS)
            + " | "
            + " | ".join(f"{labels[f]} (removed / alone)" for f in factors)
            + " |",
            "|---|---|" + "---|" * (len(GAP_TOTALS) + len(factors)),
        ]
        for _, cells in in_task.groupby("action_space", sort=False):
            first = cells.iloc[0]
            by_factor = cells.set_index("factor")
            parts = [first["label"], str(int(first["n"]))]
            parts += [_pp(first[k]) for k, _ in GAP_TOTALS]
            parts += [
                f"{_pp(by_factor.at[f, 'removed'])} / {_pp(by_factor.at[f, 'alone'])}" if f in by_factor.index else "–"
                for f in factors
            ]
            lines.append("| " + " | ".join(parts) + " |")
        lines.append("")
    return "\n".join(lines)


def _pp(value: float) -> str:
    return "–" if value is None or math.isnan(value) else f"{value:+.0f}"


def write_gap(table: pd.DataFrame, out_dir: Path) -> dict[str, Path]:
    """gap.md and gap.csv into out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"gap_md": out_dir / "gap.md", "gap_csv": out_dir / "gap.csv"}
    paths["gap_md"].write_text(gap_markdown(table))
    table.to_csv(paths["gap_csv"], index=False)
    return paths


def replace_between(text: str, name: str, body: str) -> str:
    """text with the part between <!-- name:begin --> and <!-- name:end --> replaced by body."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    head, rest = text.split(begin, 1)
    return head + begin + "\n" + body + "\n" + end + rest.split(end, 1)[1]
