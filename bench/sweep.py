"""Wall time of sweeps, to size the whole study. One JSON line per sweep:

    {"sweep", "runs", "wall_s", "per_run_s"}

- smoke: all 26 (task, action space) combinations at tiny budgets (`+sweep=smoke`);
- reach_13x1: reach x 13 action spaces x seed 0 at the default budget, every stage;
- push_jv_1: push x jv x seed 0 at --push-frames (push runs cost more than reach runs: bigger
  network, longer episodes), scaled to the default budget per frame;
and an extrapolation line for the paper's sweep (13 x 2 x 5 runs) from the measured per-run times.

`--estimate` runs nothing: it sizes the paper's sweep from the runs bench/learning.py measured at
today's defaults (docs/bench/learning.jsonl, rows whose setup id is the pair's current one), each
pair's median training time x 5 seeds (a pair not measured yet: its task's median, named in
`unmeasured`), plus the twin stages the study adds per pair (docs/bench/eval_stages.jsonl: eval_real
for real.select_top_k seeds, the gap stage for real.gap_top_k, scaled to today's eval.episodes), two runs at a time when the rows were
measured at one thread each (2 cores; rows at other thread counts are left out while one-thread rows exist):

    {"sweep", "runs", "wall_s", "per_run_s", "jobs", "train_s_median", "unmeasured", "precision"}

`--precision bf16` (or fp32) counts only the rows trained at that precision: the study's time on a CPU
that multiplies bf16 natively, or on one that does not (rows of either kind of CPU mix otherwise).

    python bench/sweep.py --root outputs/sample   # keeps the runs (the README's table comes from them)
    python bench/sweep.py --quick                 # smoke only
    python bench/sweep.py --estimate >> docs/bench/sweep.jsonl
    python bench/sweep.py --estimate --precision bf16 >> docs/bench/sweep.jsonl
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.config import PRECISIONS
from pipeline.control.action_spaces import ACTION_SPACE_NAMES

SPACES = ",".join(ACTION_SPACE_NAMES)  # Hydra's sweep syntax for all of them


def timed_multirun(overrides: list[str], runs: int, name: str, jobs: int) -> dict:
    command = [
        sys.executable,
        "-m",
        "pipeline",
        "-m",
        *overrides,
        f"hydra.launcher.n_jobs={jobs}",
        "train.progress=none",
    ]
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    return {"sweep": name, "runs": runs, "wall_s": round(wall, 1), "per_run_s": round(wall / runs, 1), "jobs": jobs}


def estimate(rows, stages: list[dict], seeds: int = 5, precision: str | None = None) -> dict:
    """The paper's sweep sized from measured runs at today's defaults (see the module docstring):
    rows, bench/learning.py's lines as a DataFrame; stages, bench/eval.py --stages' lines; precision,
    only the rows trained at it (None: all)."""
    import statistics

    sys.path.insert(0, str(Path(__file__).parent))
    from learning import setup_ids

    from pipeline.compose import compose_config, load_config

    if precision is not None:
        rows = rows[rows["precision"] == precision]
    real = load_config(["+sweep=paper"]).real  # the study sends select_top_k seeds to the robot, gap_top_k to the gap
    if (rows["threads"] == 1).any():  # the study's runs go two at a time on one thread each: a run timed
        rows = rows[rows["threads"] == 1]  # alone on more threads would otherwise make every run count alone
    total, medians, unmeasured, threads = 0.0, {}, [], set()
    for task in ("reach", "push"):
        per_space = {}
        for space in ACTION_SPACE_NAMES:
            current = setup_ids(compose_config([f"task={task}", f"action_space={space}"]))
            runs = rows[(rows["task"] == task) & (rows["action_space"] == space) & rows["setup"].isin(current)]
            if not runs.empty:
                per_space[space] = float(runs["seconds"].median())
                threads |= set(runs["threads"].dropna().astype(int))
        if not per_space:
            at = f" in {precision}" if precision else ""
            raise SystemExit(f"no {task} run at today's defaults{at}: run bench/learning.py --task {task} first")
        medians[task] = round(statistics.median(per_space.values()))
        unmeasured += [f"{task}/{s}" for s in ACTION_SPACE_NAMES if s not in per_space]
        train = sum(per_space.get(s, medians[task]) for s in ACTION_SPACE_NAMES) * seeds

        episodes = load_config([f"task={task}"]).eval.episodes

        def stage_s(name: str) -> float:
            # Both stages run whole evaluations: their time scales with the episodes of one (rows
            # without `episodes` were measured at 27, eval.episodes' value before it was per task).
            times = [
                r["seconds"] * episodes / r.get("episodes", 27)
                for r in stages
                if r["stage"] == name and r["task"] == task
            ]
            return statistics.fmean(times) if times else 0.0

        twin = len(ACTION_SPACE_NAMES) * (real.select_top_k * stage_s("eval_real") + real.gap_top_k * stage_s("gap"))
        total += train + twin
    jobs = 2 if threads == {1} else 1  # one-thread runs go two at a time on 2 cores
    runs = 2 * len(ACTION_SPACE_NAMES) * seeds
    return {
        "sweep": "paper (estimated from bench/learning.py's runs at today's defaults, plus eval_real and gap)",
        "runs": runs,
        "wall_s": round(total / jobs),
        "per_run_s": None,
        "jobs": jobs,
        "train_s_median": medians,
        "unmeasured": unmeasured,
        "precision": precision or "any",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the smoke sweep only")
    parser.add_argument(
        "--root", default=None, help="keep the runs under this paths.root (default: a temporary folder)"
    )
    parser.add_argument("--jobs", type=int, default=1, help="parallel jobs (hydra.launcher.n_jobs)")
    parser.add_argument("--push-frames", type=int, default=200_000, help="training budget of the push sample run")
    parser.add_argument(
        "--estimate", action="store_true", help="size the paper's sweep from measured runs; run nothing"
    )
    parser.add_argument(
        "--precision",
        choices=[p for p in PRECISIONS if p != "auto"],  # what train.precision resolves to
        default=None,
        help="with --estimate: count only the runs trained at this precision (default: all)",
    )
    args = parser.parse_args()
    if args.precision and not args.estimate:
        parser.error(f"--precision {args.precision} sizes an estimate: add --estimate")
    if args.estimate:
        import pandas as pd

        bench = Path(__file__).resolve().parents[1] / "docs" / "bench"
        rows = pd.DataFrame([json.loads(line) for line in (bench / "learning.jsonl").read_text().splitlines() if line])
        stages = [json.loads(line) for line in (bench / "eval_stages.jsonl").read_text().splitlines() if line]
        print(json.dumps(estimate(rows, stages, precision=args.precision)), flush=True)
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.root or tmp)
        tracking = f"tracking.uri=sqlite:///{root.resolve()}/mlflow.db"
        smoke = timed_multirun(["+sweep=smoke", f"paths.root={root}/smoke", tracking], 26, "smoke", args.jobs)
        print(json.dumps(smoke), flush=True)
        if args.quick:
            return
        reach = timed_multirun(
            [f"action_space={SPACES}", "task=reach", "seed=0", f"paths.root={root}", tracking],
            13,
            "reach_13x1",
            args.jobs,
        )
        print(json.dumps(reach), flush=True)
        from pipeline.compose import load_config

        default_frames = load_config(["task=push"]).train.frames  # budgets are per task (conf/task/*.yaml)
        push = timed_multirun(
            [
                "action_space=jv",
                "task=push",
                "seed=0",
                f"paths.root={root}",
                tracking,
                f"train.frames={args.push_frames}",
            ],
            1,
            f"push_jv_1 at {args.push_frames} frames",
            args.jobs,
        )
        print(json.dumps(push), flush=True)
        push_per_run = push["per_run_s"] * default_frames / args.push_frames
        print(
            json.dumps(
                {
                    "sweep": f"push run at the default {default_frames} frames (scaled per frame)",
                    "runs": 1,
                    "wall_s": round(push_per_run),
                    "per_run_s": round(push_per_run),
                    "jobs": args.jobs,
                }
            ),
            flush=True,
        )
        total = 65 * reach["per_run_s"] + 65 * push_per_run
        print(
            json.dumps(
                {
                    "sweep": "paper (extrapolated: 65 reach runs x reach per-run time + 65 push runs x push per-run time, one job at a time)",
                    "runs": 130,
                    "wall_s": round(total),
                    "per_run_s": None,
                    "jobs": args.jobs,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
