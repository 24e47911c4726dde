"""Learning curves from docs/bench/learning.jsonl (each row's `curve_points`), one line per seed,
coloured by a config value the rows differ in: by default fp32 against bf16 PPO updates
(train.precision), at today's defaults otherwise. Also prints, per (space, value), the median over
seeds of the final simulated success and of the frames to 95%, the numbers docs/learning.md cites.

    python scripts/plot_learning.py --task reach --spaces jv cp --out docs/figures/reach_precision.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from learning import OUT, curve_of, setup_ids, with_frames_to  # noqa: E402

from pipeline.compose import compose_config  # noqa: E402
from pipeline.control.action_spaces import ACTION_SPACE_NAMES  # noqa: E402
from pipeline.report.collect import space_label  # noqa: E402


def matching_rows(rows: pd.DataFrame, task: str, spaces: list[str], key: str, values: list[str]) -> pd.DataFrame:
    """The rows of (task, space) whose setup is today's defaults with `key=value`, for each value."""
    picked = []
    for space in spaces:
        for value in values:
            setups = setup_ids(compose_config([f"task={task}", f"action_space={space}", f"{key}={value}"]))
            runs = rows[(rows["task"] == task) & (rows["action_space"] == space) & rows["setup"].isin(setups)]
            picked.append(runs.assign(value=value))
    return pd.concat(picked, ignore_index=True) if picked else pd.DataFrame()


def long_curves(runs: pd.DataFrame) -> pd.DataFrame:
    pieces = []
    for _, run in runs.dropna(subset=["curve_points"]).iterrows():
        points = pd.DataFrame(curve_of(run), columns=["frames", "success"])
        pieces.append(points.assign(action_space=run["action_space"], seed=run["seed"], value=run["value"]))
    return pd.concat(pieces, ignore_index=True) if pieces else pd.DataFrame()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=["reach", "push"], default="reach")
    parser.add_argument("--spaces", nargs="+", default=["jv", "cp"], choices=ACTION_SPACE_NAMES)
    parser.add_argument("--key", default="train.precision", help="the config value the rows differ in")
    parser.add_argument("--values", nargs="+", default=["fp32", "bf16"])
    parser.add_argument("--out", default=None, help="the PNG to write (default: print the summary only)")
    args = parser.parse_args()
    rows = with_frames_to(
        pd.DataFrame([json.loads(line) for line in OUT.read_text().splitlines() if line.startswith("{")])
    )
    runs = matching_rows(rows, args.task, args.spaces, args.key, args.values)
    if runs.empty:
        raise SystemExit(f"no {args.task} rows of {args.spaces} at today's defaults with {args.key} in {args.values}")
    summary = runs.groupby(["action_space", "value"]).agg(
        seeds=("seed", lambda s: " ".join(str(x) for x in sorted(s))),
        sr_sim_median=("sr_sim", "median"),
        sr_sim_min=("sr_sim", "min"),
        frames_to_95_median=("frames_to_95", "median"),
        train_s_median=("seconds", "median"),
    )
    print(summary.to_string())
    if args.out:
        curves = long_curves(runs)
        curves["space"] = curves["action_space"].map(space_label)
        grid = sns.relplot(
            data=curves,
            x="frames",
            y="success",
            hue="value",
            hue_order=args.values,
            units="seed",
            estimator=None,
            col="space",
            kind="line",
            height=3.2,
            aspect=1.2,
            alpha=0.8,
        )
        ylabel = "grid success (deterministic)" if args.task == "reach" else "training success (per 0.25M frames)"
        grid.set_axis_labels("frames", ylabel)
        grid.legend.set_title(args.key)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        grid.savefig(args.out, dpi=110)
        plt.close("all")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
