"""Does every action space learn? Train (task, space, seed) at the config's budget, evaluate in
simulation by the paper's protocol, and append one JSON line per run to docs/bench/learning.jsonl:

    {"task", "action_space", "seed", "sr_sim", "final_distance_cm", "eval_episodes", "frames_to_80", "seconds_to_80",
     "frames_to_95", "seconds_to_95", "curve", "curve_points", "frames", "seconds", "frames_per_s", "precision",
     "threads", "bf16_units", "load_mean", "cpus", "overrides", "setup", "commit"}
    push rows also: {"sr_first", "sr_start_inside", "sr_start_outside", "starts_outside", "train_success_last"}

sr_sim is the eval_sim stage's success rate over eval_episodes episodes (reach: the 27-goal grid; push:
chained episodes with the paper's reset rule, 4 in each of 27 worlds; rows before eval_episodes was
recorded judged push on 27 episodes, one a world, none chained), final_distance_cm the median over those episodes of the distance to the goal at
their end (the hand's for reach, the box's for push). The frames/seconds to 80% and 95% are read
from train.csv: for reach the periodic grid evaluation (`curve: sr_grid`), for push the training episodes' success with the
stochastic policy (`curve: success`, no periodic push evaluation exists) averaged per 0.25M frames, as in curve_points
(an iteration ends about 14 push episodes, so one iteration's rate crosses 80% by chance; rows of commits up to ea6f3e4 read
single iterations, and the renderer reads theirs from curve_points: frames_to). null: never reached.
Push's chained episodes break down (push_breakdown) into each world's first episode (unchained, as
training starts them: sr_first), and the episodes whose box started inside or outside the area training
starts boxes in (task.object_low/high; starts_outside of them); train_success_last is the training
episodes' success over the last 0.5M frames, with the stochastic policy.
`curve_points` is that curve, [[frames, value], ...]: reach's every evaluation, push's mean per 0.25M frames.
load_mean is the machine's 1-minute load average (os.getloadavg) sampled every 30 s while the run trains and
evaluates, averaged, and cpus its CPU count: seconds are comparable only at a like load (on 2 CPUs, threads 1
and load_mean about 2 is two runs at a time; rows before load_mean was recorded say it in the docs only).
`setup` hashes the composed config the learning depends on (not the seed, threads or paths), so
seeds measured at different commits of the same setup are rendered together.
A long measurement is made in parts: each run appends its line as soon as it is done.

    python bench/learning.py --task reach --spaces jv cp --seeds 0 1 2
    python bench/learning.py --task push --spaces jv --seeds 0 -- train.precision=fp32
    python bench/learning.py --task reach --spaces all --seeds 0 --root outputs/learning   # keep the runs
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import tempfile
import threading
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

from pipeline import metrics
from pipeline.cli import run_stages
from pipeline.compose import compose_checked, compose_config
from pipeline.config import PRECISIONS, drop_added_later, drop_speed_only, validate
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.errors import UserError, exit_with
from pipeline.rl.ppo import (
    cpu_bf16_units,
    legacy_action_space,
    resolve_precision,
)

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "bench" / "learning.jsonl"


def commit() -> str:
    """HEAD's short hash, with '+' when the tree has uncommitted changes to tracked code or config."""
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "pipeline", "conf"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return head + ("+" if dirty else "")


def setup_id(cfg, precision: str | None = None) -> str:
    """What the learning depends on, seed and speed settings aside: rows with the same id are seeds of
    one setup, whichever commit made them (the renderer groups the seeds of a pair by it). precision:
    the one train.precision resolves to (default: on this machine)."""
    setup = OmegaConf.to_container(cfg, resolve=True)
    kept = {key: setup[key] for key in ("task", "action_space", "controller", "sim", "dr", "train")}
    kept["action_space"] = legacy_action_space(kept["action_space"])  # the form rows were hashed in before the registry
    drop_added_later(kept)  # keys added since, at the value that reproduces the time before them
    drop_speed_only(kept)
    kept["train"]["precision"] = precision or resolve_precision(str(cfg.train.precision))
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:12]


def setup_ids(cfg) -> frozenset[str]:
    """The setup ids of a config on any machine: train.precision=auto is bf16 where the CPU has it and
    fp32 elsewhere, so rows of the config count as its runs whichever machine made them."""
    if str(cfg.train.precision) != "auto":
        return frozenset({setup_id(cfg)})
    return frozenset(setup_id(cfg, precision) for precision in PRECISIONS if precision != "auto")


def first_reaching(log: pd.DataFrame, column: str, level: float) -> tuple[int | None, float | None]:
    """Frames and seconds at the first row (an iteration, or a bin of binned()) whose `column` is >= level."""
    reached = log[log[column] >= level]
    if reached.empty:
        return None, None
    row = reached.iloc[0]
    return int(row["frames"]), round(float(row["seconds"]), 1)


