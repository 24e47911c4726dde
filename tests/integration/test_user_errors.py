"""Every failure a user can cause ends in one line on stderr naming the bad value or file, exit
status 2, no traceback, and nothing written: config values of every group, tracking stores, output
folders, checkpoints, run folders of another setup, `real=log` files, stages run before the stages
they need, multiruns. The entry point runs in this process (pipeline_runs.cli_in_process); a few
cases also run as real commands, and HYDRA_FULL_ERROR=1 brings the traceback back."""

from __future__ import annotations

import os
import shutil
import socket
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from pipeline_runs import TINY, cli, cli_in_process, output

pytestmark = pytest.mark.integration
RUN = Path("runs", "reach", "jv", "seed0")


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A tiny run folder with a checkpoint and both evaluations (a few seconds)."""
    root = tmp_path_factory.mktemp("trained")
    result = cli(["stages=[train,eval_sim,eval_real]", f"paths.root={root}", "tracking=none", *TINY], cwd=root)
    assert result.returncode == 0, output(result)
    return root / RUN


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# Preparations: each makes what its cases need under tmp (from the trained run) and returns names
# for the cases' overrides and words.
def _fresh(tmp, trained):
    (tmp / "afile").write_text("not a folder\n")
    (tmp / "afolder").mkdir()
    return {"file": tmp / "afile", "folder": tmp / "afolder", "port": closed_port()}


def _copy(tmp, trained):
    run = tmp / "out" / RUN
    shutil.copytree(trained, run)
    return {"run": run, "ckpt": run / "checkpoint.pt"}


def _truncated(tmp, trained):
    names = _copy(tmp, trained)
    data = names["ckpt"].read_bytes()
    names["ckpt"].write_bytes(data[: len(data) // 2])
    return names


def _text_checkpoint(tmp, trained):
    names = _copy(tmp, trained)
    names["ckpt"].write_text("weights: none\n")
    return names


def _empty_checkpoint(tmp, trained):
    names = _copy(tmp, trained)
    names["ckpt"].write_bytes(b"")
    return names


def _foreign_checkpoint(tmp, trained):
    names = _copy(tmp, trained)
    torch.save({"state_dict": {"weight": torch.zeros(3)}}, names["ckpt"])
    return names


def _bad_config_yaml(tmp, trained):
    names = _copy(tmp, trained)
    (names["run"] / "config.yaml").write_text("task: [unclosed\n")
    return names


def _log(tmp, trained, change=None):
    table = pd.read_parquet(trained / "eval_real.parquet")
    path = tmp / "robot.parquet"
    (change(table) if change else table).to_parquet(path)
    return {"log": path}


def _log_not_parquet(tmp, trained):
    (tmp / "robot.parquet").write_text("episode,step\n0,0\n")
    return {"log": tmp / "robot.parquet"}


def _log_lacking(tmp, trained):
    return _log(tmp, trained, lambda t: t.drop(columns=["q_3", "success"]))


def _log_nan(tmp, trained):
    def spoil(table):
        table.loc[5, "q_2"] = np.nan
        return table

    return _log(tmp, trained, spoil)


LOG = ["real=log", "real.log_path={log}", "stages=[eval_real,replay,metrics]"]
TRACKING = "mlflow"  # marks the cases that keep tracking on (the others run with tracking=none)

# id: (preparation, overrides, words the message must hold)
CASES = {
    # Config values of every group: unknown names, types, ranges, list lengths, low above high.
    "task-unknown": (None, ["task=stack"], ["task=stack", "reach", "push"]),
    "action-space-unknown": (None, ["action_space=warp"], ["action_space=warp", "mi_delta_cp", "oi_delta_jv"]),
    "action-space-plus-unknown": (None, ["+action_space=warp"], ["action_space=warp", "jv"]),
    "controller-unknown": (None, ["controller=pd"], ["controller=pd", "jic"]),
    "sim-unknown": (None, ["sim=fast"], ["sim=fast", "train"]),
    "dr-unknown": (None, ["dr=wild"], ["dr=wild", "box", "none"]),
    "real-unknown": (None, ["real=robot"], ["real=robot", "log", "twin"]),
    "tracking-unknown": (None, ["tracking=wandb"], ["tracking=wandb", "mlflow", "none"]),
    "sweep-unknown": (None, ["+sweep=huge"], ["sweep=huge", "paper", "smoke"]),
    "key-unknown": (None, ["train.frmes=1"], ["train.frmes", "frames", "checkpoint_every"]),
    "key-unknown-added": (None, ["+train.frmes=1"], ["train.frmes", "frames"]),
    "top-key-unknown": (None, ["actionspace=jv"], ["actionspace", "action_space"]),
    "name-inside-group": (None, ["action_space.integrator=rk4"], ["integrator='rk4'", "one_step", "multi_step"]),
    "type-int": (None, ["train.frames=many"], ["train.frames='many'", "int"]),
    "type-float": (None, ["action_space=oi_delta_jv", "action_space.c=fast"], ["action_space.c='fast'", "float"]),
    "key-of-another-space": (
        None,
        ["action_space.pose_gain=5"],
        ["action_space.pose_gain", "cp: velocity_fraction, position_min"],
    ),
    "type-bool": (None, ["tracking.enabled=maybe"], ["tracking.enabled='maybe'", "bool"]),
    "type-list": (None, ["stages=train"], ["stages='train'", "list[str]"]),
    "type-list-item": (None, ["task.goal_low=[a,0,0.3]"], ["task.goal_low[0]='a'", "list[float]"]),
    "type-null-or-int": (None, ["real.select_top_k=some"], ["real.select_top_k='some'", "int or null"]),
    "unparsable": (None, ["stages=[train"], ["stages=[train", "key=[a,b]"]),
    "sweep-without-multirun": (None, ["seed=0,1"], ["seed=0,1", "--multirun"]),
    "range-frames": (None, ["train.frames=0"], ["train.frames=0", ">= 1"]),
    "range-velocity-fraction": (None, ["action_space.velocity_fraction=1.5"], ["velocity_fraction=1.5", "(0, 1]"]),
    "range-gamma": (None, ["task.ppo.gamma=1.5"], ["gamma=1.5", "(0, 1]"]),
    "range-minibatches": (None, ["task.ppo.minibatches=3"], ["minibatches=3", "divide"]),
    "range-physics-rate": (None, ["sim.physics_hz=1000"], ["sim.physics_hz=1000.0", "multiple"]),
    "range-threads": (None, ["sim.n_threads=0"], ["sim.n_threads=0", ">= 1"]),
    "range-episodes": (None, ["eval.episodes=0"], ["eval.episodes=0", ">= 1"]),
    "range-top-k": (None, ["real.select_top_k=9"], ["real.select_top_k=9", "between 1 and"]),
    "choice-progress": (None, ["train.progress=fancy"], ["train.progress='fancy'", "bar"]),
    "list-length-stiffness": (None, ["controller.stiffness=[600,600]"], ["controller.stiffness", "7 values"]),
    "list-length-grid": (None, ["task.eval_grid=[3,3]"], ["task.eval_grid", "3 values"]),
    "low-above-high-goal": (None, ["task.goal_low=[0.9,0.9,0.9]"], ["task.goal_low=[0.9, 0.9, 0.9]", "low <= high"]),
    "low-above-high-friction": (None, ["dr.friction=[2.0,0.5]"], ["dr.friction=[2.0, 0.5]", "low <= high"]),
    "unknown-stage": (None, ["stages=[train,deploy]"], ["deploy", "eval_sim", "metrics"]),
    "log-without-path": (None, ["real=log"], ["real.log_path=None", "Parquet"]),
    # Tracking stores: unknown schemes, servers that do not answer, SQLite files that cannot be made.
    "tracking-scheme": (
        _fresh,
        [TRACKING, "tracking.uri=bogus://nowhere"],
        ["bogus://nowhere", "sqlite://", "tracking=none"],
    ),
    "tracking-server": (
        _fresh,
        [TRACKING, "tracking.uri=http://127.0.0.1:{port}"],
        ["http://127.0.0.1:{port}", "no MLflow server", "tracking=none"],
    ),
    "tracking-sqlite-folder-missing": (
        _fresh,
        [TRACKING, "tracking.uri=sqlite:///{folder}/missing/mlflow.db"],
        ["{folder}/missing", "does not exist"],
    ),
    "tracking-sqlite-is-folder": (_fresh, [TRACKING, "tracking.uri=sqlite:///{folder}"], ["{folder}", "is a folder"]),
    "tracking-file-store-is-file": (
        _fresh,
        [TRACKING, "tracking.uri={file}"],
        ["tracking.uri={file}", "is a file, not a folder"],
    ),
    # Output folders that cannot be made or written, files where folders should be.
    "root-forbidden": (None, ["paths.root=/proc/forbidden"], ["paths.root=/proc/forbidden", "cannot be created"]),
    "root-is-file": (_fresh, ["paths.root={file}"], ["paths.root={file}", "is a file, not a folder"]),
    "root-under-file": (_fresh, ["paths.root={file}/out"], ["paths.root={file}/out", "is a file, not a folder"]),
    "run-dir-is-file": (_fresh, ["paths.run_dir={file}"], ["paths.run_dir={file}", "is a file, not a folder"]),
    # Stages run before the stages they need.
    "eval-before-train": (None, ["stages=[eval_sim]"], ["stage eval_sim", "checkpoint.pt", "train first"]),
    "replay-before-eval-real": (None, ["stages=[replay]"], ["stage replay", "eval_real.parquet", "eval_real first"]),
    "metrics-alone": (None, ["stages=[metrics]"], ["stage metrics", "nothing to compute"]),
    "stages-out-of-order": (None, ["stages=[eval_sim,train]"], ["eval_sim", "train makes after it", "order"]),
    "top-k-without-siblings": (None, ["real.select_top_k=3"], ["real.select_top_k=3", "seed1/train.csv", "missing"]),
    # Checkpoints: cut short, not a checkpoint, another program's; run folders of another setup.
    "checkpoint-truncated": (_truncated, ["stages=[eval_sim]"], ["{ckpt}", "cut short"]),
    "checkpoint-truncated-resume": (_truncated, ["stages=[train,eval_sim]"], ["{ckpt}", "cut short"]),
    "checkpoint-text": (_text_checkpoint, ["stages=[eval_sim]"], ["{ckpt}", "cannot be read"]),
    "checkpoint-empty": (_empty_checkpoint, ["stages=[eval_real]"], ["{ckpt}", "cannot be read"]),
    "checkpoint-foreign": (
        _foreign_checkpoint,
        ["stages=[eval_sim]"],
        ["{ckpt}", "not one of this pipeline's", "actor"],
    ),
    "run-folder-other-space": (
        _copy,
        ["paths.run_dir={run}", "action_space=cv", "stages=[eval_sim]"],
        ["{run}", "action_space=jv", "action_space=cv"],
    ),
    "run-folder-other-controller": (
        _copy,
        ["controller.stiffness=[600,600,600,600,250,150,40]", "stages=[train]"],
        ["{run}", "another setup", "resume"],
    ),
    "run-folder-other-network": (
        _copy,
        ["task.network=[32,32]", "stages=[eval_sim]"],
        ["{ckpt}", "task.network=[32, 32]"],
    ),
    "run-folder-config-unreadable": (
        _bad_config_yaml,
        ["stages=[eval_sim]"],
        ["{run}/config.yaml", "not a run's config"],
    ),
    # real=log files that are not Parquet, lack columns, hold NaN, or are not there.
    "log-not-parquet": (_log_not_parquet, LOG, ["real.log_path={log}", "not a Parquet file"]),
    "log-lacks-columns": (_log_lacking, LOG, ["{log}", "lacks trajectory columns", "q_3", "success"]),
    "log-holds-nan": (_log_nan, LOG, ["{log}", "NaN", "q_2"]),
    "log-missing": (
        _fresh,
        [*LOG[:1], "real.log_path={folder}/robot.parquet", LOG[2]],
        ["{folder}/robot.parquet", "does not exist"],
    ),
    "log-is-folder": (_fresh, [*LOG[:1], "real.log_path={folder}", LOG[2]], ["{folder}", "is a folder"]),
    "log-other-space": (_log, [*LOG, "action_space=cv"], ["{log}", "7 action columns", "6"]),
    # Multiruns: refused before the first job when a swept value or a shared setting is bad.
    "multirun-unknown-value": (None, ["-m", "action_space=jv,warp"], ["action_space=warp", "jv"]),
    "multirun-bad-range": (None, ["-m", "seed=0,1", "train.frames=0"], ["train.frames=0", ">= 1"]),
    "multirun-bad-swept-range": (
        None,
        ["-m", "action_space.velocity_fraction=0.5,2"],
        ["velocity_fraction=2.0", "in the job"],
    ),
    "multirun-tracking": (None, ["-m", TRACKING, "seed=0,1", "tracking.uri=bogus://nowhere"], ["bogus://nowhere"]),
    "multirun-sweep-root": (
        None,
        ["-m", "+sweep=smoke", "paths.root=/proc/forbidden"],
        ["paths.root=/proc/forbidden", "in the job"],
    ),
    "multirun-other-sweeper": (None, ["-m", "+sweep=tune", "train.frames=0"], ["train.frames=0", ">= 1"]),
}


def _files(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


def _arguments(overrides: list[str], tmp: Path) -> list[str]:
    flags = [o for o in overrides if o.startswith("-")]
    tracking = [] if TRACKING in overrides else ["tracking=none"]
    rest = [o for o in overrides if not o.startswith("-") and o != TRACKING]
    return [*flags, f"paths.root={tmp / 'out'}", *tracking, *TINY, *rest]


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_ends_in_one_line(case, tmp_path, trained, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.chdir(tmp_path)
    prepare, overrides, words = CASES[case]
    names = prepare(tmp_path, trained) if prepare else {}
    before = _files(tmp_path)
    result = cli_in_process([o.format(**names) for o in _arguments(overrides, tmp_path)])
    assert result.returncode == 2, output(result)
    assert "Traceback" not in result.stdout + result.stderr, output(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, output(result)
    missing = [w.format(**names) for w in words if w.format(**names) not in lines[0]]
    assert not missing, f"the message lacks {missing}: {lines[0]}"
    assert _files(tmp_path) == before, "a refused run wrote or changed files"


@pytest.mark.parametrize(
    "stage,overrides,words",
    [
        ("replay", [], ["stage replay", "eval_real.parquet"]),
        ("eval_sim", ["action_space=warp"], ["action_space=warp", "oi_delta_jv"]),
        ("report", ["report.out_dir=/proc/forbidden"], ["report.out_dir=/proc/forbidden", "cannot be created"]),
        ("report", ["task=stack"], ["task=stack", "reach"]),
    ],
)
def test_a_stage_alone_is_refused_the_same_way(stage, overrides, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = cli_in_process(_arguments(overrides, tmp_path), stage=stage)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, output(result)
    assert all(w in result.stderr for w in words) and not (tmp_path / "out").exists(), output(result)


@pytest.mark.parametrize("case", ["action-space-unknown", "checkpoint-truncated", "log-not-parquet", "tracking-server"])
def test_the_command_prints_only_that_line(case, tmp_path, trained):
    """As a real command: stderr holds the one line and nothing else, stdout nothing."""
    prepare, overrides, words = CASES[case]
    names = prepare(tmp_path, trained) if prepare else {}
    result = cli([o.format(**names) for o in _arguments(overrides, tmp_path)], cwd=tmp_path, timeout=120)
    assert result.returncode == 2, output(result)
    assert result.stdout == "" and len(result.stderr.strip().splitlines()) == 1, output(result)
    assert all(w.format(**names) in result.stderr for w in words), output(result)


def test_hydra_full_error_shows_the_traceback(tmp_path, trained):
    names = _truncated(tmp_path, trained)
    result = cli(
        _arguments(["stages=[eval_sim]"], tmp_path),
        cwd=tmp_path,
        timeout=120,
        env={**os.environ, "HYDRA_FULL_ERROR": "1"},
    )
    assert result.returncode != 0 and "Traceback" in result.stderr and str(names["ckpt"]) in result.stderr, output(
        result
    )
