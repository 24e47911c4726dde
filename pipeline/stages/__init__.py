"""The stages of one run, in order. Each reads its inputs from the run folder and writes its outputs
there, so DVC can chain them and a crashed stage can be rerun alone (`python -m pipeline.stages.X`)."""
from __future__ import annotations

import importlib

ORDER = ("train", "eval_sim", "eval_real", "replay", "metrics")


def get(name: str):
    """The stage's `run(cfg, run_dir, tracker)` function."""
    if name not in ORDER:
        raise ValueError(f"unknown stage {name!r}; valid: {', '.join(ORDER)}")
    return importlib.import_module(f"pipeline.stages.{name}").run
