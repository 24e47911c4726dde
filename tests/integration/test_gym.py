"""The Gymnasium environments (pipeline/gym): Gymnasium's env checker on all 26 (task, space) pairs,
the pipeline's own steps bit for bit, episode ends as the TorchRL env has them, the batched VectorEnv's
autoreset modes, the options, the twin, and Stable-Baselines3 PPO training through them."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import pipeline.gym
from pipeline.compose import load_config
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_sim_env
from pipeline.gym import PandaEnv, PandaVectorEnv
from pipeline.robot.limits import CONSTRAINTS, N_JOINTS

pytestmark = pytest.mark.integration

TASKS = ("reach", "push")
COMBINATIONS = [(task, space) for task in TASKS for space in ACTION_SPACE_NAMES]
IDS = [f"{task}-{space}" for task, space in COMBINATIONS]


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    """MuJoCo writes its instability warnings to MUJOCO_LOG.TXT in the working directory: keep them out of the repo."""
    monkeypatch.chdir(tmp_path)


def _id(task: str, twin: bool = False) -> str:
    return f"ActionSpaceStudy/Panda{task.capitalize()}{'-Twin' if twin else ''}-v0"


@pytest.mark.parametrize("task,space", COMBINATIONS, ids=IDS)
def test_gymnasium_env_checker_passes(task, space):
    env = gym.make(_id(task), action_space=space)
    try:
        assert isinstance(env.unwrapped, PandaEnv) and env.unwrapped.config.action_space.name == space
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the checker's warnings count as failures too
            check_env(env.unwrapped, skip_render_check=True)
        assert env.observation_space.shape == (env.unwrapped.vec.task.obs_dim,)
        assert env.action_space.shape == (env.unwrapped.vec.action_space.dim,)
    finally:
        env.close()


def test_the_ids_register_on_import_and_by_module_prefix():
    assert set(pipeline.gym.ENV_IDS) <= set(gym.registry)
    env = gym.make("pipeline.gym:ActionSpaceStudy/PandaPush-v0", action_space="mi_delta_cv")
    assert env.unwrapped.config.task.name == "push" and env.unwrapped.config.action_space.name == "mi_delta_cv"
    env.close()


@pytest.mark.parametrize(
    "task,space", [("reach", "jv"), ("reach", "cp"), ("push", "mi_delta_jv"), ("push", "jt"), ("reach", "oi_delta_cv")]
)
def test_steps_are_the_pipelines_bit_for_bit(task, space):
    """The single env (its fast paths included) against the pipeline's batched env with one world: the
    same observations, rewards, success, constraint flags and episode ends over several episodes."""
    overrides = ["task.episode_steps=25"]
    env = PandaEnv(task, space, seed=3, overrides=overrides)
    reference = make_sim_env(
        load_config([f"task={task}", f"action_space={space}", "seed=3", *overrides]), 1, 3, track_constraints=True
    )
    try:
        rng = np.random.default_rng(0)
        obs, _ = env.reset(seed=11)
        reference.seed(11)
        np.testing.assert_array_equal(obs, reference.reset()[0].astype(np.float32))
        ends = 0
        for t in range(80):
            a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            if t % 4 == 0:
                a = np.sign(a)  # bang-bang steps violate constraints
            obs, reward, terminated, truncated, info = env.step(a)
            expected = reference.step(a.astype(np.float64)[None])
            np.testing.assert_array_equal(obs, expected.obs[0].astype(np.float32))
            assert reward == expected.reward[0] and info["success"] == expected.success[0]
            for name in CONSTRAINTS:
                assert info[f"viol_{name}"] == expected.record["viol"][name][0], name
            assert info["violation"] == any(expected.record["viol"][name][0] for name in CONSTRAINTS)
            assert info["distance"] == reference.task.task_distance(reference._world(reference.fb))[0]
            assert sum(info[f"reward_{k}"] for k in reference.task.reward_names) == pytest.approx(reward, abs=1e-12)
            assert (terminated or truncated) == expected.done[0]
            if terminated or truncated:
                ends += 1
                obs, _ = env.reset()
                np.testing.assert_array_equal(obs, reference.reset()[0].astype(np.float32))
        assert ends == 3
    finally:
        env.close(), reference.close()


def test_a_box_lost_off_the_table_terminates_and_the_time_limit_truncates():
    env = PandaEnv("push", "jv", overrides=["task.episode_steps=4"])
    try:
        env.reset(seed=0)
        zero = np.zeros(N_JOINTS, np.float32)
        for _ in range(3):
            assert env.step(zero)[2:4] == (False, False)
        _, _, terminated, truncated, info = env.step(zero)
        assert (terminated, truncated) == (False, True) and not info["object_lost"]
        env.reset(seed=0)
        env.vec.backend.qpos[0, N_JOINTS : N_JOINTS + 3] = [2.0, 0.0, 0.02]  # beyond the table's edge
        _, _, terminated, truncated, info = env.step(zero)
        assert (terminated, truncated) == (True, False) and info["object_lost"] and not info["success"]
    finally:
        env.close()


def test_a_world_that_blows_up_truncates_with_a_finite_observation():
    env = PandaEnv("reach", "jv")
    try:
        env.reset(seed=0)
        env.vec.backend.qvel[0, :N_JOINTS] = 1e4
        obs, reward, terminated, truncated, info = env.step(np.zeros(N_JOINTS, np.float32))
        assert (terminated, truncated) == (False, True) and info["unstable"] and reward == 0.0
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_options_reach_the_pipeline_config():
    env = gym.make(
        _id("push"),
        action_space="oi_delta_jv",
        dr=False,
        seed=4,
        overrides=["task.episode_steps=7", "action_space.velocity_fraction=0.3"],
    )
    try:
        cfg = env.unwrapped.config
        assert (cfg.dr.enabled, cfg.seed, cfg.task.episode_steps, cfg.action_space.velocity_fraction) == (
            False,
            4,
            7,
            0.3,
        )
        assert env.unwrapped.vec.randomization is None
        env.reset()
        steps = 1
        while not any(env.step(env.action_space.sample())[2:4]):
            steps += 1
        assert steps == 7
    finally:
        env.close()
    # The config's seed fixes the first episode; reset(seed=...) reseeds.
    starts = []
    for seed in (4, 4, 5):
        env = PandaEnv("reach", "jv", seed=seed)
        starts.append(env.reset()[0])
        env.close()
    assert np.array_equal(starts[0], starts[1]) and not np.array_equal(starts[0], starts[2])


def test_reset_options_fix_the_goal_and_the_box():
    env = PandaEnv("push", "jv")
    try:
        obs, info = env.reset(seed=0, options={"goal": [0.6, 0.1, 0.025], "object": [0.5, -0.1, 0.025]})
        np.testing.assert_array_equal(env.vec.goal[0], [0.6, 0.1, 0.025])
        np.testing.assert_allclose(obs[17:20], [0.5, -0.1, 0.025], atol=1e-6)  # the box where it was put
        assert info["distance"] == pytest.approx(np.hypot(0.1, 0.2))
    finally:
        env.close()
    with pytest.raises(ValueError, match="needs the push task"):
        PandaEnv("reach", "jv").reset(options={"object": [0.5, 0.0, 0.025]})


def test_the_twin_env_steps_the_twin_backend():
    from pipeline.real.twin import TwinBackend

    env = gym.make(_id("reach", twin=True), action_space="jv")
    try:
        assert isinstance(env.unwrapped.vec.backend, TwinBackend)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


# The batched VectorEnv -----------------------------------------------------------------------------------
def _vector(mode=AutoresetMode.NEXT_STEP, n=4, steps=3) -> PandaVectorEnv:
    envs = gym.make_vec(
        _id("reach"),
        num_envs=n,
        vectorization_mode="vector_entry_point",
        overrides=[f"task.episode_steps={steps}"],
        autoreset_mode=mode,
    )
    assert isinstance(envs, PandaVectorEnv) and envs.vec.n_worlds == n and envs.metadata["autoreset_mode"] == mode
    return envs


def test_vector_env_is_one_batched_env_with_next_step_autoreset():
    envs = _vector()
    try:
        obs, info = envs.reset(seed=0)
        assert obs.shape == (4, 23) and obs.dtype == np.float32 and envs.observation_space.contains(obs)
        assert info["success"].shape == (4,) and info["_success"].all()
        for _ in range(2):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
            assert not (terminated | truncated).any()
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert truncated.all() and not terminated.any() and info["viol_joint_velocity"].shape == (4,)
        # The next step starts new episodes and discards the action: reset observations, zero reward.
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert not (terminated | truncated).any() and np.all(reward == 0.0)
        np.testing.assert_array_equal(envs.vec.steps, 0)
        np.testing.assert_array_equal(obs, envs.vec.obs.astype(np.float32))
        assert np.all(obs[:, 7:14] == 0.0)  # at rest
        envs.step(envs.action_space.sample())
        np.testing.assert_array_equal(envs.vec.steps, 1)
    finally:
        envs.close()


def test_vector_env_same_step_autoreset_hands_out_the_final_observation():
    envs = _vector(AutoresetMode.SAME_STEP)
    try:
        envs.reset(seed=0)
        for _ in range(2):
            _, _, _, _, info = envs.step(envs.action_space.sample())
            assert "final_obs" not in info
        obs, _, _, truncated, info = envs.step(envs.action_space.sample())
        assert truncated.all() and info["_final_obs"].all() and info["final_obs"].shape == (4, 23)
        assert not np.array_equal(info["final_obs"], obs) and np.all(obs[:, 7:14] == 0.0)
        assert info["final_info"]["success"].shape == (4,)
        np.testing.assert_array_equal(envs.vec.steps, 0)
    finally:
        envs.close()


def test_vector_env_disabled_autoreset_resets_the_masked_worlds():
    envs = _vector(AutoresetMode.DISABLED)
    try:
        envs.reset(seed=0)
        for _ in range(3):
            obs, _, _, truncated, _ = envs.step(envs.action_space.sample())
        mask = np.array([True, False, True, False])
        new, _ = envs.reset(options={"reset_mask": mask})
        np.testing.assert_array_equal(envs.vec.steps, [0, 3, 0, 3])
        np.testing.assert_array_equal(new[~mask], obs[~mask])
    finally:
        envs.close()


def test_vector_env_against_sync_vector_env_of_single_envs_on_one_world():
    """With one world each, the batched VectorEnv and Gymnasium's SyncVectorEnv of PandaEnv agree."""
    batched = _vector(n=1, steps=4)
    sync = gym.make_vec(_id("reach"), num_envs=1, vectorization_mode="sync", overrides=["task.episode_steps=4"])
    try:
        a, b = batched.reset(seed=2)[0], sync.reset(seed=2)[0]
        np.testing.assert_array_equal(a, b)
        rng = np.random.default_rng(1)
        for _ in range(10):
            action = rng.uniform(-1, 1, (1, 7)).astype(np.float32)
            out_a, out_b = batched.step(action), sync.step(action)
            for x, y in zip(out_a[:4], out_b[:4]):
                np.testing.assert_array_equal(x, y)
    finally:
        batched.close(), sync.close()


