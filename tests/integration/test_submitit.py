"""The cluster launcher (hydra-submitit-launcher), exercised with submitit's local executor: the same
multirun a SLURM cluster would run, as local processes."""

from __future__ import annotations

import pytest
from pipeline_runs import TINY, cli, output, present

pytestmark = pytest.mark.integration


def test_multirun_through_submitit_local(tmp_path):
    result = cli(
        [
            "-m",
            "action_space=jv,cv",
            "hydra/launcher=submitit_local",
            "hydra.launcher.timeout_min=10",
            "stages=[train,eval_sim]",
            "tracking=none",
            f"paths.root={tmp_path / 'out'}",
            *TINY,
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert result.returncode == 0, output(result)
    for space in ("jv", "cv"):
        run = tmp_path / "out" / "runs" / "reach" / space / "seed0"
        assert present(run, ("checkpoint.pt", "train.csv", "eval_sim.parquet")) == {
            "checkpoint.pt",
            "train.csv",
            "eval_sim.parquet",
        }, output(result)


def test_cluster_launcher_config_composes():
    from hydra import compose, initialize_config_dir

    from pipeline.compose import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            config_name="config", overrides=["+sweep=paper", "hydra/launcher=cluster"], return_hydra_config=True
        )
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.cpus_per_task == 2
