"""Config composition and validation: every option of every group, complete action-space files, clear errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf

from pipeline.compose import CONF_DIR, DEFAULT_GROUPS, compose_config, load_config, normalize_overrides
from pipeline.config import Config, ConfigError, validate
from pipeline.control.action_spaces import INTEGRATORS, SPACES, ActionSpaceConfig

GROUPS = sorted(p.name for p in Path(CONF_DIR).iterdir() if p.is_dir())
# Files starting with _ are what options extend (defaults: [_base]), not options.
OPTIONS = [(group, f.stem) for group in GROUPS for f in sorted((Path(CONF_DIR) / group).glob("[!_]*.yaml"))]
SPACE_FILES = sorted((Path(CONF_DIR) / "action_space").glob("[!_]*.yaml"))
COMMON = {f.name for f in dataclasses.fields(ActionSpaceConfig)}
# Values an option leaves for the user to give on the command line (YAML `???`).
REQUIRED = {("real", "log"): ["real.log_path=recorded.parquet"], ("real", "franka"): ["real.franka.host=172.16.0.2"]}


def _override(group: str, option: str) -> str:
    return f"{group}={option}" if group in DEFAULT_GROUPS else f"+{group}={option}"


def test_the_config_groups_are_all_found():
    assert {"action_space", "task", "controller", "sim", "dr", "real", "tracking"} <= set(GROUPS)
    assert sorted(o for g, o in OPTIONS if g == "action_space") == sorted(SPACES.names())
    assert sorted(o for g, o in OPTIONS if g == "task") == ["push", "reach"]


@pytest.mark.parametrize("group,option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_option_of_every_group_composes_and_validates(group, option):
    overrides = [_override(group, option), *REQUIRED.get((group, option), [])]
    cfg = load_config(overrides)
    assert isinstance(cfg, Config)
    # The composed group holds the option's values (those it does not leave to the command line).
    path = Path(CONF_DIR) / group / f"{option}.yaml"
    values = OmegaConf.to_container(OmegaConf.load(path))
    values.pop("defaults", None)
    composed = OmegaConf.to_container(OmegaConf.structured(cfg))
    if "@package _global_" in path.read_text():  # e.g. sweeps: their keys are top-level config keys
        values = {k: v for k, v in values.items() if k not in ("defaults", "hydra")}
        _assert_holds(composed, values, "")
    else:
        _assert_holds(composed[group], values, group)


def _assert_holds(composed: dict, values: dict, where: str) -> None:
    for key, value in values.items():
        if isinstance(value, dict):
            _assert_holds(composed[key], value, f"{where}.{key}")
        elif value != "???" and not (isinstance(value, str) and "${" in value):  # mandatory or interpolated
            assert composed[key] == value, f"{where}.{key}: {composed[key]!r} != {value!r}"


@pytest.mark.parametrize("path", SPACE_FILES, ids=lambda p: p.stem)
def test_an_action_space_file_states_only_its_own_values(path):
    """A base space's file: its name, base and parameters; a delta space's: it extends its base
    space's file and states its name, integrator and c, and only those of its base's parameters it
    changes. Composed, a space has exactly its schema's keys."""
    values = yaml.safe_load(path.read_text())
    base, integrator = SPACES.split(path.stem)
    own = {f.name for f in dataclasses.fields(SPACES.schema(base))} - COMMON
    if integrator == "none":
        assert values["defaults"] == ["_base", "_self_"]
        assert set(values) - {"defaults"} == {"name", "base"} | own
    else:
        assert values["defaults"] == [base, "_self_"]
        changed = set(values) - {"defaults", "name", "integrator", "c"}
        assert {"name", "integrator", "c"} <= set(values) and changed <= own, changed - own
        base_values = yaml.safe_load((path.parent / f"{base}.yaml").read_text())
        for key in changed:
            assert values[key] != base_values[key], f"{path.name}: {key} is {values[key]!r} as in {base}.yaml"
    composed = OmegaConf.to_container(compose_config([f"action_space={path.stem}"]).action_space)
    assert set(composed) == COMMON | own or (integrator == "none" and set(composed) == (COMMON - {"c"}) | own)
    assert composed["name"] == path.stem and composed["base"] == base
    assert INTEGRATORS[composed["integrator"]].prefix + base == path.stem