#: Push's training success is binned over this many frames for the row's curve (reach: every grid evaluation).
CURVE_BIN = 250_000
#: A last bin spanning fewer frames than this is too short to stand as a point of its own.
SHORT_BIN = CURVE_BIN // 2


def binned(log: pd.DataFrame, column: str) -> pd.DataFrame:
    """train.csv's graded `column` as its mean over each CURVE_BIN frames, with the frames and seconds at
    the bin's end."""
    graded = log.dropna(subset=[column])
    bins = (graded["frames"] - 1) // CURVE_BIN
    # A last bin that spans under SHORT_BIN (a run's final iteration or few) joins the one before, so no
    # curve ends on a mean of a handful of episodes.
    last = bins.max()
    if last > 0 and graded["frames"].max() - last * CURVE_BIN < SHORT_BIN:
        bins = bins.where(bins < last, last - 1)
    return graded.groupby(bins).agg(frames=("frames", "max"), seconds=("seconds", "max"), **{column: (column, "mean")})


def curve_points(log: pd.DataFrame, column: str, per_bin: bool) -> list[list]:
    """[[frames, value], ...] of train.csv's `column`: each graded iteration, or the mean over each
    CURVE_BIN frames (at the bin's end), so a row carries its learning curve in a few dozen points."""
    graded = binned(log, column) if per_bin else log.dropna(subset=[column])
    return [[int(f), round(float(v), 4)] for f, v in zip(graded["frames"], graded[column])]


def frames_to(row: dict, level: float) -> int | None:
    """A row's frames to `level` on its learning curve: reach's stored frames_to_80/95 (grid evaluations);
    push's first curve_points bin at or above it (new rows store the same; older ones read single iterations)."""
    if row["task"] == "reach":
        value = row.get(f"frames_to_{round(100 * level)}")
        return None if value is None or pd.isna(value) else int(value)
    points = curve_of(row)
    return None if points is None else next((int(frames) for frames, value in points if value >= level), None)


def curve_of(row) -> list[list] | None:
    """A row's curve_points (None if it has none); for push without a last point under SHORT_BIN after the
    one before, as rows written before binned() merged a short last bin end on one iteration."""
    points = row.get("curve_points")
    if not isinstance(points, list):
        return None
    if row["task"] == "push" and len(points) > 1 and points[-1][0] - points[-2][0] < SHORT_BIN:
        return points[:-1]
    return points


def with_frames_to(rows: pd.DataFrame) -> pd.DataFrame:
    """learning.jsonl's rows with frames_to_80 and frames_to_95 read by frames_to, one rule for old and new rows."""
    records = rows.to_dict("records")
    return rows.assign(**{f"frames_to_{p}": [frames_to(r, p / 100) for r in records] for p in (80, 95)})


class LoadSampler:
    """The machine's 1-minute load average, sampled every `interval` seconds in a background thread while
    the `with` block runs (and once at its end): `mean` says how busy the CPUs were beside the run."""

    def __init__(self, interval: float = 30.0):
        self.interval, self.samples = interval, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.wait(self.interval):
            self.samples.append(os.getloadavg()[0])

    def __enter__(self) -> LoadSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append(os.getloadavg()[0])

    @property
    def mean(self) -> float:
        return round(sum(self.samples) / len(self.samples), 2)


