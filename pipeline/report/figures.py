"""The paper's figures as PNGs: ER learning curves, NTE vs real SR, velocity-limit robustness.

Bands and error bars are the 5th-95th percentiles across runs, as in the paper's captions,
computed here rather than by seaborn, which would bootstrap. Every
function returns None when its data is absent, so partial studies still produce what they can.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on CI or the device machines

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from pipeline.control.action_spaces import SPACES  # noqa: E402
from pipeline.report.collect import describe_space, space_label, space_sort_key, task_sort_key  # noqa: E402

PERCENTILES = (0.05, 0.95)
GRID_POINTS = 100
DPI = 110


def resample_curves(curves: pd.DataFrame, n_points: int = GRID_POINTS) -> pd.DataFrame:
    """Every run's ER on one frame grid per task, NaN outside the frames a run covered.

    Runs log at different frame counts, so percentiles across seeds need a shared grid.
    """
    pieces = []
    for task, in_task in curves.groupby("task"):
        grid = np.linspace(in_task["frames"].min(), in_task["frames"].max(), n_points)
        for (space, seed), run in in_task.groupby(["action_space", "seed"]):
            er = np.interp(grid, run["frames"], run["er_mean"], left=np.nan, right=np.nan)
            pieces.append(pd.DataFrame({"task": task, "action_space": space, "seed": seed, "frames": grid, "er": er}))
    columns = ["task", "action_space", "seed", "frames", "er", "family", "variant", "domain", "order"]
    if not pieces:
        return pd.DataFrame(columns=columns)
    resampled = pd.concat(pieces, ignore_index=True)
    spaces = resampled["action_space"].unique()
    info = pd.DataFrame([{"action_space": s, **describe_space(s)} for s in spaces])
    return resampled.merge(info, on="action_space")[columns]


def percentile_band(resampled: pd.DataFrame, by: str) -> pd.DataFrame:
    """Mean and 5th/95th percentile of ER across runs, per `by` value and frame."""
    grouped = resampled.dropna(subset=["er"]).groupby([by, "frames"])["er"]
    low, high = PERCENTILES
    return grouped.agg(mean="mean", low=lambda s: s.quantile(low), high=lambda s: s.quantile(high)).reset_index()


def _draw_bands(ax, stats: pd.DataFrame, by: str, labels: dict) -> None:
    palette = sns.color_palette("colorblind", n_colors=max(len(labels), 1))
    for color, (value, label) in zip(palette, labels.items()):
        s = stats[stats[by] == value]
        if s.empty:
            continue
        ax.plot(s["frames"], s["mean"], color=color, label=label)
        ax.fill_between(s["frames"], s["low"], s["high"], color=color, alpha=0.25, linewidth=0)


def plot_er_curves(resampled: pd.DataFrame, task: str):
    """One panel per group of spaces, one mean curve and 5-95 band per space."""
    in_task = resampled[resampled["task"] == task]
    if in_task.empty:
        return None
    stats = percentile_band(in_task, "action_space")
    panels = SPACES.panels()  # one per base space, JT in JP's (the registry's `panel`)
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2), sharey=True)
    for ax, (title, families) in zip(axes, panels):
        spaces = sorted(set(in_task.loc[in_task["family"].isin(families), "action_space"]), key=space_sort_key)
        _draw_bands(ax, stats, "action_space", {s: space_label(s) for s in spaces})
        ax.set_title(title)
        ax.set_xlabel("frames")
        if spaces:
            ax.legend(fontsize="small")
        else:
            ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)
    axes[0].set_ylabel("episodic reward")
    fig.suptitle(f"{task}: ER during training (mean, 5th-95th percentile across seeds)")
    fig.tight_layout()
    return fig


def plot_er_aggregates(resampled: pd.DataFrame, task: str):
    """Joint vs Cartesian and position vs velocity, pooling every run of each group.

    JT is in neither: it is not a position or velocity space and has no feedback loop to compare.
    """
    in_task = resampled[(resampled["task"] == task) & resampled["order"].isin(["position", "velocity"])]
    if in_task.empty:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True)
    for ax, (by, labels) in zip(
        axes, [("domain", {"joint": "J", "cartesian": "C"}), ("order", {"position": "P", "velocity": "V"})]
    ):
        _draw_bands(ax, percentile_band(in_task, by), by, labels)
        ax.set_title(" vs ".join(labels.values()))
        ax.set_xlabel("frames")
        ax.legend(fontsize="small")
    axes[0].set_ylabel("episodic reward")
    fig.suptitle(f"{task}: aggregated ER (mean, 5th-95th percentile across runs)")
    fig.tight_layout()
    return fig


def plot_nte_vs_sr(runs: pd.DataFrame, nte: str):
    """Each evaluated policy's tracking error (`nte_sim` or `nte_real`) against its real SR."""
    points = runs[runs["evaluated"]].dropna(subset=[nte, "sr_real"])
    if points.empty:
        return None
    tasks = sorted(points["task"].unique(), key=task_sort_key)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        data = points[points["task"] == task].assign(
            SR=lambda d: 100 * d["sr_real"],
            family=lambda d: d["family"].str.upper(),
            variant=lambda d: d["variant"].map({"base": "base", "oi": "OIΔ", "mi": "MIΔ"}),
        )
        sns.scatterplot(data=data, x=nte, y="SR", hue="family", style="variant", ax=ax)
        ax.set_title(task)
        ax.set_xlabel(f"NTE ({nte.split('_')[1]})")
        ax.set_ylabel("SR real [%]")
    fig.tight_layout()
    return fig


