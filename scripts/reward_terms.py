"""What a policy was rewarded for during training: each reward term's per-step mean in train.csv,
averaged over windows of frames, as JSON lines (one per window). Look at these before tuning a reward.

    python scripts/reward_terms.py outputs/runs/push/jv/seed0
    python scripts/reward_terms.py outputs/runs/push/jv/seed0 --window 500000 --label "push 2.0" >> docs/bench/reward_terms.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

COUNTS = ("unstable", "object_lost")  # train.csv holds their totals since the start: per window, the increase


def windows(log: pd.DataFrame, window: int) -> pd.DataFrame:
    """Per `window` frames: the means of ER, training success and every reward_* column, and how
    many episodes ended unstable or with the box off the table."""
    columns = ["er_mean", "success"] + [c for c in log.columns if c.startswith("reward_")]
    binned = log.assign(window=(log["frames"] - 1) // window)
    groups = binned.groupby("window")
    table = groups[columns].mean()
    table.insert(0, "frames_to", groups["frames"].max())
    for count in COUNTS:
        if count in log:
            totals = groups[count].max()
            table[count] = totals.diff().fillna(totals)
    return table.reset_index(drop=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, help="a run folder with train.csv")
    parser.add_argument("--window", type=int, default=250_000, help="frames per window (default 250000)")
    parser.add_argument("--label", default="", help="a name for the run, copied into every line")
    args = parser.parse_args()
    log_path = args.run_dir / "train.csv"
    if not log_path.is_file():
        parser.error(f"{log_path} does not exist; give a run folder that has trained (it holds train.csv)")
    if args.window < 1:
        parser.error(f"--window={args.window} must be >= 1 frame")
    for row in windows(pd.read_csv(log_path), args.window).to_dict("records"):
        print(
            json.dumps(
                {"run": str(args.run_dir), "label": args.label} | {k: round(float(v), 4) for k, v in row.items()}
            )
        )


if __name__ == "__main__":
    main()