def measure(
    task: str,
    space: str,
    seed: int,
    root: Path,
    overrides: list[str],
    threads: int | None = None,
    code: str | None = None,
) -> dict:
    """One run's JSON line; `code` is the commit whose modules this process imported (default: HEAD now)."""
    # The thread counts change the speed, not what is learned: they are a field of their own, not an override.
    thread_overrides = [f"sim.n_threads={threads}", f"train.torch_threads={threads}"] if threads else []
    cfg = compose_config(
        [
            f"task={task}",
            f"action_space={space}",
            f"seed={seed}",
            "stages=[train,eval_sim]",
            "tracking=none",
            "train.progress=none",
            f"paths.root={root}",
        ]
        + thread_overrides
        + overrides
    )
    with LoadSampler() as load:
        run_dir = run_stages(cfg)  # a finished run in `root` is reused (train resumes at its end)
    evaluation = pd.read_parquet(run_dir / "eval_sim.parquet")
    log = pd.read_csv(run_dir / "train.csv")
    curve = "sr_grid" if task == "reach" else "success"
    graded = log.dropna(subset=[curve]) if task == "reach" else binned(log, curve)
    to_80, to_95 = first_reaching(graded, curve, 0.8), first_reaching(graded, curve, 0.95)
    row = {
        "task": task,
        "action_space": space,
        "seed": seed,
        "sr_sim": round(metrics.success_rate(evaluation), 4),
        "final_distance_cm": round(float(metrics.final_distances(evaluation).median() * 100), 1),
        "eval_episodes": int(evaluation["episode"].nunique()),
        "frames_to_80": to_80[0],
        "seconds_to_80": to_80[1],
        "frames_to_95": to_95[0],
        "seconds_to_95": to_95[1],
        "curve": curve,
        "curve_points": curve_points(log, curve, per_bin=task != "reach"),
        "frames": int(log["frames"].iloc[-1]),
        "seconds": round(float(log["seconds"].iloc[-1]), 1),
        "frames_per_s": round(float(log["frames"].iloc[-1] / log["seconds"].iloc[-1])),
        "precision": resolve_precision(str(cfg.train.precision)),
        "threads": int(cfg.train.torch_threads),
        "bf16_units": cpu_bf16_units(),  # the machine's native bf16 (amx_bf16, avx512_bf16): seconds differ by it
        "load_mean": load.mean,  # what ran beside it: seconds differ by it too
        "cpus": os.cpu_count(),
        "overrides": overrides,
        "setup": setup_id(cfg),
        "commit": code or commit(),
    }
    if cfg.task.name == "push":
        n_worlds = min(int(cfg.eval.n_envs), int(cfg.eval.episodes))  # as eval_sim builds its env
        row |= push_breakdown(evaluation, log, n_worlds, cfg.task.object_low, cfg.task.object_high)
    return row


#: train_success_last averages the training episodes' success over this many final frames.
LAST_FRAMES = 500_000


def push_breakdown(
    evaluation: pd.DataFrame, log: pd.DataFrame, n_worlds: int, object_low, object_high
) -> dict[str, float | int | None]:
    """Where push's chained evaluation succeeds: the first episode of each of the n_worlds worlds
    (episodes 0 .. n_worlds - 1, none chained), the episodes whose box started inside / outside the
    training start area [object_low, object_high] (x, y), and training's own success at its end."""
    x, y = evaluation["start_obj_x"], evaluation["start_obj_y"]  # constant over an episode's rows
    inside = x.between(object_low[0], object_high[0]) & y.between(object_low[1], object_high[1])
    end = log["frames"].iloc[-1]

    def rate(rows) -> float | None:  # metrics.success_rate of the episodes these rows belong to
        return round(metrics.success_rate(evaluation[rows]), 4) if rows.any() else None

    return {
        "sr_first": rate(evaluation["episode"] < n_worlds),
        "sr_start_inside": rate(inside),
        "sr_start_outside": rate(~inside),
        "starts_outside": int(evaluation.loc[~inside, "episode"].nunique()),
        "train_success_last": round(float(log.loc[log["frames"] > end - LAST_FRAMES, "success"].mean()), 4),
    }


def append_row(row: dict, out: str) -> None:
    """Print a run's JSON line and append it to `out` at once ('-': print only), so a long measurement
    keeps every part that finished."""
    print(json.dumps(row), flush=True)
    if out != "-":
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=["reach", "push"], default="reach")
    parser.add_argument("--spaces", nargs="+", default=["jv"], help=f"'all' or any of {', '.join(ACTION_SPACE_NAMES)}")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--root", default=None, help="paths.root of the runs, kept (default: a temporary folder)")
    parser.add_argument("--out", default=str(OUT), help="the JSON lines file to append to ('-': print only)")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="sim.n_threads and train.torch_threads (default: the config's 2); 1 degrades gracefully on a busy machine",
    )
    parser.add_argument("overrides", nargs="*", help="config overrides after '--', e.g. train.frames=500000")
    args = parser.parse_args()
    spaces = list(ACTION_SPACE_NAMES) if args.spaces == ["all"] else args.spaces
    bad = [s for s in spaces if s not in ACTION_SPACE_NAMES]
    if bad:
        parser.error(f"unknown action spaces {bad}; valid: all, {', '.join(ACTION_SPACE_NAMES)}")
    for space in spaces:  # bad overrides fail in one line before any training, checked against each space
        try:
            validate(compose_checked([f"task={args.task}", f"action_space={space}"] + args.overrides))
        except UserError as error:
            exit_with(type(error)(f"with action_space={space}: {error}"))
    code = commit()  # the pipeline was imported now: a commit made while the runs go on is not theirs
    with tempfile.TemporaryDirectory() as tmp:
        for space in spaces:
            for seed in args.seeds:
                append_row(
                    measure(args.task, space, seed, Path(args.root or tmp), args.overrides, args.threads, code),
                    args.out,
                )


if __name__ == "__main__":
    main()
