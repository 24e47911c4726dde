"""The registry's promise: a 14th action space is one class and one YAML, and nothing else changes.

The class lives here, the YAML in a temporary config folder on Hydra's search path; the space then
flows through config validation, env specs, a tiny training run, eval_sim, eval_real, metrics, and
the report's table and ER figure."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from pipeline.compose import compose_config
from pipeline.config import ConfigError, validate
from pipeline.control.action_spaces import SPACES, ActionSpaceConfig, JointCommand, JointPosition, fraction, param
from pipeline.envs.factory import make_sim_env
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.report import collect, figures, write_report
from pipeline.runner import run_stages

pytestmark = pytest.mark.smoke

TINY = [
    "train.frames=512",
    "task.ppo.n_envs=16",
    "task.ppo.steps_per_env=16",
    "task.ppo.minibatches=2",
    "task.ppo.epochs=1",
    "eval.episodes=2",
    "eval.n_envs=2",
    "task.episode_steps=10",
    "train.eval_every=1",
    "train.checkpoint_every=1",
    "train.progress=none",
    "train.torch_threads=1",
    "real.twin.seeds=[1234]",
]


class FilteredJointPosition(JointPosition):
    """JPF: JP whose joint target follows q_d = s(a) through a first-order filter from the measured q."""

    name, label = "jpf", "JPF"
    integrators = ("none",)

    @dataclass
    class Params(ActionSpaceConfig):
        smoothing: float = param("share of the way from q to q_d the joint target moves each step", fraction)

    def __init__(self, smoothing: float):
        self.smoothing = smoothing

    def command(self, v_d, fb):
        return JointCommand("position", fb.q + self.smoothing * (v_d - fb.q))


SPACE_YAML = """\
defaults:
  - _base
  - _self_
name: jpf
base: jpf
smoothing: 0.5
"""


@pytest.fixture
def jpf(tmp_path, monkeypatch):
    """The 14th space registered, its YAML in a config folder of its own on Hydra's search path."""
    monkeypatch.chdir(tmp_path)  # MuJoCo's log file
    conf = tmp_path / "conf" / "action_space"
    conf.mkdir(parents=True)
    (conf / "jpf.yaml").write_text(SPACE_YAML)
    with SPACES.added(FilteredJointPosition):
        yield [f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "action_space=jpf"]


def test_a_fourteenth_space_flows_through_the_whole_pipeline(jpf, tmp_path):
    assert "jpf" in SPACES.names() and len(SPACES.names()) == 14

    # Config validation: its own parameter, checked by its declaration.
    dcfg = compose_config([*jpf, f"paths.root={tmp_path / 'out'}", "tracking=none", *TINY])
    cfg = validate(dcfg)
    assert isinstance(cfg.action_space, FilteredJointPosition.Params) and cfg.action_space.smoothing == 0.5
    with pytest.raises(ConfigError, match=r"action_space.smoothing=1.5 must be in \(0, 1\]"):
        validate(compose_config([*jpf, "action_space.smoothing=1.5"]))
    with pytest.raises(
        ConfigError, match=r"action_space.velocity_fraction is not a config key; keys of action_space \(jpf\)"
    ):
        validate(compose_config([*jpf, "+action_space.velocity_fraction=0.5"]))

    # Env specs: a 7-dimensional action in [-1, 1], a position command.
    vec_env = make_sim_env(cfg, 2, seed=0)
    try:
        env = PandaTorchEnv(vec_env)
        assert tuple(env.action_spec.shape)[-1] == 7
        assert vec_env.action_space.name == "jpf" and vec_env.action_space.mode == "position"
        np.testing.assert_allclose(vec_env.action_space.limits()[0], JointPosition().limits()[0])
    finally:
        vec_env.close()

    # A tiny training run, eval_sim, eval_real and metrics.
    run_dir = run_stages(dcfg, ["train", "eval_sim", "eval_real", "metrics"])
    assert run_dir == tmp_path / "out" / "runs" / "reach" / "jpf" / "seed0"
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert 0 <= metrics["sr_sim"] <= 1 and 0 <= metrics["sr_real"] <= 1 and metrics["nte_sim"] >= 0
    assert OmegaConf.load(run_dir / "config.yaml").action_space.smoothing == 0.5

    # The report: a table row with the space's label, and an ER panel of its own.
    result = write_report([tmp_path / "out" / "runs"], tmp_path / "report")
    table = pd.read_csv(tmp_path / "report" / "table.csv")
    row = table[(table["action_space"] == "jpf") & (table["column"] == "sr_sim")]
    assert list(row["label"]) == ["JPF"] and row["n_runs"].iloc[0] == 1
    assert collect.describe_space("jpf") == {"family": "jpf", "variant": "base", "domain": "joint", "order": "position"}
    assert ("JPF", ("jpf",)) in SPACES.panels()
    study = collect.collect([tmp_path / "out" / "runs"])
    fig = figures.plot_er_curves(figures.resample_curves(study.curves), "reach")
    panel = next(ax for ax in fig.axes if ax.get_title() == "JPF")
    assert [t.get_text() for t in panel.get_legend().get_texts()] == ["JPF"]
    assert result["n_runs"] == 1