# Stable-Baselines3 ---------------------------------------------------------------------------------------
def test_stable_baselines3_ppo_trains_on_reach_through_the_gymnasium_env():
    """A few thousand steps of SB3's PPO: its own env checker accepts the env, it collects and learns, and
    the episodes it logs are the pipeline's (120 steps on reach)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    from stable_baselines3.common.env_util import make_vec_env

    single = PandaEnv("reach", "jv")
    sb3_check_env(single, warn=True)
    single.close()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small MLP: one thread, which never waits on a busy second core
    envs = make_vec_env(lambda: gym.make(_id("reach"), action_space="jv"), n_envs=2, seed=0)
    try:
        model = PPO("MlpPolicy", envs, n_steps=512, batch_size=256, n_epochs=2, seed=0, device="cpu", verbose=0)
        before = [p.detach().clone() for p in model.policy.parameters()]
        model.learn(total_timesteps=3072)
        assert model.num_timesteps == 3072
        assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))  # it updated
        lengths = [episode["l"] for episode in model.ep_info_buffer]
        assert len(lengths) >= 20 and set(lengths) == {120}
        assert all(np.isfinite(episode["r"]) for episode in model.ep_info_buffer)
        action, _ = model.predict(envs.reset(), deterministic=True)
        assert action.shape == (2, 7) and np.all(np.abs(action) <= 1.0)
    finally:
        envs.close()
        torch.set_num_threads(threads)