def test_action_space_files_are_the_registered_spaces():
    assert sorted(p.stem for p in SPACE_FILES) == sorted(SPACES.names())


def test_every_parameter_has_a_one_line_doc():
    for name, cls in SPACES.bases.items():
        for f in dataclasses.fields(cls.Params):
            doc = f.metadata.get("doc", "")
            assert doc and "\n" not in doc and len(doc) < 100, f"{name}.{f.name}"


def test_the_sweeps_and_params_yaml_list_every_space():
    """The lists a study runs over are checked against the registry (a space left out fails here)."""
    root = Path(CONF_DIR).parent
    study = yaml.safe_load((root / "params.yaml").read_text())["study"]["action_spaces"]
    assert sorted(study) == sorted(SPACES.names()), "params.yaml: study.action_spaces"
    for sweep in ("paper", "smoke"):
        swept = yaml.safe_load((Path(CONF_DIR) / "sweep" / f"{sweep}.yaml").read_text())["hydra"]["sweeper"]["params"]
        assert sorted(swept["action_space"].split(",")) == sorted(SPACES.names()), f"conf/sweep/{sweep}.yaml"


# Errors name the bad value and what would be valid ------------------------------------------------
def test_unknown_action_space_lists_the_choices():
    with pytest.raises(HydraException, match=r"(?s)action_space/warp.*Available options.*mi_delta_cp.*oi_delta_jv"):
        load_config(["action_space=warp"])
    with pytest.raises(HydraException, match=r"(?s)action_space/warp.*Available options.*jv"):
        load_config(["+action_space=warp"])


def test_unknown_task_lists_the_choices():
    with pytest.raises(HydraException, match=r"(?s)task/stack.*Available options.*push.*reach"):
        load_config(["task=stack"])


def test_unknown_names_inside_a_group_fail_at_validation():
    with pytest.raises(ConfigError, match=r"action_space.name='warp' does not match base='jv' with integrator='none'"):
        load_config(["action_space.name=warp"])
    with pytest.raises(ConfigError, match=r"action_space.base='jerk' is unknown; valid: jp, jv, jt, cp, cv"):
        load_config(["action_space.base=jerk"])
    with pytest.raises(
        ConfigError, match=r"action_space.integrator='rk4' is unknown; valid: none, one_step, multi_step"
    ):
        load_config(["action_space.integrator=rk4"])
    with pytest.raises(ConfigError, match=r"action_space.name='cv' does not match base='jv'"):
        load_config(["action_space=cv", "action_space.base=jv"])
    with pytest.raises(
        ConfigError, match=r"action_space.velocity_fraction is not a config key; keys of action_space \(jp\)"
    ):
        load_config(["action_space.base=jp"])
    with pytest.raises(ConfigError, match=r"action_space.integrator='one_step' is not available for jt; valid: none"):
        load_config(
            [
                "action_space=jt",
                "action_space.integrator=one_step",
                "+action_space.c=1",
                "action_space.name=oi_delta_jt",
            ]
        )


def test_a_space_without_integrator_reads_no_c():
    with pytest.raises(HydraException, match="action_space.c"):  # jv's file has no c: Hydra refuses the key
        load_config(["action_space.c=0.5"])
    with pytest.raises(ConfigError, match=r"action_space.c=0.5 is read by the delta spaces only, not by jv"):
        load_config(["+action_space.c=0.5"])
    with pytest.raises(ConfigError, match=r"task.name='stack' is unknown; valid: reach, push"):
        load_config(["task.name=stack"])


@pytest.mark.parametrize("key", ["stiffness", "damping"])
def test_negative_gains_fail(key):
    bad = "[600,600,-5,600,250,150,50]"
    with pytest.raises(
        ConfigError, match=rf"controller.{key} must be >= 0, got \[600.0, 600.0, -5.0.*\(bad: \[-5.0\]\)"
    ):
        load_config([f"controller.{key}={bad}"])
    with pytest.raises(ConfigError, match=rf"controller.{key} must have 7 values, got 2"):
        load_config([f"controller.{key}=[1,2]"])


