"""Structured configs: the schema every composed config is validated against before any work starts.

The YAML files under conf/ hold the values; these dataclasses say which keys exist, their types and
their valid ranges. `validate(cfg)` turns a composed DictConfig into a checked `Config` object or
raises ConfigError naming the bad value and what would be valid.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from pipeline.control.action_spaces import ACTION_SPACE_NAMES, BASE_SPACES, INTEGRATORS
from pipeline.errors import UserError, one_line, schema_type, unknown_key_message

TASK_NAMES = ("reach", "push")
STAGES = ("train", "eval_sim", "eval_real", "replay", "gap", "metrics")
REAL_BACKENDS = ("twin", "log", "franka")
FRANKA_REALTIME = ("enforce", "ignore")
PRECISIONS = ("auto", "fp32", "bf16")


class ConfigError(UserError):
    label = "config error"


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def _positive_list(name: str, values, length: int | None = None, allow_zero: bool = False) -> None:
    values = list(values)
    if length is not None:
        _require(len(values) == length, f"{name} must have {length} values, got {len(values)}: {values}")
    bad = [v for v in values if (v < 0 if allow_zero else v <= 0)]
    _require(not bad, f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {values} (bad: {bad})")


@dataclass
class ActionSpaceConfig:
    name: str = MISSING
    base: str = MISSING
    integrator: str = MISSING
    c: float = MISSING  # delta spaces: step bound in units of the bound of dv/dt (see control/action_spaces.py)
    velocity_fraction: float = MISSING  # velocity limit of jv/cv/cp as a fraction of Franka's
    torque_fraction: float = MISSING  # jt: torque range as a fraction of Franka's
    position_min: list[float] = MISSING  # cp: workspace box of the position target, m
    position_max: list[float] = MISSING
    pose_gain: float = MISSING  # cp: K_p of dx_d = K_p (x_d - x), 1/s


@dataclass
class ControllerConfig:
    stiffness: list[float] = MISSING  # K, Nm/rad per joint
    damping: list[float] = MISSING  # D, Nms/rad per joint
    nullspace_gain: float = MISSING  # k_n of the IK null-space pull, 1/s
    ik_damping: float = MISSING  # damping of the pseudo-inverse


@dataclass
class SimConfig:
    physics_hz: float = MISSING
    policy_hz: float = MISSING
    armature: float = MISSING
    joint_damping: float = MISSING
    n_threads: int = MISSING
    max_joint_speed: float = MISSING  # rad/s beyond which a world counts as unstable and is reset


@dataclass
class RewardConfig:
    distance: float = MISSING
    length_scale: float = MISSING
    exact: float = MISSING
    exact_epsilon: float = MISSING
    velocity: float = MISSING
    smoothness: float = MISSING
    neutral: float = MISSING
    limit: float = MISSING
    push: float = 0.0
    collision: float = 0.0
    collision_height: float = 0.02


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


@dataclass
class TaskConfig:
    name: str = MISSING
    episode_steps: int = MISSING
    success_epsilon: float = MISSING
    init_noise: float = MISSING
    goal_low: list[float] = MISSING
    goal_high: list[float] = MISSING
    eval_grid: list[int] = MISSING  # reach: goals per axis of the evaluation grid
    object_low: list[float] = field(default_factory=list)  # push: object start area (x, y)
    object_high: list[float] = field(default_factory=list)
    object_half_size: float = 0.0
    min_goal_distance: float = 0.0
    max_eval_distance: float = 0.0  # push evaluation: reset the object when it leaves the area by more than this
    frames: int = MISSING  # the task's default training budget (train.frames)
    network: list[int] = MISSING
    torque_extra_layers: list[int] = MISSING  # appended for jt, as the paper does
    rewards: RewardConfig = field(default_factory=RewardConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)


@dataclass
class DRConfig:
    enabled: bool = MISSING
    friction: list[float] = MISSING
    mass: list[float] = MISSING


@dataclass
class TrainConfig:
    frames: int = MISSING
    checkpoint_every: int = MISSING  # PPO iterations between checkpoints
    eval_every: int = MISSING  # PPO iterations between evaluations on the reach goal grid (sr_grid)
    torch_threads: int = MISSING
    progress: str = MISSING  # auto | bar | log | none
    precision: str = "auto"  # PPO updates: auto (bf16 where the CPU has AMX or AVX512-BF16) | fp32 | bf16


@dataclass
class EvalConfig:
    episodes: int = MISSING
    n_envs: int = MISSING
    video: bool = MISSING
    video_episodes: int = MISSING
    video_fps: int = MISSING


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


@dataclass
class RealConfig:
    backend: str = MISSING
    log_path: Optional[str] = None
    # The paper's protocol: of the seeds `select_seeds` of a (task, action space), only the best
    # `select_top_k` by final training reward go to the real robot. null: every seed goes.
    select_top_k: Optional[int] = None
    select_seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    # The gap stage runs for the best `gap_top_k` of the seeds that go to the robot (null: all of them).
    gap_top_k: Optional[int] = None
    twin: dict[str, Any] = field(default_factory=dict)
    franka: FrankaConfig = field(default_factory=FrankaConfig)


@dataclass
class SweepConfig:
    name: str = "none"
    # After a multirun: real evaluation of the selected seeds, replay and metrics for every run, then
    # the report (pipeline.callbacks.StudyCallback).
    finish: bool = False
    finish_stages: list[str] = field(default_factory=lambda: ["eval_real", "replay", "metrics"])
    report: bool = False


@dataclass
class TuneConfig:
    """+sweep=tune: each Optuna trial trains these spaces at this budget; the objective is their mean
    simulated success (pipeline/tune.py)."""

    spaces: list[str] = field(default_factory=list)
    frames: int = 0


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
class Config:
    task: TaskConfig = field(default_factory=TaskConfig)
    action_space: ActionSpaceConfig = field(default_factory=ActionSpaceConfig)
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
    report: dict[str, Any] = field(default_factory=dict)


def _check(cfg: Config) -> None:
    a, t, c, s, p = cfg.action_space, cfg.task, cfg.controller, cfg.sim, cfg.task.ppo
    _require(a.name in ACTION_SPACE_NAMES, f"action_space.name={a.name!r} is unknown; valid: {', '.join(ACTION_SPACE_NAMES)}")
    _require(a.base in BASE_SPACES, f"action_space.base={a.base!r} is unknown; valid: {', '.join(BASE_SPACES)}")
    _require(a.integrator in INTEGRATORS, f"action_space.integrator={a.integrator!r} is unknown; valid: {', '.join(INTEGRATORS)}")
    prefix = INTEGRATORS[a.integrator].prefix
    _require(a.name == prefix + a.base, f"action_space.name={a.name!r} does not match base={a.base!r} with integrator={a.integrator!r} (that is {prefix + a.base!r})")
    _require(a.c > 0, f"action_space.c={a.c} must be > 0")
    _require(0 < a.velocity_fraction <= 1, f"action_space.velocity_fraction={a.velocity_fraction} must be in (0, 1]")
    _require(0 < a.torque_fraction <= 1, f"action_space.torque_fraction={a.torque_fraction} must be in (0, 1]")
    _require(a.pose_gain > 0, f"action_space.pose_gain={a.pose_gain} must be > 0")
    _require(len(a.position_min) == 3 and len(a.position_max) == 3 and all(lo < hi for lo, hi in zip(a.position_min, a.position_max)),
             f"action_space.position_min={list(a.position_min)} and position_max={list(a.position_max)} must be 3 values each with min < max")
    _positive_list("controller.stiffness", c.stiffness, 7, allow_zero=True)
    _positive_list("controller.damping", c.damping, 7, allow_zero=True)
    _require(c.nullspace_gain >= 0, f"controller.nullspace_gain={c.nullspace_gain} must be >= 0")
    _require(c.ik_damping > 0, f"controller.ik_damping={c.ik_damping} must be > 0")
    _require(t.name in TASK_NAMES, f"task.name={t.name!r} is unknown; valid: {', '.join(TASK_NAMES)}")
    ratio = s.physics_hz / s.policy_hz
    _require(s.policy_hz > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
             f"sim.physics_hz={s.physics_hz} must be a positive integer multiple of sim.policy_hz={s.policy_hz}")
    _require(s.armature >= 0 and s.joint_damping >= 0, f"sim.armature={s.armature} and sim.joint_damping={s.joint_damping} must be >= 0")
    _require(s.n_threads >= 1, f"sim.n_threads={s.n_threads} must be >= 1")
    _require(t.episode_steps >= 1, f"task.episode_steps={t.episode_steps} must be >= 1")
    _require(t.success_epsilon > 0, f"task.success_epsilon={t.success_epsilon} must be > 0")
    _require(t.rewards.length_scale > 0, f"task.rewards.length_scale={t.rewards.length_scale} must be > 0 (1.0 is the paper's literal formula)")
    _require(len(t.goal_low) == 3 and len(t.goal_high) == 3 and all(lo <= hi for lo, hi in zip(t.goal_low, t.goal_high)),
             f"task.goal_low={list(t.goal_low)} and goal_high={list(t.goal_high)} must be 3 values each with low <= high")
    _positive_list("task.network", t.network)
    _positive_list("task.eval_grid", t.eval_grid, 3)
    for name in ("n_envs", "steps_per_env", "epochs", "minibatches"):
        _require(getattr(p, name) >= 1, f"task.ppo.{name}={getattr(p, name)} must be >= 1")
    _require((p.n_envs * p.steps_per_env) % p.minibatches == 0,
             f"task.ppo.minibatches={p.minibatches} must divide n_envs * steps_per_env = {p.n_envs * p.steps_per_env}")
    _require(p.lr > 0 and 0 < p.gamma <= 1 and 0 <= p.gae_lambda <= 1 and p.clip_epsilon > 0,
             f"task.ppo: lr={p.lr} must be > 0, gamma={p.gamma} in (0, 1], gae_lambda={p.gae_lambda} in [0, 1], clip_epsilon={p.clip_epsilon} > 0")
    if cfg.dr.enabled:
        for name in ("friction", "mass"):
            r = list(getattr(cfg.dr, name))
            _require(len(r) == 2 and 0 < r[0] <= r[1], f"dr.{name}={r} must be [low, high] with 0 < low <= high")
    _require(cfg.train.frames >= 1, f"train.frames={cfg.train.frames} must be >= 1")
    _require(cfg.train.checkpoint_every >= 1, f"train.checkpoint_every={cfg.train.checkpoint_every} must be >= 1")
    _require(cfg.train.eval_every >= 1, f"train.eval_every={cfg.train.eval_every} must be >= 1 (PPO iterations between grid evaluations)")
    _require(cfg.train.torch_threads >= 1, f"train.torch_threads={cfg.train.torch_threads} must be >= 1")
    _require(cfg.train.progress in ("auto", "bar", "log", "none"), f"train.progress={cfg.train.progress!r} is unknown; valid: auto, bar, log, none")
    _require(cfg.train.precision in PRECISIONS, f"train.precision={cfg.train.precision!r} is unknown; valid: {', '.join(PRECISIONS)}")
    _require(cfg.eval.episodes >= 1 and cfg.eval.n_envs >= 1, f"eval.episodes={cfg.eval.episodes} and eval.n_envs={cfg.eval.n_envs} must be >= 1")
    _require(cfg.real.backend in REAL_BACKENDS, f"real.backend={cfg.real.backend!r} is unknown; valid: {', '.join(REAL_BACKENDS)}")
    # conf/real/log.yaml marks log_path mandatory (???), but merging into the schema's default (None) drops that.
    _require(cfg.real.backend != "log" or bool(cfg.real.log_path),
             f"real.log_path={cfg.real.log_path!r} must name a trajectory Parquet file when real.backend='log'")
    k = cfg.real.select_top_k
    _require(k is None or 1 <= k <= len(cfg.real.select_seeds),
             f"real.select_top_k={k} must be null or between 1 and the number of real.select_seeds ({len(cfg.real.select_seeds)})")
    g = cfg.real.gap_top_k
    _require(g is None or 1 <= g <= (k or len(cfg.real.select_seeds)),
             f"real.gap_top_k={g} must be null or between 1 and the number of seeds that go to the robot ({k or len(cfg.real.select_seeds)})")
    if cfg.real.backend == "twin":
        seeds = cfg.real.twin.get("seeds")
        _require(isinstance(seeds, list) and len(seeds) >= 1 and all(isinstance(s, int) for s in seeds) and len(set(seeds)) == len(seeds),
                 f"real.twin.seeds={seeds} must be a non-empty list of distinct integers (one twin draw each), e.g. [1234]")
    if cfg.real.backend == "franka":
        _check_franka(cfg)
    _require(cfg.real.backend == "twin" or "gap" not in list(cfg.stages) + list(cfg.sweep.finish_stages),
             f"the gap stage varies the twin's factors and needs real.backend=twin, not {cfg.real.backend!r}")
    if cfg.sweep.name == "tune":
        unknown = [s for s in cfg.tune.spaces if s not in ACTION_SPACE_NAMES]
        _require(len(cfg.tune.spaces) >= 1 and not unknown,
                 f"tune.spaces={list(cfg.tune.spaces)} must name at least one action space (unknown: {unknown}); valid: {', '.join(ACTION_SPACE_NAMES)}")
        _require(cfg.tune.frames >= 1, f"tune.frames={cfg.tune.frames} must be >= 1 (each trial's budget per space)")
    bad = [stage for stage in list(cfg.stages) + list(cfg.sweep.finish_stages) if stage not in STAGES]
    _require(not bad, f"stages={list(cfg.stages)} holds unknown stages {bad}; valid: {', '.join(STAGES)}")


def _check_franka(cfg: Config) -> None:
    f = cfg.real.franka
    _require(bool(f.host), f"real.franka.host={f.host!r} must name the robot's FCI address (its control box's IP), e.g. real.franka.host=172.16.0.2")
    _require(cfg.task.name == "reach", f"real=franka runs task=reach only, not task={cfg.task.name!r}: push needs the box's pose, "
             f"which the robot does not measure (record push with your own tracker and bring it in with real=log)")
    _require(f.realtime in FRANKA_REALTIME, f"real.franka.realtime={f.realtime!r} is unknown; valid: {', '.join(FRANKA_REALTIME)}")
    _require(0 < f.start_speed <= 1, f"real.franka.start_speed={f.start_speed} must be in (0, 1] (a fraction of Franka's limits)")
    _require(0 <= f.joint_margin < 0.5, f"real.franka.joint_margin={f.joint_margin} must be in [0, 0.5) rad")
    _require(len(f.workspace_min) == 3 and len(f.workspace_max) == 3 and all(lo < hi for lo, hi in zip(f.workspace_min, f.workspace_max)),
             f"real.franka.workspace_min={list(f.workspace_min)} and workspace_max={list(f.workspace_max)} must be 3 values each with min < max")
    _require(f.collision_torque > 0 and f.collision_force > 0,
             f"real.franka.collision_torque={f.collision_torque} and collision_force={f.collision_force} must be > 0")
    _require(f.connection_timeout_s > 0, f"real.franka.connection_timeout_s={f.connection_timeout_s} must be > 0")
    keys = {"enabled", "low_pass", "rate_limit", "cutoff_hz", "margin"}
    _require(set(f.safety) <= keys, f"real.franka.safety has unknown keys {sorted(set(f.safety) - keys)}; valid: {', '.join(sorted(keys))}")
    _require(f.constraint_hz is None or f.constraint_hz > 0, f"real.franka.constraint_hz={f.constraint_hz} must be null or > 0")


def validate(cfg: DictConfig) -> Config:
    """Merge the composed config into the schema and check every range; raises ConfigError."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(Config), cfg)
        typed: Config = OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        raise ConfigError(f"invalid config: {_describe(error)}") from error
    _check(typed)
    return typed


def _describe(error: OmegaConfBaseException) -> str:
    """OmegaConf's error as one line naming the key, the bad value and the type the schema wants."""
    key = str(error.full_key or "")
    if "not in" in str(error.msg) and key:  # an unknown key
        return unknown_key_message(key)
    wanted, base = schema_type(key), key.split("[")[0]
    value = f"={error.value!r}" if getattr(error, "value", None) is not None else ""
    need = "" if not wanted else f" must be {wanted}" if base == key else f" is not valid in {base}, which must be {wanted}"
    return f"{key}{value}{need} ({one_line(str(error.msg).splitlines()[0])})"
