"""Build action spaces, tasks and environments from a validated `Config`."""

from __future__ import annotations

import mujoco
import numpy as np

from pipeline.config import Config
from pipeline.control.action_spaces import SPACES, ActionSpace
from pipeline.control.jic import JointImpedance
from pipeline.control.safety import SafetyLayer
from pipeline.envs.sim import SimBackend
from pipeline.envs.tasks import Push, Reach, Task
from pipeline.envs.vec_env import ObjectRandomization, PandaVecEnv
from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.model import JointDynamics, load_scene


def make_action_space(cfg: Config) -> ActionSpace:
    """The configured action space, built by its registered base space."""
    return SPACES.build(cfg.action_space, cfg.controller, 1.0 / cfg.sim.policy_hz)


def make_task(cfg: Config) -> Task:
    t = cfg.task
    common = dict(
        rewards_=t.rewards,
        success_epsilon=t.success_epsilon,
        goal_low=t.goal_low,
        goal_high=t.goal_high,
        init_noise=t.init_noise,
    )
    if t.name == "reach":
        return Reach(**common)
    return Push(
        **common,
        object_low=t.object_low,
        object_high=t.object_high,
        object_half_size=t.object_half_size,
        min_goal_distance=t.min_goal_distance,
        area_margin=t.max_eval_distance,
    )


def make_impedance(cfg: Config, action_space: ActionSpace) -> JointImpedance:
    if action_space.mode == "torque":  # JT: no joint feedback loop, only the torque (and gravity)
        return JointImpedance(np.zeros(7), np.zeros(7))
    return JointImpedance(np.asarray(cfg.controller.stiffness), np.asarray(cfg.controller.damping))


def robot_safety(cfg: Config) -> dict:
    """The safety layer's keys (enabled, low_pass, rate_limit, cutoff_hz, margin) of the robot that
    eval_real drives: the twin's real.twin.safety, else a Franka's (the paper's, with real.franka.safety's)."""
    if cfg.real.backend == "twin":
        return dict(cfg.real.twin["safety"])
    from pipeline.real.franka import FRANKA_SAFETY

    return {**FRANKA_SAFETY, **dict(cfg.real.franka.safety)}


def make_training_safety(cfg: Config, action_space: ActionSpace) -> SafetyLayer | None:
    """sim.safety: the robot's safety layer on the training simulation's targets at its controller rate,
    or None (off, as the paper trained, and always for torque control, which the layer never touches)."""
    if not cfg.sim.safety:
        return None
    layer = SafetyLayer.from_keys(robot_safety(cfg), 1.0 / cfg.sim.physics_hz, action_space.mode == "torque")
    return layer if layer.enabled else None


def _object_randomization(cfg: Config, model: mujoco.MjModel) -> ObjectRandomization | None:
    if cfg.task.name != "push" or not cfg.dr.enabled:
        return None
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    return ObjectRandomization(tuple(cfg.dr.friction), tuple(cfg.dr.mass), geom, body)


def make_sim_env(
    cfg: Config,
    n_worlds: int,
    seed: int,
    track_constraints: bool = False,
    stagger_episodes: bool = False,
) -> PandaVecEnv:
    """The training simulation for cfg's task and action space, N worlds."""
    s = cfg.sim
    model = load_scene(cfg.task.name, 1.0 / s.physics_hz, JointDynamics(s.armature, s.joint_damping))
    action_space = make_action_space(cfg)
    randomization = _object_randomization(cfg, model)
    backend = SimBackend(
        model,
        n_worlds,
        make_impedance(cfg, action_space),
        round(s.physics_hz / s.policy_hz),
        n_threads=s.n_threads,
        max_joint_speed=s.max_joint_speed,
        safety=make_training_safety(cfg, action_space),
    )
    return PandaVecEnv(
        make_task(cfg),
        action_space,
        backend,
        PandaKinematics(model),
        cfg.task.episode_steps,
        seed,
        randomization=randomization,
        track_constraints=track_constraints,
        stagger_episodes=stagger_episodes,
    )


def make_twin_env(
    cfg: Config, n_worlds: int, seed: int, track_constraints: bool = True, n_threads: int | None = None, params=None
) -> PandaVecEnv:
    """The twin ("real" robot) for cfg's task and action space, N worlds; `params` (a TwinParams) in
    place of cfg's first draw (another draw, a variant of the gap budget)."""
    from pipeline.real.twin import TwinBackend, TwinParams

    params = TwinParams.from_config(dict(cfg.real.twin)) if params is None else params
    action_space = make_action_space(cfg)
    backend = TwinBackend(
        cfg.task.name,
        n_worlds,
        make_impedance(cfg, action_space),
        cfg.sim.policy_hz,
        params,
        JointDynamics(cfg.sim.armature, cfg.sim.joint_damping),
        torque_mode=action_space.mode == "torque",
        n_threads=cfg.sim.n_threads if n_threads is None else n_threads,
        noise_seed=seed,
        max_joint_speed=cfg.sim.max_joint_speed,
    )
    return PandaVecEnv(
        make_task(cfg),
        action_space,
        backend,
        PandaKinematics(backend.model),
        cfg.task.episode_steps,
        seed,
        track_constraints=track_constraints,
    )
