"""How fast PPO learns reach: frames and wall seconds until the deterministic policy first reaches
95% success on the evaluation grid, and overall training frames per second. One JSON line per run:

    {"action_space", "seed", "frames_to_95", "seconds_to_95", "frames_per_s", "final_sr_grid", "held_95"}

held_95: the fraction of grid evaluations after the first >= 95% that stay >= 95% (1.0 = it held).
frames_to_95/seconds_to_95 are null when 95% was never reached within the budget.

    python bench/train_reach.py                 # jv, oi_delta_jv, mi_delta_jv, jp, cv x seeds 0-2
    python bench/train_reach.py --quick         # jv, seed 0
    python bench/train_reach.py --spaces jv --seeds 0 1 --frames 1000000
    python bench/train_reach.py --root outputs/sample   # reuse runs already there, train (and keep) the rest
"""
from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import pandas as pd

from pipeline.cli import run_stages
from pipeline.compose import compose_config


def measure(space: str, seed: int, root: Path, frames: int | None) -> dict:
    overrides = [f"action_space={space}", f"seed={seed}", "stages=[train]", "tracking=none", "train.progress=none",
                 f"paths.root={root}"] + ([f"train.frames={frames}"] if frames else [])
    cfg = compose_config(overrides)
    run_dir = Path(cfg.paths.run_dir)
    finished = run_dir / "train.csv"
    if not (finished.exists() and pd.read_csv(finished)["frames"].max() >= cfg.train.frames):
        run_stages(cfg)  # trains, or resumes an unfinished run
    log = pd.read_csv(run_dir / "train.csv")
    graded = log.dropna(subset=["sr_grid"])
    reached = graded[graded["sr_grid"] >= 0.95]
    first = reached.iloc[0] if len(reached) else None
    after = graded[graded["frames"] >= first["frames"]] if first is not None else graded.iloc[0:0]
    return {
        "action_space": space, "seed": seed,
        "frames_to_95": int(first["frames"]) if first is not None else None,
        "seconds_to_95": round(float(first["seconds"]), 1) if first is not None else None,
        "frames_per_s": round(float(log["frames"].iloc[-1] / log["seconds"].iloc[-1])),
        "final_sr_grid": float(graded["sr_grid"].iloc[-1]) if len(graded) else math.nan,
        "held_95": round(float((after["sr_grid"] >= 0.95).mean()), 3) if len(after) else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--spaces", nargs="+", default=["jv", "oi_delta_jv", "mi_delta_jv", "jp", "cv"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--frames", type=int, default=None, help="training budget (default: the config's train.frames)")
    parser.add_argument("--root", default=None, help="paths.root of the runs: reuse finished ones, keep new ones (default: a temporary folder)")
    args = parser.parse_args()
    spaces, seeds = (["jv"], [0]) if args.quick else (args.spaces, args.seeds)
    with tempfile.TemporaryDirectory() as tmp:
        for space in spaces:
            for seed in seeds:
                print(json.dumps(measure(space, seed, Path(args.root or tmp), args.frames)), flush=True)


if __name__ == "__main__":
    main()
