"""Push contact physics at the paper's rates (120 Hz physics and controller, 60 Hz policy): a box pushed as
hard as the arm can stays on the table, and a box that leaves the table ends its episode, flagged.

Issue 10 saw boxes of a trained jv policy flung 0.7-1.2 m high and 62-72 m away; the cause was the
randomised box mass written without MuJoCo's derived constants (docs/physics.md).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from pipeline.compose import load_config
from pipeline.control.ik import joint_velocity_for_twist
from pipeline.envs.factory import make_sim_env
from pipeline.envs.table import HEIGHT_BOUND
from pipeline.envs.tasks import EpisodeStart
from pipeline.envs.torchrl_env import PandaTorchEnv
from pipeline.envs.vec_env import IDENTITY_QUAT
from pipeline.evaluation import evaluate_push, run_episodes
from pipeline.robot.limits import JOINT, N_JOINTS, Q_DEFAULT
from pipeline.trajectories import OBJECT_QUAT

pytestmark = pytest.mark.integration

N = 8
HALF = 0.03  # m, the box's half edge
BOX = slice(N_JOINTS, N_JOINTS + 3)


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@functools.cache
def _config(*overrides: str):
    return load_config(["task=push", "action_space=jv", "task.init_noise=0", *overrides])


def _boxes(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.4, 0.6, n), rng.uniform(-0.15, 0.15, n), np.full(n, HALF)])


def _start(env, boxes: np.ndarray):
    n = len(boxes)
    return EpisodeStart(np.tile(Q_DEFAULT, (n, 1)), boxes.copy(), boxes.copy())


def _towards(env, target: np.ndarray) -> np.ndarray:
    """jv's action that moves the tool straight at target with the fastest joint at its velocity limit."""
    fb = env.fb
    twist = np.concatenate([10.0 * (target - fb.ee.position), np.zeros((env.n_worlds, 3))], axis=1)
    dq = joint_velocity_for_twist(fb.ee.jacobian, twist, fb.q, Q_DEFAULT, 1.0, 0.05)
    a = dq / env.action_space.limits()[1]
    return a / np.maximum(np.abs(a).max(axis=1, keepdims=True), 1e-9)


def test_a_randomised_box_falls_at_g():
    # The box's mass matrix must follow its randomised mass: with the nominal one (0.3 kg) kept, gravity
    # (body_mass g) accelerated a 0.5 kg box at 16 m/s^2, and MuJoCo's implicitfast step launched it.
    env = make_sim_env(_config(), N, seed=3)
    try:
        env.reset()
        masses = env.backend.per_world("body_mass")[:, env.randomization.body]
        assert np.abs(masses - 0.3).max() > 0.05  # the draws differ from the nominal 0.3 kg
        env.backend.qpos[:, N_JOINTS + 2] = 0.3  # in the air
        env.backend.qvel[:, N_JOINTS:] = 0.0
        env.step(np.zeros((N, N_JOINTS)))
        np.testing.assert_allclose(env.backend.qvel[:, N_JOINTS + 2], -9.81 * 2 / 120, rtol=1e-9)
    finally:
        env.close()


def test_the_box_stays_on_the_table_when_the_arm_presses_it_down_and_drags_it():
    """The tool driven at jv's velocity limit onto 8 randomised boxes, 5 cm below the table top (the arm
    presses each box into the table with its torque limits), then 25 cm sideways while still pressing.
    Before the fix 13 of 16 such boxes were launched (0.5-149 m high, up to 1000 m/s)."""
    env = make_sim_env(_config(), N, seed=0)
    try:
        boxes = _boxes(0, N)
        env.reset(start=_start(env, boxes))
        for _ in range(30):  # settle
            env.step(np.zeros((N, N_JOINTS)))
        rest = env.backend.qpos[:, N_JOINTS + 2].copy()
        np.testing.assert_allclose(rest, HALF, atol=1e-3)
        z, v = {}, {}
        for phase, seconds, target_z, dx in (
            ("above", 0.5, 0.15, 0.0),
            ("press", 1.0, -0.05, 0.0),
            ("drag", 1.0, -0.05, 0.25),
        ):
            target = boxes + [dx, 0.0, 0.0]
            target[:, 2] = target_z
            heights, speeds = [], []
            for _ in range(int(seconds * 60)):
                result = env.step(_towards(env, target))
                assert not result.unstable.any() and not result.object_lost.any()
                heights.append(env.backend.qpos[:, N_JOINTS + 2].copy())
                speeds.append(np.linalg.norm(env.backend.qvel[:, BOX], axis=1))
            z[phase], v[phase] = np.array(heights) - rest, np.array(speeds)
            if phase == "press":  # the arm really presses: joint torques at Franka's limits
                saturated = np.any(np.abs(env.backend.applied_tau) >= 0.99 * JOINT.tau_max, axis=1)
                assert saturated.sum() >= N // 2, saturated
        # Pressed into the table: the box sinks and rises by at most a few mm (measured 2.4 and 1.9 mm).
        assert z["press"].min() > -0.005 and z["press"].max() < 0.003, (z["press"].min(), z["press"].max())
        # Dragged, a box may tip onto an edge or a corner (its centre 12 or 22 mm up), never more.
        tipped = HALF * (np.sqrt(3.0) - 1.0)
        assert z["drag"].min() > -0.006 and z["drag"].max() < tipped + 0.005, (z["drag"].min(), z["drag"].max())
        assert max(v["press"].max(), v["drag"].max()) < 2.0  # m/s; the tool moves at about 1 m/s
        assert np.linalg.norm(env.backend.qpos[:, BOX][:, :2] - boxes[:, :2], axis=1).max() > 0.1  # it was pushed
    finally:
        env.close()