@pytest.mark.parametrize("c", ["0", "-0.5"])
def test_non_positive_c_fails(c):
    with pytest.raises(ConfigError, match=rf"action_space.c={float(c)} must be > 0"):
        load_config(["action_space=mi_delta_jv", f"action_space.c={c}"])


@pytest.mark.parametrize("fraction", ["0", "-0.1", "1.01", "2"])
def test_velocity_fraction_outside_0_1_fails(fraction):
    with pytest.raises(ConfigError, match=rf"action_space.velocity_fraction={float(fraction)} must be in \(0, 1\]"):
        load_config(["action_space=cv", f"action_space.velocity_fraction={fraction}"])


def test_velocity_fraction_of_exactly_one_is_valid():
    assert load_config(["action_space.velocity_fraction=1"]).action_space.velocity_fraction == 1.0


@pytest.mark.parametrize(
    "override,message",
    [
        ("action_space=jt action_space.torque_fraction=1.5", r"action_space.torque_fraction=1.5 must be in \(0, 1\]"),
        ("action_space=cp action_space.pose_gain=0", r"action_space.pose_gain=0.0 must be > 0"),
        ("controller.ik_damping=0", r"controller.ik_damping=0.0 must be > 0"),
        ("controller.nullspace_gain=-1", r"controller.nullspace_gain=-1.0 must be >= 0"),
        ("sim.physics_hz=1000", r"sim.physics_hz=1000.0 must be a positive integer multiple of sim.policy_hz=60.0"),
        ("task.rewards.length_scale=0", r"task.rewards.length_scale=0.0 must be > 0"),
        ("task=push task.rewards.exact_stillness=-1", r"task.rewards.exact_stillness=-1.0 must be >= 0"),
        ("real.backend=robot", r"real.backend='robot' is unknown; valid: twin, log"),
        (
            "stages=[train,deploy]",
            r"unknown stages \['deploy'\]; valid: train, eval_sim, eval_real, replay, gap, metrics",
        ),
        (
            "action_space=cp action_space.position_min=[0.9,-0.6,0.0]",
            r"position_min=\[0.9, -0.6, 0.0\] and position_max=\[0.8, 0.6, 0.8\]",
        ),
        ("dr.mass=[0.5,0.2]", r"dr.mass=\[0.5, 0.2\] must be \[low, high\]"),
        ("train.eval_every=0", r"train.eval_every=0 must be >= 1"),
        ("train.torch_threads=0", r"train.torch_threads=0 must be >= 1"),
        ("task.ppo.desired_kl=-0.01", r"task.ppo.desired_kl=-0.01 must be >= 0"),
        ("task.ppo.desired_kl=0.01", r"task.ppo.desired_kl=0.01 adapts .* set task.ppo.anneal_lr=false"),
        (
            "action_space=oi_delta_jv action_space.c=fast",
            r"invalid config: action_space.c='fast' must be float or null",
        ),
    ],
)
def test_other_invalid_values_fail_naming_the_value(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(override.split(" "))


def test_log_backend_needs_a_log_path():
    with pytest.raises(
        ConfigError, match=r"real.log_path=None must name a trajectory Parquet file when real.backend='log'"
    ):
        load_config(["real=log"])
    assert load_config(["real=log", "real.log_path=run.parquet"]).real.log_path == "run.parquet"


def test_unknown_keys_fail():
    with pytest.raises(HydraException, match="velocity_frac"):  # on the command line: Hydra's struct mode
        load_config(["action_space.velocity_frac=0.5"])
    plain = OmegaConf.create(OmegaConf.to_container(compose_config()))  # e.g. a hand-edited config.yaml
    plain.action_space.velocity_frac = 0.5
    with pytest.raises(ConfigError, match="velocity_frac"):
        validate(plain)
    del plain.action_space["velocity_frac"]
    assert validate(plain) == load_config()


# `+action_space=X` and `action_space=X` --------------------------------------------------------------
def test_normalize_overrides():
    assert normalize_overrides(["+action_space=jp", "+task=push", "action_space=cv", "seed=3"]) == [
        "action_space=jp",
        "task=push",
        "action_space=cv",
        "seed=3",
    ]
    # Groups that the defaults list does not set, and `++` overrides, keep their prefix.
    assert normalize_overrides(["+sweep=paper", "++seed=2", "+extra.key=1"]) == [
        "+sweep=paper",
        "++seed=2",
        "+extra.key=1",
    ]


@pytest.mark.parametrize("space", ["oi_delta_jv", "cp"])
def test_both_override_forms_give_the_same_config(space):
    plus = load_config([f"+action_space={space}", "task=push", "seed=3"])
    plain = load_config([f"action_space={space}", "+task=push", "seed=3"])
    assert plus == plain
    assert plus.action_space.name == space and plus.task.name == "push" and plus.seed == 3


def test_hydra_alone_refuses_plus_on_a_defaults_group():
    """What normalize_overrides is for: without it `+action_space=X` is an error."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        with pytest.raises(HydraException, match="action_space"):
            compose(config_name="config", overrides=["+action_space=jp"])


def test_defaults():
    cfg = load_config()
    assert (cfg.task.name, cfg.action_space.name, cfg.seed) == ("reach", "jv", 0)
    assert (cfg.sim.physics_hz, cfg.sim.policy_hz) == (120, 60)
    assert cfg.real.backend == "twin" and cfg.real.twin["physics_hz"] == 1000


def test_a_switched_off_feature_hashes_as_a_setup_that_never_had_it():
    """config.ONLY_WITH: task.chain_episodes_after does nothing while task.chain_episodes is false, so it is
    left out of every hash of a setup then (a run that switches chaining off hashes as one from before it)."""
    from pipeline.config import drop_added_later

    def hashed(chain: bool, after: int) -> dict:
        overrides = ["task=push", f"task.chain_episodes={str(chain).lower()}", f"task.chain_episodes_after={after}"]
        setup = OmegaConf.to_container(compose_config(overrides), resolve=True)
        drop_added_later(setup)
        return setup["task"]

    assert hashed(False, 3_000_000) == hashed(False, 0)
    assert "chain_episodes_after" not in hashed(False, 3_000_000)
    assert hashed(True, 3_000_000)["chain_episodes_after"] == 3_000_000


def test_push_chains_its_episodes_from_half_its_budget():
    """conf/task/push.yaml: task.chain_episodes_after follows train.frames (${scaled:...}), so a shorter run
    (a tune trial at 6M) chains its second half as the default does; a number given on the command line wins."""
    default = load_config(["task=push"])
    assert default.task.chain_episodes_after == default.train.frames // 2
    assert load_config(["task=push", "train.frames=6000000"]).task.chain_episodes_after == 3_000_000
    given = load_config(["task=push", "train.frames=6000000", "task.chain_episodes_after=1000"])
    assert given.task.chain_episodes_after == 1000


def test_scaled_names_a_value_that_is_not_a_number():
    cfg = OmegaConf.create({"frames": "many", "after": "${scaled:${frames},0.5}"})
    with pytest.raises(Exception, match="scaled:many,0.5 needs two numbers"):
        cfg.after


def test_a_push_run_resumes_with_a_grown_budget():
    """ppo.fingerprint leaves out the schedules over the budget: a push run resumed with more train.frames
    (its chain_episodes_after moves with them) continues. bench/learning.py's setup id, which says what a
    row learned from, keeps the chain point."""
    import sys

    from pipeline.rl import ppo

    sys.path.insert(0, str(CONF_DIR.parent / "bench"))
    from learning import setup_id

    short, default, moved = (
        ["task=push", "train.frames=6000000"],
        ["task=push"],
        ["task=push", "task.chain_episodes_after=1000"],
    )
    assert (
        ppo.fingerprint(load_config(short))
        == ppo.fingerprint(load_config(default))
        == ppo.fingerprint(load_config(moved))
    )
    assert setup_id(compose_config(moved), "fp32") != setup_id(compose_config(default), "fp32")
