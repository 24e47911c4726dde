"""Helpers of the end-to-end integration tests (not a test module): tiny budgets and the command line
in a subprocess, the way a user runs it."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import traceback
from pathlib import Path

#: A few seconds per run (the budgets are overridden, never edited).
TINY = [
    "train.frames=2048",
    "task.ppo.n_envs=16",
    "task.ppo.steps_per_env=16",
    "task.ppo.minibatches=2",
    "task.ppo.epochs=1",
    "eval.episodes=4",
    "eval.n_envs=4",
    "task.episode_steps=20",
    "train.eval_every=1",
    "train.checkpoint_every=1",
    "train.progress=none",
    "train.torch_threads=1",
]
RUN_FILES = (
    "config.yaml",
    "checkpoint.pt",
    "train.csv",
    "eval_sim.parquet",
    "eval_real.parquet",
    "replay.parquet",
    "metrics.json",
)
TRAIN_FILES = ("config.yaml", "checkpoint.pt", "train.csv")


def cli(
    args: list[str],
    cwd: Path,
    module: str = "pipeline",
    timeout: float = 300,
    env: dict | None = None,
) -> subprocess.CompletedProcess:
    """`python -m <module> <args>` in cwd; stdout and stderr captured as text."""
    environment = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=environment
    )


def cli_in_process(args: list[str], stage: str | None = None) -> subprocess.CompletedProcess:
    """The same entry point (`python -m pipeline` or, with `stage`, `python -m pipeline.stages.<stage>`)
    called in this process, without an interpreter's start-up: for input refused before any work.
    An exception that escapes shows as a traceback in stderr, as on the command line."""
    from pipeline import cli as entry
    from pipeline.stages import report

    out, err, argv = io.StringIO(), io.StringIO(), sys.argv
    sys.argv, code = [f"python -m pipeline{'.stages.' + stage if stage else ''}", *args], 0
    main = report.main if stage == "report" else (lambda: entry.stage_main(stage)) if stage else entry.main
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    except Exception:
        err.write(traceback.format_exc())
        code = 1
    finally:
        sys.argv = argv
    return subprocess.CompletedProcess(sys.argv, code, out.getvalue(), err.getvalue())


def popen(args: list[str], cwd: Path, log: Path, module: str = "pipeline") -> subprocess.Popen:
    """The same, started in the background; output to a log file."""
    handle = open(log, "w")
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        stdout=handle,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )


def output(result: subprocess.CompletedProcess) -> str:
    return f"rc={result.returncode}\n--- stdout\n{result.stdout[-6000:]}\n--- stderr\n{result.stderr[-6000:]}"


def present(run_dir: Path, names=RUN_FILES) -> set[str]:
    return {name for name in names if (Path(run_dir) / name).is_file()}
