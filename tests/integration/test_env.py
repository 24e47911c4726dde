"""The batched environment and its TorchRL wrapper on short simulations: specs, per-world episodes,
seeding, finiteness under random actions, and recovery of a world whose physics blew up."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from pipeline.compose import load_config
from pipeline.control.action_spaces import ACTION_SPACE_NAMES
from pipeline.envs.factory import make_action_space, make_sim_env, make_training_safety
from pipeline.envs.tasks import WorldState
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.robot.limits import JOINT, N_JOINTS

pytestmark = pytest.mark.integration

TASKS = ("reach", "push")
COMBINATIONS = [(task, space) for task in TASKS for space in ACTION_SPACE_NAMES]
IDS = [f"{task}-{space}" for task, space in COMBINATIONS]
N = 4


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    """MuJoCo writes its instability warnings to MUJOCO_LOG.TXT in the working directory: keep them out of the repo."""
    monkeypatch.chdir(tmp_path)


@functools.cache
def _config(task: str, space: str, *overrides: str):
    return load_config([f"task={task}", f"action_space={space}", *overrides])


def _env(task: str, space: str, *overrides: str, n: int = N, seed: int = 0, **kwargs):
    return make_sim_env(_config(task, space, *overrides), n, seed, **kwargs)


def _actions(seed: int, steps: int, n: int, dim: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, n, dim))


def _world_snapshot(env, i: int) -> dict:
    """Everything that belongs to world i."""
    snapshot = {
        "state": env.backend.state[i].copy(),
        "q_d": env.backend.targets.q_d[i].copy(),
        "applied_tau": env.backend.applied_tau[i].copy(),
        "goal": env.goal[i].copy(),
        "steps": env.steps[i].copy(),
        "obs": env.obs[i].copy(),
        "previous_action": env.previous_action[i].copy(),
        "target": env.action_space.integrator.previous[i].copy(),
        "fb_q": env.fb.q[i].copy(),
    }
    if env.randomization is not None:
        snapshot["friction"] = env.backend.per_world("geom_friction")[i].copy()
        snapshot["mass"] = env.backend.per_world("body_mass")[i].copy()
    return snapshot


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# TorchRL specs ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task,space", COMBINATIONS, ids=IDS)
def test_check_env_specs(task, space):
    env = PandaTorchEnv(_env(task, space))
    try:
        check_env_specs(env, seed=0)
        assert env.action_spec.shape == (N, env.vec_env.action_space.dim)
        assert env.observation_spec["observation"].shape == (N, env.vec_env.task.obs_dim)
    finally:
        env.vec_env.close()


# Finiteness under random actions --------------------------------------------------------------------------
@pytest.mark.parametrize("task,space", COMBINATIONS, ids=IDS)
def test_observations_and_rewards_stay_finite_under_random_actions(task, space):
    env = _env(task, space, "task.episode_steps=20")
    try:
        obs = env.reset()
        assert np.all(np.isfinite(obs))
        rng = np.random.default_rng(1)
        for t in range(60):
            # Uniform actions, and every third step bang-bang ones (the extremes of every space).
            a = rng.uniform(-1, 1, (N, env.action_space.dim))
            if t % 3 == 0:
                a = np.sign(a)
            result = env.step(a)
            assert np.all(np.isfinite(result.obs)) and np.all(np.isfinite(result.reward))
            assert result.obs.shape == (N, env.task.obs_dim) and result.reward.shape == (N,)
            assert np.all(np.isfinite(env.backend.state[~result.unstable]))
            if result.done.any():
                obs = env.reset(result.done)
                assert np.all(np.isfinite(obs))
    finally:
        env.close()


# Per-world episodes ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("space", ["mi_delta_cv", "oi_delta_cp", "jp"])
def test_a_partial_reset_measures_the_reset_worlds_and_keeps_the_others(space):
    # reset() measures only the reset worlds; the result must equal measuring every world.
    env = _env("push", space)
    try:
        env.reset()
        for a in _actions(7, 3, N, env.action_space.dim):
            env.step(a)
        kept_feedback, kept_target = env.fb, env.action_space.integrator.previous.copy()
        mask = np.array([False, True, False, True])
        env.reset(mask)
        measured = env._feedback()
        for got, want in [
            (env.fb.q, measured.q),
            (env.fb.dq, measured.dq),
            (env.fb.tau, measured.tau),
            (env.fb.ee.position, measured.ee.position),
            (env.fb.ee.rotation, measured.ee.rotation),
            (env.fb.ee.jacobian, measured.ee.jacobian),
        ]:
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(env.obs, env.task.observe(env._world(measured)))
        target = env.action_space.integrator.previous
        np.testing.assert_array_equal(target[~mask], kept_target[~mask])
        np.testing.assert_allclose(target[mask], env.action_space.feedback(measured)[mask], rtol=0, atol=1e-12)
        assert not np.shares_memory(kept_feedback.q, env.fb.q)  # records of the last step keep their values
    finally:
        env.close()


@pytest.mark.parametrize("task", TASKS)
def test_a_step_hands_out_the_distance_its_success_is_judged_on(task):
    """StepResult.distance: the task distance of the step's end state (the recorded one), which success
    compares with the threshold in every world that neither blew up nor lost its box."""
    env = _env(task, "jv", "task.success_epsilon=0.3", track_constraints=True)
    try:
        env.reset()
        rng = np.random.default_rng(0)
        for _ in range(5):
            result = env.step(rng.uniform(-1, 1, (N, N_JOINTS)))
            r = result.record
            expected = env.task.task_distance(WorldState(r["q"], r["dq"], r["ee"], r["goal"], r["obj"]))
            np.testing.assert_array_equal(result.distance, expected)
            kept = ~(result.unstable | result.object_lost)
            np.testing.assert_array_equal(result.success[kept], (expected < 0.3)[kept])
    finally:
        env.close()


def test_done_is_per_world():
    env = _env("reach", "jv", "task.episode_steps=5")
    try:
        env.reset()
        a = np.zeros((N, N_JOINTS))
        for _ in range(2):
            assert not env.step(a).done.any()
        env.reset(np.array([True, False, False, False]))
        for _ in range(2):
            assert not env.step(a).done.any()
        result = env.step(a)  # worlds 1..3 at step 5, world 0 at step 3
        np.testing.assert_array_equal(result.done, [False, True, True, True])
        env.reset(result.done)
        np.testing.assert_array_equal(env.steps, [3, 0, 0, 0])
        env.step(a)
        np.testing.assert_array_equal(env.step(a).done, [True, False, False, False])
    finally:
        env.close()


def test_staggered_worlds_end_their_first_episodes_at_different_steps_and_later_ones_in_full():
    env = _env("reach", "jv", "task.episode_steps=20", n=16, stagger_episodes=True)
    try:
        env.reset()
        assert len(set(env.steps.tolist())) > 4 and env.steps.min() >= 0 and env.steps.max() < 20
        first_end = 20 - env.steps
        ends = np.zeros(16, int)
        a = np.zeros((16, N_JOINTS))
        for t in range(1, 41):
            done = env.step(a).done
            ends[done & (ends == 0)] = t
            env.reset(done)  # a masked reset starts a full episode: the head start is for the first only
        np.testing.assert_array_equal(ends, first_end)
        np.testing.assert_array_equal(env.steps, (40 - first_end) % 20)
    finally:
        env.close()


@pytest.mark.parametrize("task,space", [("reach", "mi_delta_cv"), ("push", "oi_delta_jp"), ("push", "jt")])
def test_masked_reset_leaves_the_other_worlds_untouched(task, space):
    env = _env(task, space)
    try:
        env.reset()
        for a in _actions(2, 5, N, env.action_space.dim):
            env.step(a)
        before = [_world_snapshot(env, i) for i in range(N)]
        env.reset(np.array([False, True, False, True]))
        after = [_world_snapshot(env, i) for i in range(N)]
        for i in (0, 2):
            _assert_same(before[i], after[i])
        for i in (1, 3):
            assert after[i]["steps"] == 0
            assert not np.array_equal(before[i]["state"], after[i]["state"])
            np.testing.assert_array_equal(env.backend.qvel[i], 0.0)  # at rest
            np.testing.assert_array_equal(after[i]["q_d"], env.backend.qpos[i, :N_JOINTS])
        # The untouched worlds go on exactly as a copy of the environment that was never reset.
        twin = _env(task, space)
        twin.reset()
        actions = _actions(2, 5, N, env.action_space.dim)
        for a in actions:
            twin.step(a)
        more = _actions(3, 3, N, env.action_space.dim)
        for a in more:
            r_env, r_twin = env.step(a), twin.step(a)
        np.testing.assert_array_equal(r_env.obs[[0, 2]], r_twin.obs[[0, 2]])
        np.testing.assert_array_equal(r_env.reward[[0, 2]], r_twin.reward[[0, 2]])
        twin.close()
    finally:
        env.close()


@pytest.mark.parametrize("task", TASKS)
def test_a_backend_reset_is_mujocos_reset(task):
    # The backend writes a stored reset row instead of calling Batch.reset (which costs 2 us a world):
    # after some stepping, the reset worlds' rows must equal what MuJoCo's own reset gives.
    env = _env(task, "jv")
    try:
        env.reset()
        for a in _actions(4, 3, N, env.action_space.dim):
            env.step(a)
        mask = np.array([True, False, True, False])
        qpos = env.backend.qpos[mask].copy()
        env.backend.reset(mask, qpos)
        mine = env.backend.state[mask].copy()
        env.backend.batch.reset(np.flatnonzero(mask), stage=mujoco.mjtStage.mjSTAGE_NONE)
        env.backend.qpos[mask] = qpos
        np.testing.assert_array_equal(mine, env.backend.state[mask])
    finally:
        env.close()


@pytest.mark.parametrize("space", ["mi_delta_jv", "cp"])
def test_recorded_targets_survive_a_later_reset(space):
    """The trajectory record of a step (target = v_d) must not change when the world is reset afterwards."""
    env = _env("reach", space, track_constraints=True)
    try:
        env.reset()
        result = env.step(_actions(6, 1, N, env.action_space.dim)[0])
        kept = {key: np.array(result.record[key], copy=True) for key in ("target", "feedback", "next_feedback", "a")}
        env.reset(np.array([True, False, True, False]))
        for key, value in kept.items():
            np.testing.assert_array_equal(result.record[key], value, err_msg=key)
    finally:
        env.close()


def test_torchrl_partial_reset_touches_only_the_flagged_worlds():
    env = PandaTorchEnv(_env("push", "cv"))
    try:
        td = env.reset()
        for _ in range(3):
            td = env.rand_step(td)
        before = [_world_snapshot(env.vec_env, i) for i in range(N)]
        reset = torch.tensor([[True], [False], [False], [False]])
        current = env.step_mdp(td)  # what a collector holds: the latest observation of every world
        out = env.reset(current.set("_reset", reset))
        assert out["observation"].shape == (N, env.vec_env.task.obs_dim)
        np.testing.assert_array_equal(env.vec_env.steps, [0, 3, 3, 3])
        for i in (1, 2, 3):
            _assert_same(before[i], _world_snapshot(env.vec_env, i))
            np.testing.assert_array_equal(out["observation"][i].numpy(), before[i]["obs"].astype(np.float32))
        np.testing.assert_array_equal(out["observation"][0].numpy(), env.vec_env.obs[0].astype(np.float32))
    finally:
        env.vec_env.close()


def test_torchrl_rollout_resets_done_worlds():
    env = PandaTorchEnv(_env("reach", "jv", "task.episode_steps=4"))
    try:
        rollout = env.rollout(10, break_when_any_done=False)
        done = rollout["next", "done"].squeeze(-1).numpy()  # (N, steps)
        np.testing.assert_array_equal(done.any(axis=0), [False, False, False, True] * 2 + [False, False])
        assert not rollout["next", "terminated"].any() and torch.equal(
            rollout["next", "truncated"], rollout["next", "done"]
        )
        assert torch.isfinite(rollout["next", "observation"]).all() and torch.isfinite(rollout["next", "reward"]).all()
    finally:
        env.vec_env.close()


# Seeding ------------------------------------------------------------------------------------------------------
def _trajectory(task, space, seed, steps=15):
    env = _env(task, space, seed=seed)
    try:
        observations, rewards = [env.reset().copy()], []
        for a in _actions(4, steps, N, env.action_space.dim):
            result = env.step(a)
            observations.append(result.obs.copy())
            rewards.append(result.reward.copy())
        return np.array(observations), np.array(rewards)
    finally:
        env.close()


@pytest.mark.parametrize("task,space", [("reach", "jv"), ("reach", "cp"), ("push", "mi_delta_jv"), ("push", "jt")])
def test_same_seed_same_trajectory_other_seed_differs(task, space):
    obs_a, rew_a = _trajectory(task, space, seed=7)
    obs_b, rew_b = _trajectory(task, space, seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, rew_c = _trajectory(task, space, seed=8)
    assert not np.array_equal(obs_a[0], obs_c[0])  # other start configurations and goals
    assert not np.allclose(rew_a, rew_c)


def test_torchrl_set_seed_reproduces_rollouts():
    rollouts = []
    for seed in (5, 5, 6):
        env = PandaTorchEnv(_env("push", "jv"))
        env.set_seed(seed)
        torch.manual_seed(0)  # the random actions
        rollouts.append(env.rollout(5)["next", "observation"].clone())
        env.vec_env.close()
    assert torch.equal(rollouts[0], rollouts[1])
    assert not torch.equal(rollouts[0], rollouts[2])


def test_push_randomises_the_box_per_world_and_episode():
    env = _env("push", "jv", n=8)
    try:
        env.reset()
        geom, body = env.randomization.geom, env.randomization.body
        friction = env.backend.per_world("geom_friction")[:, geom, 0].copy()
        mass = env.backend.per_world("body_mass")[:, body].copy()
        low_f, high_f = _config("push", "jv").dr.friction
        low_m, high_m = _config("push", "jv").dr.mass
        assert np.all((friction >= low_f) & (friction <= high_f)) and len(set(friction)) == 8
        assert np.all((mass >= low_m) & (mass <= high_m)) and len(set(mass)) == 8
        env.reset(np.array([True] + [False] * 7))
        assert env.backend.per_world("geom_friction")[0, geom, 0] != friction[0]
        np.testing.assert_array_equal(env.backend.per_world("geom_friction")[1:, geom, 0], friction[1:])
    finally:
        env.close()


# Unstable physics -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("blow_up", ["huge_velocity", "nan"])
@pytest.mark.parametrize("task,space", [("reach", "jv"), ("push", "mi_delta_cp"), ("reach", "jt")])
def test_an_unstable_world_is_flagged_and_reset_while_the_others_go_on(task, space, blow_up):
    env, reference = _env(task, space, track_constraints=True), _env(task, space, track_constraints=True)
    try:
        env.reset(), reference.reset()
        actions = _actions(5, 6, N, env.action_space.dim)
        for a in actions[:3]:
            env.step(a), reference.step(a)
        last_obs = env.obs.copy()
        if blow_up == "huge_velocity":
            env.backend.qvel[2, :N_JOINTS] = 1e4
        else:
            env.backend.qpos[2, 1] = np.nan
        result, expected = env.step(actions[3]), reference.step(actions[3])
        np.testing.assert_array_equal(result.unstable, [False, False, True, False])
        np.testing.assert_array_equal(result.record["unstable"], result.unstable)
        assert result.done[2] and not result.done[[0, 1, 3]].any()
        assert result.reward[2] == 0.0 and not result.success[2]
        assert np.all(np.isfinite(result.obs)) and np.all(np.isfinite(result.reward))
        np.testing.assert_array_equal(result.obs[2], last_obs[2])  # the last finite observation
        # World 2 starts a new episode at once, at rest and finite.
        assert env.steps[2] == 0
        assert np.all(np.isfinite(env.backend.state[2]))
        np.testing.assert_array_equal(env.backend.qvel[2], 0.0)
        # The others did not notice.
        keep = [0, 1, 3]
        np.testing.assert_array_equal(result.obs[keep], expected.obs[keep])
        np.testing.assert_array_equal(result.reward[keep], expected.reward[keep])
        np.testing.assert_array_equal(env.backend.state[keep], reference.backend.state[keep])
        for a in actions[4:]:
            result, expected = env.step(a), reference.step(a)
            assert not result.unstable.any()
            assert np.all(np.isfinite(result.obs))
            np.testing.assert_array_equal(result.obs[keep], expected.obs[keep])
    finally:
        env.close(), reference.close()


def test_a_box_flung_off_is_flagged_before_the_observation_leaves_float32():
    # The arm's speed check does not see the box: a box blown up by a contact is caught by the
    # observation bound while its position is still finite in float64 (it would overflow in float32).
    env = _env("push", "jt")
    try:
        env.reset()
        env.backend.qvel[2, N_JOINTS : N_JOINTS + 3] = 1e12
        result = env.step(np.zeros((N, N_JOINTS)))
        np.testing.assert_array_equal(result.unstable, [False, False, True, False])
        assert np.all(np.isfinite(result.obs.astype(np.float32)))
        assert np.all(np.isfinite(env.backend.state[2])) and np.all(np.abs(env.obs[2]) < 10)
    finally:
        env.close()


def test_the_sim_backend_flags_overspeed_and_nan():
    env = _env("reach", "jv")
    try:
        env.reset()
        command = env.action_space(np.zeros((N, N_JOINTS)), env.fb)[0]
        env.backend.qvel[1, 0] = 1e3  # beyond max_joint_speed (20 rad/s) even after the step
        env.backend.qpos[3, 0] = np.inf
        _, unstable = env.backend.step(command)
        np.testing.assert_array_equal(unstable, [False, True, False, True])
    finally:
        env.close()


def test_a_checkpoint_of_other_worlds_is_refused_by_name():
    # A checkpoint from another scene, N or backend layout would silently scramble the worlds' states.
    reach, push = _env("reach", "jv"), _env("push", "jv")
    try:
        reach.reset(), push.reset()
        with pytest.raises(ValueError, match=r"world states of shape \(4, \d+\); this backend's are \(4, \d+\)"):
            reach.backend.load_state_dict(push.backend.state_dict())
    finally:
        reach.close(), push.close()


def _targets_the_controller_tracks(overrides: list[str], steps: int = 30) -> tuple[np.ndarray, float]:
    """q_d (N, ticks, 7) of 4 jv worlds under actions that flip sign every step, and the controller's dt."""
    env = make_sim_env(load_config(["action_space=jv", *overrides]), 4, seed=0)
    env.reset()
    ticks, step = [], env.backend.step
    env.backend.step = lambda command, n_ticks=None: ticks.append(step(command, n_ticks)) or ticks[-1]
    for i in range(steps):
        env.step(np.full((4, N_JOINTS), (-1.0) ** i))
    return np.concatenate([t.q_d for t, _ in ticks], axis=1), ticks[0][0].dt


def test_sim_safety_puts_the_robots_rate_limiter_between_the_targets_and_the_controller():
    """sim.safety=true: the targets the controller tracks keep Franka's acceleration limits even under
    actions that flip sign every step, which break them by far without the layer."""
    for overrides, within in (([], False), (["sim.safety=true"], True)):
        q_d, dt = _targets_the_controller_tracks(overrides)
        worst = (np.abs(np.diff(q_d, 2, axis=1)) / dt**2 / JOINT.ddq_max).max()
        assert (worst <= 1 + 1e-6) == within, f"{overrides}: {worst:.2f} x ddq_max"


def test_sim_safety_is_the_robots_layer_and_never_touches_torque_control():
    cfg = load_config(["sim.safety=true", "real.twin.safety.rate_limit=false"])
    layer = make_training_safety(cfg, make_action_space(cfg))
    assert layer is not None and layer.low_pass and not layer.rate_limit and layer.dt == 1 / cfg.sim.physics_hz
    torque = load_config(["sim.safety=true", "action_space=jt"])
    assert make_training_safety(torque, make_action_space(torque)) is None
    assert make_training_safety(load_config([]), make_action_space(load_config([]))) is None  # off by default
