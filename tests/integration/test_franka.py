"""real=franka against franky-sim, a MuJoCo FR3 that serves libfranka's network protocol.

franky-sim binds its UDP socket to 0.0.0.0 whatever its --hostname, so it runs, with the
pipeline that drives it, inside a network namespace this test creates (`unshare --net`, loopback
only): nothing of it reaches the machine's network. tests/integration/franka_driver.py runs the
scenarios there: a tiny policy's episodes through eval_real -> replay -> metrics, a dry run, Ctrl-C
midway, a workspace check that fails midway, and a lost connection (the simulator killed).

What franky-sim does not model, so nothing here asserts it: reflexes and libfranka's control errors
(it enforces no joint, velocity or torque limit), the robot's internal joint impedance and rate
limiter for position motions (its q_d/dq_d echo the command's finite differences), friction,
sensor noise and the real-time timing (it steps as fast as its Python loop does).
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pipeline_runs import TINY

from pipeline.cli import run_stages
from pipeline.compose import compose_config
from pipeline.robot.limits import N_JOINTS

pytestmark = pytest.mark.integration

DRIVER = Path(__file__).with_name("franka_driver.py")
Q = [f"q_{j}" for j in range(N_JOINTS)]


def _why_not() -> str | None:
    """Why these tests cannot run here, or None."""
    for module, package in (("franky", "franky-control"), ("franky_sim", "franky-sim")):
        try:
            if importlib.util.find_spec(module) is None:
                return f"{package} is not installed"
            __import__(module)
        except Exception as error:  # e.g. franky's libfranka needs a newer glibc than this machine's
            return f"{package} does not load here: {error}"
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "no `unshare`/`ip` to make a network namespace for franky-sim"
    probe = subprocess.run(["unshare", "--net", "--", "ip", "link", "set", "lo", "up"], capture_output=True, text=True)
    if probe.returncode != 0:
        return (
            f"cannot create a network namespace for franky-sim (needs root or user namespaces): {probe.stderr.strip()}"
        )
    return None


REASON = _why_not()
if REASON:
    pytestmark = [pytestmark, pytest.mark.skip(reason=REASON)]


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    """A tiny jv reach policy, then every scenario of franka_driver.py in one namespace."""
    root = tmp_path_factory.mktemp("franka")
    trained = run_stages(compose_config([f"paths.root={root / 'train'}", "tracking=none", *TINY]), ["train"])
    out = root / "scenarios.json"
    command = f"ip link set lo up && exec {sys.executable} {DRIVER} {root} {trained} {out}"
    result = subprocess.run(
        ["unshare", "--net", "--", "sh", "-c", command], capture_output=True, text=True, timeout=900, cwd=root
    )
    assert out.exists(), f"the driver wrote nothing:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    found = json.loads(out.read_text())
    assert "crash" not in found, found.get("crash")
    return found


def _run(entry) -> Path:
    return Path(entry["run_dir"])


def test_an_evaluation_drives_the_robot_into_the_same_table(scenarios):
    entry = scenarios["full"]
    assert entry["error"] is None
    run_dir = _run(entry)
    real = pd.read_parquet(run_dir / "eval_real.parquet")
    assert sorted(real["episode"].unique()) == [0, 1]
    assert len(real) == 2 * 20 and not real["aborted"].any()
    assert json.loads((run_dir / "franka.json").read_text())["status"] == "completed"
    for episode, rows in real.groupby("episode"):
        rows = rows.sort_values("step")
        start = rows[[f"start_q_{j}" for j in range(N_JOINTS)]].iloc[0].to_numpy()
        # The slow joint motion brought the arm to the episode's start (franky-sim's joint position
        # control sags a few mrad under gravity), and the policy moved it from there.
        assert np.abs(rows[Q].iloc[0].to_numpy() - start).max() < 0.05
        assert np.abs(np.diff(rows[Q].to_numpy(), axis=0)).max() > 1e-5
    assert np.abs(np.subtract(entry["after"], entry["before"])).max() > 1e-2  # the arm is elsewhere
    # replay and metrics work unchanged on it.
    replay = pd.read_parquet(run_dir / "replay.parquet")
    assert len(replay) == len(real)
    result = json.loads((run_dir / "metrics.json").read_text())
    for key in ("sr_real", "ecv_real", "nte_real", "ote_rad"):
        assert result[key] is not None and np.isfinite(result[key]), key


def test_a_dry_run_reads_the_state_and_moves_nothing(scenarios):
    entry = scenarios["dry_run"]
    assert entry["error"] is None
    report = json.loads((_run(entry) / "franka.json").read_text())
    assert report["dry_run"] and report["status"].startswith("dry run")
    np.testing.assert_allclose(report["state"]["q"], entry["before"], atol=1e-3)
    assert report["state"]["check"] == "ok"
    np.testing.assert_allclose(entry["after"], entry["before"], atol=1e-3)
    assert len(pd.read_parquet(_run(entry) / "eval_real.parquet")) == 0


def test_ctrl_c_stops_and_saves_what_was_recorded(scenarios):
    entry = scenarios["ctrl_c"]
    assert "interrupted by the operator (Ctrl-C)" in entry["error"]
    run_dir = _run(entry)
    real = pd.read_parquet(run_dir / "eval_real.parquet")
    first, second = (real[real["episode"] == e] for e in (0, 1))
    assert len(first) == 20 and not first["aborted"].any()  # the episode before is whole
    assert 0 < len(second) < 20 and second["aborted"].all()  # Ctrl-C in the 6th step of the second
    assert json.loads((run_dir / "franka.json").read_text())["status"] == "aborted"
    # Nothing is lost: replay and metrics run on the aborted table.
    assert len(pd.read_parquet(run_dir / "replay.parquet")) == len(real)
    assert json.loads((run_dir / "metrics.json").read_text())["sr_real"] is not None


def test_a_failed_workspace_check_aborts_before_sending(scenarios):
    entry = scenarios["workspace"]
    assert "outside the workspace box" in entry["error"]
    real = pd.read_parquet(_run(entry) / "eval_real.parquet")
    assert set(real["episode"]) == {0} and real["aborted"].all()
    assert 1 <= len(real) < 20
    box_y = entry["y0"] + 0.03
    assert real["ee_y"].max() <= box_y  # no target beyond the box was sent, and the arm stayed inside
    assert real["ee_y"].max() > entry["y0"] + 0.01  # it did move toward the face


def test_a_lost_connection_ends_the_episode_in_plain_words(scenarios):
    entry = scenarios["lost_connection"]
    assert "lost the connection" in entry["error"]
    real = pd.read_parquet(_run(entry) / "eval_real.parquet")
    assert real["aborted"].all() and 1 <= len(real) < 20
