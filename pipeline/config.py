"""Structured configs: the schema every composed config is validated against before any work starts.

The YAML files under conf/ hold the values; each section here is one dataclass that says which keys
exist, their types, and (in its `check()`) their valid ranges. The action_space section's schema is
the chosen base space's `Params` (pipeline/control/action_spaces.py). `validate(cfg)` turns a
composed DictConfig into a checked `Config` or raises ConfigError naming the bad value and what
would be valid.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from pipeline.control.action_spaces import INTEGRATORS, SPACES, ActionSpaceConfig
from pipeline.errors import ConfigError, one_line
from pipeline.stages import ORDER as STAGES  # declared once, with the stages' files

__all__ = ["Config", "ConfigError", "validate"]

TASK_NAMES = ("reach", "push")
REAL_BACKENDS = ("twin", "log", "franka")
FRANKA_REALTIME = ("enforce", "ignore")
PRECISIONS = ("auto", "fp32", "bf16")
PROGRESS = ("auto", "bar", "log", "none")


def _scaled(value, factor) -> int:
    """`${scaled:${train.frames},0.5}`: a whole number that follows another config value, so that a
    schedule scales with the budget (conf/task/push.yaml's task.chain_episodes_after)."""
    try:
        return int(float(value) * float(factor))
    except ValueError:
        raise ValueError(
            f"scaled:{value},{factor} needs two numbers (e.g. ${{scaled:${{train.frames}},0.5}})"
        ) from None


OmegaConf.register_new_resolver("scaled", _scaled, replace=True)


#: Config keys that change only how fast a run goes or what it prints, not what it learns: setups that
#: differ in them are one setup (bench/learning.py's setup id, +sweep=tune's study key).
SPEED_ONLY = {"sim": ("n_threads",), "train": ("torch_threads", "progress", "checkpoint_every")}


def drop_speed_only(setup: dict) -> None:
    for section, keys in SPEED_ONLY.items():
        for key in keys:
            setup[section].pop(key, None)


#: Config keys added after checkpoints were first fingerprinted, with the value that reproduces the
#: behaviour from before them: at that value a key is left out of every hash of a setup (a checkpoint's
#: fingerprint, bench/learning.py's setup id, the tune study key), so what was hashed before keeps its hash.
ADDED_LATER = {
    ("task", "rewards", "push_approach_offset"): 0.0,
    ("task", "ppo", "clip_grad_per_network"): False,
    ("task", "ppo", "normalize_reward"): False,
    ("task", "eval_episodes"): 27,  # eval.episodes' value before it was per task
    ("task", "chain_episodes"): False,
    ("sim", "safety"): False,
    ("task", "ppo", "desired_kl"): 0.0,
    ("task", "rewards", "exact_stillness"): 1.0,
    ("task", "chain_episodes_after"): 0,
    ("action_space", "tilt_correction"): "least_change",
}

#: Config keys that do nothing unless another key is set (true, or not null): while it is not they are left
#: out of the hashes too, so a setup that switches a feature off hashes as one that never had it.
ONLY_WITH = {
    ("task", "chain_episodes_after"): ("task", "chain_episodes"),
    ("action_space", "tilt_correction"): ("action_space", "max_tilt"),
}


def _section(setup: dict, parents) -> dict:
    """The section of a setup under `parents` ({} where the setup has none, e.g. a tune study's)."""
    for name in parents:
        setup = setup.get(name, {})
    return setup


def drop_added_later(setup: dict) -> None:
    """Leaves out of a setup (in place) the keys of ADDED_LATER at their neutral value and the keys of
    ONLY_WITH whose switch is off."""
    for path, (*switch_parents, switch) in ONLY_WITH.items():
        *parents, key = path
        if not _section(setup, switch_parents).get(switch, False):
            _section(setup, parents).pop(key, None)
    for path, neutral in ADDED_LATER.items():
        *parents, key = path
        section = _section(setup, parents)
        if section.get(key, neutral) == neutral:
            section.pop(key, None)


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def _positive_list(name: str, values, length: int | None = None, allow_zero: bool = False) -> None:
    values = list(values)
    if length is not None:
        _require(len(values) == length, f"{name} must have {length} values, got {len(values)}: {values}")
    bad = [v for v in values if (v < 0 if allow_zero else v <= 0)]
    _require(not bad, f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {values} (bad: {bad})")


def _one_of(name: str, value, valid) -> None:
    _require(value in valid, f"{name}={value!r} is unknown; valid: {', '.join(valid)}")


@dataclass
class ControllerConfig:
    stiffness: list[float] = MISSING  # K, Nm/rad per joint
    damping: list[float] = MISSING  # D, Nms/rad per joint
    nullspace_gain: float = MISSING  # k_n of the IK null-space pull, 1/s
    ik_damping: float = MISSING  # damping of the pseudo-inverse

    def check(self) -> None:
        _positive_list("controller.stiffness", self.stiffness, 7, allow_zero=True)
        _positive_list("controller.damping", self.damping, 7, allow_zero=True)
        _require(self.nullspace_gain >= 0, f"controller.nullspace_gain={self.nullspace_gain} must be >= 0")
        _require(self.ik_damping > 0, f"controller.ik_damping={self.ik_damping} must be > 0")


@dataclass
class SimConfig:
    physics_hz: float = MISSING
    policy_hz: float = MISSING
    armature: float = MISSING
    joint_damping: float = MISSING
    n_threads: int = MISSING
    max_joint_speed: float = MISSING  # rad/s beyond which a world counts as unstable and is reset
    safety: bool = MISSING  # the robot's safety layer on the training targets (envs/factory.py)

    def check(self) -> None:
        ratio = self.physics_hz / self.policy_hz if self.policy_hz > 0 else 0
        _require(
            self.policy_hz > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
            f"sim.physics_hz={self.physics_hz} must be a positive integer multiple of sim.policy_hz={self.policy_hz}",
        )
        _require(
            self.armature >= 0 and self.joint_damping >= 0,
            f"sim.armature={self.armature} and sim.joint_damping={self.joint_damping} must be >= 0",
        )
        _require(self.n_threads >= 1, f"sim.n_threads={self.n_threads} must be >= 1")


@dataclass
class RewardConfig:
    """task.rewards: every lambda and threshold of the reward terms (pipeline/envs/tasks.py)."""

    distance: float = MISSING
    length_scale: float = MISSING  # sigma of the distance term, m (1.0: the paper's literal formula)
    exact: float = MISSING
    exact_epsilon: float = MISSING
    exact_stillness: float = 1.0  # scale of r_exact's stillness part 1 / (1 + 100 |dq|^2); 1 is the paper's
    velocity: float = MISSING
    smoothness: float = MISSING
    neutral: float = MISSING
    limit: float = MISSING
    push: float = 0.0
    push_length_scale: float = 0.1  # push: sigma of r_push, object to goal, m
    push_approach_offset: float = 0.0  # push: r_dist/r_exact aim this far behind the box, away from the goal, m
    collision: float = 0.0
    collision_height: float = 0.02

    def check(self) -> None:
        _require(
            self.length_scale > 0,
            f"task.rewards.length_scale={self.length_scale} must be > 0 (1.0 is the paper's literal formula)",
        )
        _require(self.push_length_scale > 0, f"task.rewards.push_length_scale={self.push_length_scale} must be > 0")
        _require(
            self.push_approach_offset >= 0,
            f"task.rewards.push_approach_offset={self.push_approach_offset} must be >= 0 (0: the box's centre)",
        )
        _require(
            self.exact_stillness >= 0,
            f"task.rewards.exact_stillness={self.exact_stillness} must be >= 0 (1: the paper's r_exact, 0: no stillness bonus)",
        )


@dataclass
class PPOConfig:
    n_envs: int = MISSING
    steps_per_env: int = MISSING
    epochs: int = MISSING
    minibatches: int = MISSING
    lr: float = MISSING
    gamma: float = MISSING
    gae_lambda: float = MISSING
    clip_epsilon: float = MISSING
    entropy_coef: float = MISSING
    critic_coef: float = MISSING
    max_grad_norm: float = MISSING
    init_log_std: float = MISSING
    anneal_lr: bool = MISSING
    clip_grad_per_network: bool = False  # max_grad_norm bounds the actor's and the critic's gradients each, not jointly
    normalize_reward: bool = False  # PPO sees rewards over the running std of the discounted return
    desired_kl: float = 0.0  # > 0: each update's KL sets the next learning rate (rl/ppo.py adapt_lr)

    def check(self) -> None:
        for name in ("n_envs", "steps_per_env", "epochs", "minibatches"):
            _require(getattr(self, name) >= 1, f"task.ppo.{name}={getattr(self, name)} must be >= 1")
        batch = self.n_envs * self.steps_per_env
        _require(
            batch % self.minibatches == 0,
            f"task.ppo.minibatches={self.minibatches} must divide n_envs * steps_per_env = {batch}",
        )
        _require(
            self.lr > 0 and 0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1 and self.clip_epsilon > 0,
            f"task.ppo: lr={self.lr} must be > 0, gamma={self.gamma} in (0, 1], gae_lambda={self.gae_lambda} "
            f"in [0, 1], clip_epsilon={self.clip_epsilon} > 0",
        )
        _require(
            self.desired_kl >= 0, f"task.ppo.desired_kl={self.desired_kl} must be >= 0 (0: no adaptive learning rate)"
        )
        _require(
            not (self.desired_kl > 0 and self.anneal_lr),
            f"task.ppo.desired_kl={self.desired_kl} adapts the learning rate, task.ppo.anneal_lr=true anneals it: "
            "set task.ppo.anneal_lr=false, or desired_kl=0",
        )


@dataclass
class TaskConfig:
    name: str = MISSING
    episode_steps: int = MISSING
    success_epsilon: float = MISSING
    init_noise: float = MISSING
    goal_low: list[float] = MISSING
    goal_high: list[float] = MISSING
    eval_grid: list[int] = MISSING  # reach: goals per axis of the evaluation grid
    eval_episodes: int = MISSING  # eval.episodes' default: reach the grid's goals, push chained episodes
    object_low: list[float] = field(default_factory=list)  # push: object start area (x, y)
    object_high: list[float] = field(default_factory=list)
    object_half_size: float = 0.0
    min_goal_distance: float = 0.0
    max_eval_distance: float = 0.0  # push evaluation: reset the object when it leaves the area by more than this
    chain_episodes: bool = False  # push training: boxes start where the last episode left them (the evaluation's rule)
    chain_episodes_after: int = 0  # with chain_episodes: chain only from this many training frames on (else unused);
    # push's default follows the budget, ${scaled:${train.frames},0.5}
    frames: int = MISSING  # the task's default training budget (train.frames)
    network: list[int] = MISSING
    torque_extra_layers: list[int] = MISSING  # prepended for torque spaces (jt), as the paper does
    rewards: RewardConfig = field(default_factory=RewardConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def check(self) -> None:
        _one_of("task.name", self.name, TASK_NAMES)
        _require(self.episode_steps >= 1, f"task.episode_steps={self.episode_steps} must be >= 1")
        _require(self.success_epsilon > 0, f"task.success_epsilon={self.success_epsilon} must be > 0")
        _require(
            len(self.goal_low) == 3
            and len(self.goal_high) == 3
            and all(lo <= hi for lo, hi in zip(self.goal_low, self.goal_high)),
            f"task.goal_low={list(self.goal_low)} and goal_high={list(self.goal_high)} must be 3 values each with low <= high",
        )
        _positive_list("task.network", self.network)
        _positive_list("task.eval_grid", self.eval_grid, 3)
        _require(
            self.chain_episodes_after >= 0,
            f"task.chain_episodes_after={self.chain_episodes_after} must be >= 0 frames (0: chain from the start)",
        )
        self.rewards.check()
        self.ppo.check()


@dataclass
class DRConfig:
    enabled: bool = MISSING
    friction: list[float] = MISSING
    mass: list[float] = MISSING

    def check(self) -> None:
        if self.enabled:
            for name in ("friction", "mass"):
                r = list(getattr(self, name))
                _require(len(r) == 2 and 0 < r[0] <= r[1], f"dr.{name}={r} must be [low, high] with 0 < low <= high")


@dataclass
class TrainConfig:
    frames: int = MISSING
    checkpoint_every: int = MISSING  # PPO iterations between checkpoints
    eval_every: int = MISSING  # PPO iterations between evaluations on the reach goal grid (sr_grid)
    torch_threads: int = MISSING
    progress: str = MISSING  # auto | bar | log | none
    precision: str = "auto"  # PPO updates: auto (bf16 where the CPU has AMX or AVX512-BF16) | fp32 | bf16
    stagger_episodes: bool = True  # the worlds' first episodes end at random steps, so rollouts mix episode phases

    def check(self) -> None:
        _require(self.frames >= 1, f"train.frames={self.frames} must be >= 1")
        _require(self.checkpoint_every >= 1, f"train.checkpoint_every={self.checkpoint_every} must be >= 1")
        _require(
            self.eval_every >= 1,
            f"train.eval_every={self.eval_every} must be >= 1 (PPO iterations between grid evaluations)",
        )
        _require(self.torch_threads >= 1, f"train.torch_threads={self.torch_threads} must be >= 1")
        _one_of("train.progress", self.progress, PROGRESS)
        _one_of("train.precision", self.precision, PRECISIONS)


@dataclass
class EvalConfig:
    episodes: int = MISSING
    n_envs: int = MISSING
    video: bool = MISSING
    video_episodes: int = MISSING
    video_fps: int = MISSING

    def check(self) -> None:
        _require(
            self.episodes >= 1 and self.n_envs >= 1,
            f"eval.episodes={self.episodes} and eval.n_envs={self.n_envs} must be >= 1",
        )


@dataclass
class FrankaConfig:
    """real=franka: a physical Franka Research 3 through franky-control (pipeline/real/franka.py,
    docs/real_robot.md). Only read when real.backend=franka."""

    host: Optional[str] = None  # the robot's FCI address (the control box's IP)
    dry_run: bool = False  # connect, read the state and check it; move nothing
    confirm: bool = True  # the operator confirms each move to an episode's start (needs a terminal)
    realtime: str = "enforce"  # libfranka's real-time check: enforce (a robot) | ignore (a simulator only)
    start_speed: float = 0.1  # the slow joint motion to the start: fraction of Franka's velocity/acceleration/jerk
    joint_margin: float = 0.05  # rad: every target and measured q stays this far inside Franka's joint limits
    workspace_min: list[float] = field(default_factory=lambda: [0.15, -0.6, 0.05])  # m, tool position box (base frame)
    workspace_max: list[float] = field(default_factory=lambda: [0.85, 0.6, 0.9])
    collision_torque: float = 20.0  # Nm: libfranka's joint collision reflex threshold
    collision_force: float = 30.0  # N: its Cartesian collision reflex threshold
    connection_timeout_s: float = 1.0  # no robot state for this long: the connection is lost
    # The safety layer on the targets (keys of real.twin.safety: enabled, low_pass, rate_limit, cutoff_hz,
    # margin; unset keys: the paper's) and the clock constraints are judged on (null: sim.physics_hz).
    safety: dict[str, Any] = field(default_factory=dict)
    constraint_hz: Optional[float] = None

    def check(self) -> None:
        f = self  # real.franka
        _require(
            bool(f.host),
            f"real.franka.host={f.host!r} must name the robot's FCI address (its control box's IP), e.g. real.franka.host=172.16.0.2",
        )
        _require(
            f.realtime in FRANKA_REALTIME,
            f"real.franka.realtime={f.realtime!r} is unknown; valid: {', '.join(FRANKA_REALTIME)}",
        )
        _require(
            0 < f.start_speed <= 1,
            f"real.franka.start_speed={f.start_speed} must be in (0, 1] (a fraction of Franka's limits)",
        )
        _require(0 <= f.joint_margin < 0.5, f"real.franka.joint_margin={f.joint_margin} must be in [0, 0.5) rad")
        _require(
            len(f.workspace_min) == 3
            and len(f.workspace_max) == 3
            and all(lo < hi for lo, hi in zip(f.workspace_min, f.workspace_max)),
            f"real.franka.workspace_min={list(f.workspace_min)} and workspace_max={list(f.workspace_max)} must be 3 values each with min < max",
        )
        _require(
            f.collision_torque > 0 and f.collision_force > 0,
            f"real.franka.collision_torque={f.collision_torque} and collision_force={f.collision_force} must be > 0",
        )
        _require(f.connection_timeout_s > 0, f"real.franka.connection_timeout_s={f.connection_timeout_s} must be > 0")
        keys = {"enabled", "low_pass", "rate_limit", "cutoff_hz", "margin"}
        _require(
            set(f.safety) <= keys,
            f"real.franka.safety has unknown keys {sorted(set(f.safety) - keys)}; valid: {', '.join(sorted(keys))}",
        )
        _require(
            f.constraint_hz is None or f.constraint_hz > 0,
            f"real.franka.constraint_hz={f.constraint_hz} must be null or > 0",
        )


@dataclass
class RealConfig:
    backend: str = MISSING  # one of REAL_BACKENDS; each backend reads its own sub-section (twin: real.twin)
    log_path: Optional[str] = None
    # The paper's protocol: of the seeds `select_seeds` of a (task, action space), only the best
    # `select_top_k` by final training reward go to the real robot. null: every seed goes.
    select_top_k: Optional[int] = None
    select_seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    # The gap stage runs for the best `gap_top_k` of the seeds that go to the robot (null: all of them).
    gap_top_k: Optional[int] = None
    twin: dict[str, Any] = field(default_factory=dict)  # the twin's parameters: TwinParams (pipeline/real/twin.py)
    franka: FrankaConfig = field(default_factory=FrankaConfig)  # real=franka's robot and safety settings

    def check(self) -> None:
        _one_of("real.backend", self.backend, REAL_BACKENDS)
        # conf/real/log.yaml marks log_path mandatory (???), but merging into the schema's default (None) drops that.
        _require(
            self.backend != "log" or bool(self.log_path),
            f"real.log_path={self.log_path!r} must name a trajectory Parquet file when real.backend='log'",
        )
        k, n = self.select_top_k, len(self.select_seeds)
        _require(
            k is None or 1 <= k <= n,
            f"real.select_top_k={k} must be null or between 1 and the number of real.select_seeds ({n})",
        )
        g = self.gap_top_k
        _require(
            g is None or 1 <= g <= (k or n),
            f"real.gap_top_k={g} must be null or between 1 and the number of seeds that go to the robot ({k or n})",
        )
        if self.backend == "twin":
            from pipeline.real.twin import TwinParams  # the twin's parameters are declared there, with their keys

            TwinParams.check_config(self.twin)
        if self.backend == "franka":
            self.franka.check()


@dataclass
class SweepConfig:
    name: str = "none"
    # After a multirun: real evaluation of the selected seeds, replay and metrics for every run, then
    # the report (pipeline.callbacks.StudyCallback).
    finish: bool = False
    finish_stages: list[str] = field(default_factory=lambda: ["eval_real", "replay", "metrics"])
    report: bool = False


@dataclass
class TuneTaskConfig:
    """One task's search: the spaces a trial trains, its budget, and the search space (Optuna
    sweeper syntax, e.g. `task.ppo.lr: tag(log, interval(1e-4, 1e-3))`)."""

    spaces: list[str] = field(default_factory=list)
    frames: int = 0
    params: dict[str, str] = field(default_factory=dict)


@dataclass
class TuneConfig:
    """+sweep=tune: each Optuna trial trains these spaces at this budget (pipeline/tune.py); by
    default those of tune.tasks.<task>."""

    history: str | None = None  # JSON lines of finished trials, from which a later sweep goes on
    spaces: list[str] = field(default_factory=list)
    frames: int = 0
    tasks: dict[str, TuneTaskConfig] = field(default_factory=dict)

    def check(self) -> None:
        names = SPACES.names()
        unknown = [s for s in self.spaces if s not in names]
        _require(
            len(self.spaces) >= 1 and not unknown,
            f"tune.spaces={list(self.spaces)} must name at least one action space (unknown: {unknown}); "
            f"valid: {', '.join(names)}",
        )
        _require(self.frames >= 1, f"tune.frames={self.frames} must be >= 1 (each trial's budget per space)")


@dataclass
class TrackingConfig:
    enabled: bool = MISSING
    uri: str = MISSING
    experiment: str = MISSING


@dataclass
class PathsConfig:
    root: str = MISSING
    run_dir: str = MISSING


@dataclass
class ReportConfig:
    out_dir: str = MISSING  # the report's folder
    robustness_glob: str = MISSING  # the velocity-limit sweep's run roots (a glob)


@dataclass
class Config:
    task: TaskConfig = field(default_factory=TaskConfig)
    #: The chosen base space's Params (an ActionSpaceConfig subclass), built by `validate`.
    action_space: Any = None
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    dr: DRConfig = field(default_factory=DRConfig)
    real: RealConfig = field(default_factory=RealConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    seed: int = MISSING
    stages: list[str] = MISSING
    sweep: SweepConfig = field(default_factory=SweepConfig)
    tune: TuneConfig = field(default_factory=TuneConfig)
    report: ReportConfig = field(default_factory=ReportConfig)

    def check(self) -> None:
        """Every section's own check, then the checks that span sections."""
        self.action_space.check()
        for section in (self.controller, self.task, self.sim, self.dr, self.train, self.eval, self.real):
            section.check()
        if self.sweep.name == "tune":
            self.tune.check()
        _require(
            self.real.backend != "franka" or self.task.name == "reach",
            f"real=franka runs task=reach only, not task={self.task.name!r}: push needs the box's pose, which the robot "
            "does not measure (record push with your own tracker and bring it in with real=log)",
        )
        stages = list(self.stages) + list(self.sweep.finish_stages)
        _require(
            self.real.backend == "twin" or "gap" not in stages,
            f"the gap stage varies the twin's factors and needs real.backend=twin, not {self.real.backend!r}",
        )
        bad = [stage for stage in stages if stage not in STAGES]
        _require(not bad, f"stages={list(self.stages)} holds unknown stages {bad}; valid: {', '.join(STAGES)}")


def validate(cfg: DictConfig) -> Config:
    """Merge the composed config into the schema and check every range; raises ConfigError."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(Config), cfg)
        typed: Config = OmegaConf.to_object(merged)
        space = OmegaConf.to_container(merged.action_space, resolve=True) if merged.action_space is not None else None
    except OmegaConfBaseException as error:
        raise ConfigError(f"invalid config: {_describe(error)}") from error
    typed.action_space = action_space_config(space)
    typed.check()
    return typed


def action_space_config(node) -> ActionSpaceConfig:
    """The action_space section as its base space's Params; an unknown base or key fails naming it."""
    _require(node is not None, "action_space is missing; choose one with action_space=NAME")
    base = node.get("base")
    _one_of("action_space.base", base, tuple(SPACES.bases))
    _one_of("action_space.integrator", node.get("integrator", "none"), tuple(INTEGRATORS))
    schema = SPACES.schema(base)
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), node)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        key = f"action_space.{error.full_key}" if error.full_key else "action_space"
        if "not in" in str(error.msg):
            raise ConfigError(unknown_key_message(key, base)) from error
        raise ConfigError(f"invalid config: {_describe(error, key, schema)}") from error


def _describe(error: OmegaConfBaseException, key: str | None = None, section=None) -> str:
    """OmegaConf's error as one line naming the key, the bad value and the type the schema wants."""
    key = key or str(error.full_key or "")
    if "not in" in str(error.msg) and key:  # an unknown key
        return unknown_key_message(key)
    wanted, base = schema_type(key, section), key.split("[")[0]
    value = f"={error.value!r}" if getattr(error, "value", None) is not None else ""
    need = (
        ""
        if not wanted
        else f" must be {wanted}"
        if base == key
        else f" is not valid in {base}, which must be {wanted}"
    )
    return f"{key}{value}{need} ({one_line(str(error.msg).splitlines()[0])})"


def _section_fields(path: str, root=None) -> dict[str, dataclasses.Field] | None:
    """The schema's fields under `path` ('' for the top level); None for a free-form section."""
    node = root or Config
    for part in [p for p in path.split(".") if p]:
        fields = {f.name: f for f in dataclasses.fields(node)}
        factory = fields[part].default_factory if part in fields else None
        if not dataclasses.is_dataclass(factory):
            return None
        node = factory
    return {f.name: f for f in dataclasses.fields(node)}


def schema_keys(path: str, base: str | None = None) -> list[str] | None:
    """The keys the schema allows under `path` (action_space: those of base space `base`, or the
    common ones); None where any key may go."""
    if path == "action_space":
        return [f.name for f in dataclasses.fields(SPACES.schema(base) if base in SPACES.bases else ActionSpaceConfig)]
    fields = _section_fields(path)
    return None if fields is None else list(fields)


def unknown_key_message(full_key: str, base: str | None = None) -> str:
    """`full_key` is not in the schema: say so, with the keys its section has (for action_space
    without a known base, the keys by kind of space)."""
    parent, _, _ = full_key.rpartition(".")
    text = f"{full_key} is not a config key"
    if parent == "action_space" and base not in SPACES.bases:
        common = [f.name for f in dataclasses.fields(ActionSpaceConfig)]
        own = {
            b: [f.name for f in dataclasses.fields(cls.Params) if f.name not in common]
            for b, cls in SPACES.bases.items()
        }
        kinds = "; ".join(f"{b}: {', '.join(k) or '-'}" for b, k in own.items())
        return f"{text}; keys of every action space: name, base, integrator; of the delta spaces: c; of each base space: {kinds}"
    keys = schema_keys(parent, base)
    where = f"keys of {parent}" if parent else "top-level keys"
    if parent == "action_space":
        where = f"keys of action_space ({base})"
    return f"{text}; {where}: {', '.join(keys)}" if keys else text


def schema_type(full_key: str, section=None) -> str | None:
    """The schema's type of a key as written here (e.g. 'list[float]'); list indices are dropped."""
    parts = [p for p in re.sub(r"\[\d+\]", "", full_key).split(".") if p]
    if section is not None:  # the key lies in `section`, the dataclass of its first part
        parts, root = parts[1:], section
    else:
        root = Config
    if not parts:
        return None
    fields = _section_fields(".".join(parts[:-1]), root)
    if fields is None or parts[-1] not in fields:
        return None
    return re.sub(r"Optional\[(.*)\]", r"\1 or null", str(fields[parts[-1]].type))