OFF_TABLE = {
    "over_the_side": [0.45, 0.85, HALF],
    "below_the_top": [0.5, 0.0, -0.07],
    "launched": [0.5, 0.0, HEIGHT_BOUND + 0.01],
    "over_the_back": [-0.2, 0.0, HALF],
}


@pytest.mark.parametrize("where", OFF_TABLE)
def test_a_box_off_the_table_terminates_its_episode(where):
    env = PandaTorchEnv(make_sim_env(_config(), 4, seed=0))
    try:
        td = env.reset()
        for _ in range(2):
            td = env.step_mdp(env.rand_step(td))
        env.vec_env.backend.qpos[2, BOX] = OFF_TABLE[where]
        env.vec_env.backend.qvel[2, N_JOINTS:] = 0.0
        out = env.rand_step(td)["next"]
        flag = np.array([False, False, True, False])
        np.testing.assert_array_equal(out["terminated"].view(-1).numpy(), flag)
        np.testing.assert_array_equal(out["done"].view(-1).numpy(), flag)
        assert not out["truncated"].any() and not out["success"][2]
        assert env.vec_env.object_lost_total == 1 and env.vec_env.unstable_total == 0
        # The collector's partial reset puts a new box on the table.
        env.reset(env.step_mdp(env.rand_step(td)).set("_reset", torch.tensor(flag).view(4, 1)))
        assert not env.vec_env.table.object_lost(env.vec_env.backend.qpos[:, BOX]).any()
    finally:
        env.vec_env.close()


def test_evaluation_ends_a_lost_episode_at_its_flag_and_resets_the_object():
    env = make_sim_env(_config("task.episode_steps=10"), 2, seed=0, track_constraints=True)
    try:
        boxes = _boxes(1, 2)
        boxes[1] = [0.45, 0.9, HALF]  # world 1's box starts off the table
        table = run_episodes(env, lambda obs: np.zeros((2, N_JOINTS)), _start(env, boxes), np.array([0, 1]))
        assert (table["episode"] == 0).sum() == 10 and not table.loc[table["episode"] == 0, "object_lost"].any()
        # The box's orientation is recorded with its position: world 0's last row is its box's pose now.
        last = table[table["episode"] == 0].iloc[-1]
        np.testing.assert_array_equal(
            last[list(OBJECT_QUAT)].to_numpy(float), env.backend.qpos[0, BOX.stop : BOX.stop + 4]
        )
        lost = table[table["episode"] == 1]
        assert len(lost) == 1 and lost["object_lost"].all() and not lost["success"].any()
        assert env.object_lost_total == 1

        # Chained push episodes: the lost box gets a fresh start on the table, even though it "moved".
        samples = iter([boxes, _boxes(2, 2), _boxes(3, 2)])
        env.task.sample_object = lambda rng, n: next(samples)[:n].copy()
        table = evaluate_push(env, lambda obs: np.zeros((2, N_JOINTS)), episodes=4)
        starts = table.groupby("episode")[["start_obj_x", "start_obj_y"]].first().to_numpy()
        np.testing.assert_allclose(starts[3], _boxes(2, 2)[1, :2])  # episode 3 = world 1's next episode
        assert table.groupby("episode")["object_lost"].any().tolist() == [False, True, False, False]
    finally:
        env.close()


def test_a_restored_push_env_continues_exactly():
    # Restoring the randomised boxes' masses must also restore the constants derived from them.
    cfg = _config()
    a, b = make_sim_env(cfg, 4, seed=0), make_sim_env(cfg, 4, seed=1)
    try:
        a.reset(), b.reset()
        rng = np.random.default_rng(0)
        for _ in range(5):
            a.step(rng.uniform(-1, 1, (4, N_JOINTS)))
        b.load_state_dict(a.state_dict())
        b.reset()
        for _ in range(20):
            action = rng.uniform(-1, 1, (4, N_JOINTS))
            np.testing.assert_array_equal(a.step(action).obs, b.step(action).obs)
    finally:
        a.close(), b.close()


def test_chained_training_episodes_start_each_box_where_the_last_episode_left_it():
    cfg = _config()
    env = make_sim_env(cfg, 2, seed=0)
    env.chain_episodes = True
    try:
        env.reset(None, _start(env, _boxes(0, 2)))
        moved = np.concatenate(
            [np.tile(Q_DEFAULT, (2, 1)), _boxes(0, 2) + [[0.05, 0.02, 0.0], [0.0, 0.0, 0.0]]], axis=1
        )
        env.backend.reset(np.ones(2, bool), np.concatenate([moved, np.tile(IDENTITY_QUAT, (2, 1))], axis=1))
        env.reset(np.ones(2, bool))  # world 0's box moved 5.4 cm, world 1's did not move
        obj, _ = env.backend.object_pose()
        np.testing.assert_allclose(obj[0, :2], _boxes(0, 2)[0, :2] + [0.05, 0.02], atol=1e-9)
        assert np.linalg.norm(obj[1, :2] - _boxes(0, 2)[1, :2]) > 1e-6  # afresh
    finally:
        env.close()
