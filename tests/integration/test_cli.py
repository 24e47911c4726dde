"""The command line as users type it (README: Commands), in subprocesses: both `+action_space=X` and
`action_space=X`, `stages=[...]`, every stage module alone, and bad input refused before any work."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf
from pipeline_runs import RUN_FILES, TINY, TRAIN_FILES, cli, output, present

from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.stages import ORDER, OUTPUTS

pytestmark = pytest.mark.integration

SPACE = "oi_delta_jv"


def _run_dir(root):
    return root / "runs" / "reach" / SPACE / "seed0"


def test_plus_form_runs_every_stage(tmp_path):
    root = tmp_path / "out"
    result = cli([f"+action_space={SPACE}", f"paths.root={root}", "tracking=none", *TINY], cwd=tmp_path)
    assert result.returncode == 0, output(result)
    run_dir = _run_dir(root)
    assert present(run_dir) == set(RUN_FILES), output(result)
    assert OmegaConf.load(run_dir / "config.yaml").action_space.name == SPACE
    # It ends with its summary: our numbers beside the paper's, the run folder, how to see it in MLflow.
    summary = result.stdout[result.stdout.index(f"reach/{SPACE}/seed0: ours beside the paper's") :]
    for line in (
        "SR (sim) [%]",
        "SR (real) [%]",
        "ACC (real) [cm]",
        "ECV (sim) [%]",
        "NTE (sim)",
        "NTE (real)",
        "OTE [rad]",
    ):
        assert line in summary, summary
    assert "97 ± 5" in summary  # the paper's real SR of OIΔJV on reach
    assert f"Run folder: {run_dir}" in summary and "MLflow: off (tracking=none)" in summary, summary
    assert sorted(p.name for p in (root / "runs" / "reach").iterdir()) == [SPACE]  # nothing written for the default jv


def test_plain_form_with_train_stage_only(tmp_path):
    root = tmp_path / "out"
    result = cli(
        [f"action_space={SPACE}", "stages=[train]", f"paths.root={root}", "tracking=none", *TINY], cwd=tmp_path
    )
    assert result.returncode == 0, output(result)
    run_dir = _run_dir(root)
    assert present(run_dir) == set(TRAIN_FILES), output(result)  # train's outputs, no other stage's
    config = OmegaConf.load(run_dir / "config.yaml")
    assert config.action_space.name == SPACE and config.action_space.integrator == "one_step"


def test_stage_modules_run_alone(tmp_path):
    """`python -m pipeline.stages.<name>` with the same overrides: each adds its own outputs only and
    leaves the earlier stages' files untouched."""
    root = tmp_path / "out"
    run_dir = _run_dir(root)
    outputs = {name: set(OUTPUTS[name]) for name in ORDER}  # the stage registry's, so a new stage is covered
    outputs["train"].add("config.yaml")
    expected: set[str] = set()
    for name in ORDER:
        before = {f: (run_dir / f).stat().st_mtime_ns for f in expected - {"config.yaml"}}
        result = cli(
            [f"+action_space={SPACE}", f"paths.root={root}", "tracking=none", *TINY],
            cwd=tmp_path,
            module=f"pipeline.stages.{name}",
        )
        assert result.returncode == 0, f"stage {name}: {output(result)}"
        expected |= outputs[name]
        assert present(run_dir, set().union(*outputs.values())) == expected, f"after stage {name}"
        assert {f: (run_dir / f).stat().st_mtime_ns for f in before} == before, (
            f"stage {name} rewrote an earlier stage's file"
        )


BAD_INPUT = {
    "unknown-action-space": ("action_space=nope", ["nope", *ACTION_SPACE_NAMES]),
    "unknown-task": ("task=nope", ["nope", "reach", "push"]),
    "negative-stiffness": ("controller.stiffness=[600,-5,600,600,250,150,50]", ["controller.stiffness", "-5", ">= 0"]),
    "zero-c": ("action_space=mi_delta_jv action_space.c=0", ["action_space.c=0", "> 0"]),
    "velocity-fraction": ("action_space.velocity_fraction=1.5", ["velocity_fraction=1.5", "(0, 1]"]),
    "unknown-stage": ("stages=[nope]", ["nope", *ORDER]),
}


# Every bad input through `python -m pipeline`; the stage modules share the entry point: one of each kind there.
BAD_CASES = [(case, "pipeline") for case in BAD_INPUT] + [
    (case, "pipeline.stages.train") for case in ("unknown-action-space", "negative-stiffness", "velocity-fraction")
]


@pytest.mark.parametrize("case,module", BAD_CASES, ids=[f"{m}-{c}" for c, m in BAD_CASES])
def test_bad_input_fails_before_any_work(tmp_path, case, module):
    override, words = BAD_INPUT[case]
    root = tmp_path / "out"
    result = cli(
        [*override.split(" "), f"paths.root={root}", "tracking=none", *TINY], cwd=tmp_path, module=module, timeout=120
    )
    assert result.returncode == 2, output(result)
    text = result.stdout + result.stderr
    missing = [w for w in words if w not in text]
    assert not missing, f"the message lacks {missing}: {output(result)}"
    assert "Traceback" not in text, output(result)  # a plain message, not a crash
    assert len(result.stderr.strip().splitlines()) == 1, output(
        result
    )  # one line (tests/integration/test_user_errors.py: every kind)
    assert not root.exists(), f"files were written before the input was checked: {sorted(map(str, root.rglob('*')))}"