def _errorbars(ax, data: pd.DataFrame, y: str, order: list[str]) -> None:
    """Mean per velocity fraction with 5th-95th percentile bars, one line per action space."""
    low, high = PERCENTILES
    palette = sns.color_palette("colorblind", n_colors=len(order))
    for color, space in zip(palette, order):
        rows = data[data["space"] == space].dropna(subset=[y])
        if rows.empty:
            continue
        stats = rows.groupby("velocity_fraction")[y].agg(
            mean="mean", low=lambda s: s.quantile(low), high=lambda s: s.quantile(high)
        )
        # Percentiles of equal values can land a rounding error past the mean; bars can't be negative.
        below = (stats["mean"] - stats["low"]).clip(lower=0)
        above = (stats["high"] - stats["mean"]).clip(lower=0)
        ax.errorbar(stats.index, stats["mean"], yerr=[below, above], color=color, marker="o", capsize=3, label=space)
    ax.legend(fontsize="small")


def plot_robustness(runs: pd.DataFrame):
    """Delta spaces across velocity limits: real SR (top) and NTE (bottom), 5-95 error bars."""
    data = runs[runs["evaluated"] & runs["variant"].isin(["oi", "mi"])].dropna(subset=["velocity_fraction", "sr_real"])
    if data.empty:
        return None
    # The figure is about the real setup; fall back to the simulated NTE where real is absent.
    nte = "nte_real" if data["nte_real"].notna().any() else "nte_sim"
    data = data.assign(SR=100 * data["sr_real"], space=data["action_space"].map(space_label))
    order = [space_label(s) for s in sorted(set(data["action_space"]), key=space_sort_key)]
    tasks = sorted(data["task"].unique(), key=task_sort_key)
    fig, axes = plt.subplots(2, len(tasks), figsize=(5 * len(tasks), 6), sharex="col", squeeze=False)
    for column, task in enumerate(tasks):
        in_task = data[data["task"] == task]
        _errorbars(axes[0, column], in_task, "SR", order)
        _errorbars(axes[1, column], in_task, nte, order)
        axes[0, column].set_ylabel("SR real [%]")
        axes[1, column].set_ylabel(f"NTE ({nte[4:]})")
        axes[0, column].set_title(f"{task}: one-step (OI) vs multi-step (MI) integration")
        axes[1, column].set_xlabel("velocity limit (fraction of the robot's)")
    fig.tight_layout()
    return fig


def plot_gap_budget(gap: pd.DataFrame, task: str):
    """Success lost per twin factor and action space (tables.gap_table): removing it from the twin
    (left) and adding it alone to the ideal twin (right), percentage points."""
    in_task = gap[gap["task"] == task] if gap is not None and len(gap) else None
    if in_task is None or in_task.empty:
        return None
    factors = list(dict.fromkeys(in_task["factor"]))
    labels = dict(zip(in_task["factor"], in_task["factor_label"]))
    spaces = sorted(set(in_task["action_space"]), key=space_sort_key)
    fig, axes = plt.subplots(1, 2, figsize=(2.0 + 1.8 * len(factors), max(3.2, 1.8 + 0.45 * len(spaces))), sharey=True)
    for ax, (key, title) in zip(
        axes,
        [
            ("removed", "SR gained by removing it from the twin"),
            ("alone", "SR lost by adding it alone to the ideal twin"),
        ],
    ):
        grid = in_task.pivot(index="action_space", columns="factor", values=key).reindex(index=spaces, columns=factors)
        grid.index = [space_label(s) for s in grid.index]
        grid.columns = [labels[f] for f in grid.columns]
        sns.heatmap(
            grid,
            ax=ax,
            annot=True,
            fmt=".0f",
            cmap="RdBu_r",
            center=0,
            vmin=-50,
            vmax=50,
            cbar=False,
            linewidths=0.5,
            annot_kws={"fontsize": "small"},
        )
        ax.set_title(f"{title} [pp]", fontsize="medium")
        ax.set_xlabel("")
        ax.tick_params(axis="x", labelrotation=45)
        for tick in ax.get_xticklabels():
            tick.set_horizontalalignment("right")
    axes[0].set_ylabel("action space")
    fig.suptitle(f"{task}: the sim-to-real gap budget per twin factor")
    fig.tight_layout()
    return fig


def write_figures(
    runs: pd.DataFrame,
    curves: pd.DataFrame,
    robustness_runs: pd.DataFrame | None,
    out_dir: Path,
    gap: pd.DataFrame | None = None,
) -> tuple[list[Path], list[str]]:
    """All figures into out_dir/figures; returns the files written and notes on the ones not drawn.
    `gap`: tables.gap_table, for the gap budget figures."""
    figure_dir = out_dir / "figures"
    figure_dir.mkdir(parents=True, exist_ok=True)
    resampled = resample_curves(curves)
    tasks = sorted(set(runs["task"]) | set(curves["task"]), key=task_sort_key)
    planned = {}
    for task in tasks:
        planned[f"er_curves_{task}.png"] = lambda t=task: plot_er_curves(resampled, t)
        planned[f"er_aggregates_{task}.png"] = lambda t=task: plot_er_aggregates(resampled, t)
    for nte in ("nte_sim", "nte_real"):
        planned[f"{nte}_vs_sr_real.png"] = lambda n=nte: plot_nte_vs_sr(runs, n)
    has_robustness = robustness_runs is not None and not robustness_runs.empty
    planned["robustness_velocity_limit.png"] = lambda: plot_robustness(robustness_runs) if has_robustness else None
    for task in tasks:
        planned[f"gap_budget_{task}.png"] = lambda t=task: plot_gap_budget(gap, t)

    written, notes = [], []
    for name, draw in planned.items():
        fig = draw()
        if fig is None:
            notes.append(f"{name}: not drawn, no data for it")
            continue
        path = figure_dir / name
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        written.append(path)
    return written, notes
