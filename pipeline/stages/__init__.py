"""The stages of one run, in order. Each reads its inputs from the run folder and writes its outputs
there, so DVC can chain them and a crashed stage can be rerun alone (`python -m pipeline.stages.X`)."""

from __future__ import annotations

import importlib

ORDER = ("train", "eval_sim", "eval_real", "replay", "gap", "metrics")
#: The files each stage writes into the run folder.
OUTPUTS = {
    "train": ("checkpoint.pt", "train.csv"),
    "eval_sim": ("eval_sim.parquet",),
    "eval_real": ("eval_real.parquet", "selection.json"),
    "replay": ("replay.parquet",),
    "gap": ("gap.csv", "gap.json"),
    "metrics": ("metrics.json",),
}
#: The files each stage reads from the run folder (an earlier stage's outputs). metrics reads
#: whichever of its inputs exist (a metric without them is null), so it needs only one of them.
INPUTS = {
    "train": (),
    "eval_sim": ("checkpoint.pt",),
    "eval_real": ("checkpoint.pt",),  # on the twin; real.backend=log reads real.log_path instead
    "replay": ("eval_real.parquet",),
    "gap": ("checkpoint.pt",),  # the twin only: its factors are what it varies
    "metrics": (),
}
METRICS_SOURCES = ("train.csv", "eval_sim.parquet", "eval_real.parquet")


def get(name: str):
    """The stage's `run(cfg, run_dir, tracker)` function."""
    if name not in ORDER:
        raise ValueError(f"unknown stage {name!r}; valid: {', '.join(ORDER)}")
    return importlib.import_module(f"pipeline.stages.{name}").run


def inputs(name: str, backend: str = "twin") -> tuple[str, ...]:
    """The run-folder files stage `name` needs (eval_real on real.backend=log needs none)."""
    return () if (name, backend) == ("eval_real", "log") else INPUTS[name]


def maker(filename: str) -> str:
    """The stage that writes `filename`."""
    return next(name for name in ORDER if filename in OUTPUTS[name])
