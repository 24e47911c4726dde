"""Every action space holds the robot still when asked to: 10 s at 120 Hz (the training simulation) and at
1 kHz (the real robot's rate), end effector within 1 cm and every joint within 0.02 rad of q_def.

The hold action: a = 0 for jv, cv, jt and the delta spaces; a = s^-1(q_def) for jp; a = s^-1 of the default
end-effector pose for cp.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.compose import load_config
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_action_space, make_impedance, make_sim_env, make_task
from pipeline.envs.sim import SimBackend
from pipeline.envs.vec_env import PandaVecEnv
from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.limits import Q_DEFAULT
from pipeline.robot.model import JointDynamics, load_scene

pytestmark = pytest.mark.integration

POLICY_HZ = 60
SECONDS = 10
EE_TOLERANCE = 0.01  # m
JOINT_TOLERANCE = 0.02  # rad


class KiloHertzBackend(SimBackend):
    """The simulation at 1 kHz under a 60 Hz policy: 1000/60 is not an integer, so policy step k runs
    floor(1000 (k+1) / 60) - floor(1000 k / 60) ticks (16 or 17), which keeps 60 Hz exactly on average."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.policy_steps = 0
        self.total_ticks = 0

    def step(self, command, n_ticks=None):
        k = self.policy_steps
        n_ticks = (1000 * (k + 1)) // POLICY_HZ - (1000 * k) // POLICY_HZ
        self.policy_steps += 1
        self.total_ticks += n_ticks
        return super().step(command, n_ticks)


def _kilohertz_env(cfg) -> PandaVecEnv:
    s = cfg.sim
    model = load_scene(cfg.task.name, 0.001, JointDynamics(s.armature, s.joint_damping))
    action_space = make_action_space(cfg)
    backend = KiloHertzBackend(
        model, 1, make_impedance(cfg, action_space), 17, n_threads=1, max_joint_speed=s.max_joint_speed
    )
    return PandaVecEnv(make_task(cfg), action_space, backend, PandaKinematics(model), cfg.task.episode_steps, seed=0)


def _hold_action(env: PandaVecEnv) -> np.ndarray:
    return env.action_space.hold_action(env.fb)  # s^-1 of the pose at q_def for jp and cp, else 0


@pytest.mark.parametrize("rate", ["120Hz", "1kHz"])
@pytest.mark.parametrize("name", ACTION_SPACE_NAMES)
def test_the_hold_action_keeps_the_robot_still(name, rate):
    cfg = load_config([f"action_space={name}", "task=reach", "task.init_noise=0"])
    env = make_sim_env(cfg, 1, seed=0) if rate == "120Hz" else _kilohertz_env(cfg)
    try:
        env.reset()
        np.testing.assert_allclose(env.fb.q[0], Q_DEFAULT, atol=1e-12)
        ee_default = env.fb.ee.position.copy()
        a = _hold_action(env)
        assert np.all(np.abs(a) <= 1.0 + 1e-12)
        worst_ee = worst_joint = 0.0
        for _ in range(SECONDS * POLICY_HZ):
            result = env.step(a)
            assert not result.unstable.any()
            worst_ee = max(worst_ee, float(np.linalg.norm(env.fb.ee.position - ee_default)))
            worst_joint = max(worst_joint, float(np.abs(env.fb.q - Q_DEFAULT).max()))
        assert worst_ee < EE_TOLERANCE, f"{name} at {rate}: end effector moved {worst_ee:.4f} m"
        assert worst_joint < JOINT_TOLERANCE, f"{name} at {rate}: a joint moved {worst_joint:.4f} rad"
        if rate == "1kHz":
            assert env.backend.total_ticks == SECONDS * 1000  # 10 s of physics at 1 kHz, exactly
            assert env.backend.dt == 0.001
        else:
            assert env.backend.ticks_per_step == 2 and env.backend.dt == pytest.approx(1 / 120)
    finally:
        env.close()


@pytest.mark.parametrize("name", ["jv", "mi_delta_jp", "cp"])
def test_a_wrong_action_is_not_held(name):
    """The check above can fail: an action off the hold action by 0.05 moves the robot out of tolerance."""
    cfg = load_config([f"action_space={name}", "task=reach", "task.init_noise=0"])
    env = make_sim_env(cfg, 1, seed=0)
    try:
        env.reset()
        a = _hold_action(env) + 0.05
        ee_default = env.fb.ee.position.copy()
        for _ in range(2 * POLICY_HZ):
            env.step(a)
        moved = max(np.linalg.norm(env.fb.ee.position - ee_default), np.abs(env.fb.q - Q_DEFAULT).max())
        assert moved > EE_TOLERANCE
    finally:
        env.close()
