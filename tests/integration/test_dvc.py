"""The repository's own DVC pipeline, driven as a user drives it: a `git clone`, then `dvc dag`,
`dvc status` and `dvc repro --dry` on the full study, and `dvc repro` at smoke scale (reach x jv x 5
seeds, tiny budgets set in params.yaml), which runs every stage, reruns nothing when nothing changed
and only the affected stages when a parameter changes; metrics and plots show. No `dvc init` here:
the clone has the committed `.dvc/`."""

from __future__ import annotations

import json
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
BIN = Path(sys.executable).parent
#: The project's DVC files: committed, with nothing of DVC's cache or tmp in git.
DVC_FILES = [".dvc/.gitignore", ".dvc/config", ".dvcignore", "dvc.yaml", "params.yaml"]


def dvc(args, cwd, timeout=900):
    """`dvc <args>` as a user runs it from an activated .venv (the stages call `python`)."""
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}", DVC_NO_ANALYTICS="1")
    result = subprocess.run(
        [str(BIN / "dvc"), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )
    assert result.returncode == 0, f"dvc {' '.join(args)}\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
    return result.stdout + result.stderr


def git(args, cwd) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


def working_edits() -> list[str]:
    """Tracked files the working tree changed and files it added (not ignored)."""
    return (
        git(["diff", "--name-only", "HEAD"], REPO).split()
        + git(["ls-files", "--others", "--exclude-standard"], REPO).split()
    )


def clone(dest: Path) -> Path:
    """`git clone` of the repository, plus the working tree's uncommitted edits and new files (so the
    code under test is the code as it is; the DVC project files come from the commit)."""
    git(["clone", "-q", "--no-hardlinks", str(REPO), str(dest)], dest.parent)
    for name in working_edits():
        if name in DVC_FILES[:3]:
            continue
        source = REPO / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
        else:
            (dest / name).unlink(missing_ok=True)
    return dest


def test_dvc_files_are_committed_without_cache_or_tmp():
    tracked = git(["ls-files", "--", ".dvc", ".dvcignore", "dvc.yaml", "params.yaml"], REPO).split()
    assert sorted(tracked) == sorted(DVC_FILES), tracked


def test_dvc_yaml_seed_dependencies_match_params():
    """eval_real lists every seed's train.csv by hand (DVC cannot loop inside deps): they must be the
    seeds params.yaml trains and the seeds eval_real selects from."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((REPO / "params.yaml").read_text())["study"]
    listed = [d for d in stages["eval_real"]["deps"] if d.endswith("train.csv")]
    assert [int(d.split("/seed")[1].split("/")[0]) for d in listed] == params["seeds"]
    assert "real.select_seeds=[" + ",".join(map(str, params["seeds"])) + "]" in stages["eval_real"]["cmd"]


def test_fresh_clone_knows_the_whole_study(tmp_path):
    """Right after cloning: the DAG of the full study (params.yaml as committed) and what a repro would run."""
    root = clone(tmp_path / "clone")
    params = yaml.safe_load((root / "params.yaml").read_text())["study"]
    runs = len(params["tasks"]) * len(params["action_spaces"]) * len(params["seeds"])
    dag = dvc(["dag", "--md"], root)
    assert "train@reach-jv-0" in dag and "metrics@push-mi_delta_cv-4" in dag and "report" in dag, dag[:2000]
    status = dvc(["status"], root)
    assert "train@reach-jv-0" in status and "report" in status, status[-2000:]
    # DVC 3's `repro --dry` stops at the first stage whose dependency another stage has yet to make
    # (treeverse/dvc#9021); on a fresh clone every stage must run, which --force lists.
    dry = dvc(["repro", "--dry", "--force"], root)
    ran = [line for line in dry.splitlines() if line.startswith("Running stage")]
    assert len(ran) == 6 * runs + 1, dry[-2000:]  # train, eval_sim, eval_real, replay, gap, metrics per run; report
    assert not (root / "outputs").exists()  # a dry run writes nothing


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A clone with smoke-scale params: reach x jv x 5 seeds, then `dvc repro`."""
    root = clone(tmp_path_factory.mktemp("dvc") / "clone")
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["study"] |= {
        "tasks": ["reach"],
        "action_spaces": ["jv"],
        "tracking": False,
        "overrides": " ".join(TINY),
    }
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    first = dvc(["repro"], root)
    return root, first


def test_repro_runs_every_stage(project):
    root, log = project
    for seed in range(5):
        run = root / "outputs" / "runs" / "reach" / "jv" / f"seed{seed}"
        for name in (
            "checkpoint.pt",
            "train.csv",
            "eval_sim.parquet",
            "eval_real.parquet",
            "replay.parquet",
            "metrics.json",
            "gap.csv",
            "gap.json",
        ):
            assert (run / name).is_file(), (run / name, log[-3000:])
    assert (root / "outputs" / "report" / "table.md").is_file()
    # The best 3 of 5 went to the real robot: exactly 3 seeds have real metrics.
    real = [
        json.loads((root / "outputs" / "runs" / "reach" / "jv" / f"seed{s}" / "metrics.json").read_text())["sr_real"]
        for s in range(5)
    ]
    assert sum(v is not None for v in real) == 3, real
    # The gap budget for the best of them (study.gap_top_k = 1).
    gaps = [
        json.loads((root / "outputs" / "runs" / "reach" / "jv" / f"seed{s}" / "gap.json").read_text())["selected"]
        for s in range(5)
    ]
    assert sum(gaps) == 1, gaps
    # Nothing of the run lands in git: outputs/ is ignored, so DVC adds no .gitignore of its own.
    status = git(["status", "--porcelain", "--untracked-files=all"], root).splitlines()
    added = {f"?? {name}" for name in working_edits()}
    assert [line for line in status if line.startswith("??") and line not in added] == ["?? dvc.lock"], status


def test_repro_reruns_only_what_changed(project):
    root, _ = project
    unchanged = dvc(["repro"], root)
    assert "Running stage" not in unchanged, unchanged[-3000:]
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["study"]["select_top_k"] = 2
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    # A dry run names the stages the parameter feeds (the later ones see changed inputs only once
    # those stages have run); the repro then runs them and what depends on their outputs.
    assert _ran(dvc(["repro", "--dry"], root)) == {"eval_real", "gap"}
    changed = dvc(["repro"], root)
    assert _ran(changed) == {"eval_real", "gap", "replay", "metrics", "report"}, changed[-3000:]


def _ran(log: str) -> set[str]:
    return {line.split("'")[1].split("@")[0] for line in log.splitlines() if line.startswith("Running stage")}


def test_metrics_and_plots_show(project):
    root, _ = project
    shown = dvc(["metrics", "show"], root)
    assert "sr_sim" in shown and "seed0" in shown
    plots = dvc(["plots", "show", "--json"], root)
    assert "er_mean" in plots
