"""The study as a DVC pipeline at smoke scale: `dvc repro` runs every stage, reruns nothing when
nothing changed and only the affected stages when a parameter changes; metrics and plots show."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pipeline_runs import TINY

pytestmark = pytest.mark.integration
REPO = Path(__file__).resolve().parents[2]
DVC = str(Path(sys.executable).parent / "dvc")


def dvc(args, cwd, timeout=900):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    result = subprocess.run([DVC, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert result.returncode == 0, f"dvc {' '.join(args)}\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
    return result.stdout + result.stderr


def test_dvc_yaml_seed_dependencies_match_params():
    """eval_real lists every seed's train.csv by hand (DVC cannot loop inside deps): they must be the
    seeds params.yaml trains and the seeds eval_real selects from."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((REPO / "params.yaml").read_text())["study"]
    listed = [d for d in stages["eval_real"]["deps"] if d.endswith("train.csv")]
    assert [int(d.split("/seed")[1].split("/")[0]) for d in listed] == params["seeds"]
    assert "real.select_seeds=[" + ",".join(map(str, params["seeds"])) + "]" in stages["eval_real"]["cmd"]


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A copy of the DVC project with smoke-scale params: reach x jv x 5 seeds."""
    root = tmp_path_factory.mktemp("dvc")
    shutil.copy(REPO / "dvc.yaml", root / "dvc.yaml")
    shutil.copytree(REPO / "pipeline", root / "pipeline", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "conf", root / "conf")
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    frames = next(o for o in TINY if o.startswith("train.frames=")).split("=")[1]
    params["study"] |= {"tasks": ["reach"], "action_spaces": ["jv"], "frames": int(frames), "eval_episodes": 2,
                        "tracking": False, "overrides": " ".join(o for o in TINY if not o.startswith(("train.frames=", "eval.episodes=")))}
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    dvc(["init", "--no-scm", "-q"], root)
    first = dvc(["repro"], root)
    return root, first


def test_repro_runs_every_stage(project):
    root, log = project
    for seed in range(5):
        run = root / "outputs" / "runs" / "reach" / "jv" / f"seed{seed}"
        for name in ("checkpoint.pt", "train.csv", "eval_sim.parquet", "eval_real.parquet", "replay.parquet", "metrics.json"):
            assert (run / name).is_file(), (run / name, log[-3000:])
    assert (root / "outputs" / "report" / "table.md").is_file()
    # The best 3 of 5 went to the real robot: exactly 3 seeds have real metrics.
    import json

    real = [json.loads((root / "outputs" / "runs" / "reach" / "jv" / f"seed{s}" / "metrics.json").read_text())["sr_real"] for s in range(5)]
    assert sum(v is not None for v in real) == 3, real


def test_repro_reruns_only_what_changed(project):
    root, _ = project
    unchanged = dvc(["repro"], root)
    assert "Running stage" not in unchanged, unchanged[-3000:]
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["study"]["select_top_k"] = 2
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    changed = dvc(["repro"], root)
    ran = {line.split("'")[1].split("@")[0] for line in changed.splitlines() if line.startswith("Running stage")}
    assert ran == {"eval_real", "replay", "metrics", "report"}, changed[-3000:]


def test_metrics_and_plots_show(project):
    root, _ = project
    shown = dvc(["metrics", "show"], root)
    assert "sr_sim" in shown and "seed0" in shown
    plots = dvc(["plots", "show", "--json"], root)
    assert "er_mean" in plots
