"""Every reward term of pipeline/envs/rewards.py on cases computed by hand (the arithmetic in comments),
then the reach and push sums of pipeline/envs/tasks.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.config import RewardConfig
from pipeline.envs import rewards
from pipeline.envs.tasks import Push, Reach, WorldState
from pipeline.robot.limits import JOINT, Q_DEFAULT


def test_distance():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    b = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 3.0]])
    # sqrt(3^2 + 4^2) = 5; sqrt(0 + 0 + 2^2) = 2
    np.testing.assert_allclose(rewards.distance(a, b), [5.0, 2.0])


def test_distance_reward():
    d = np.array([0.0, 0.1, 0.2, 0.3])
    # lambda / (1 + (d / sigma)^2), lambda = 2, sigma = 0.1: 2/1 = 2; 2/(1+1) = 1; 2/(1+4) = 0.4; 2/(1+9) = 0.2
    np.testing.assert_allclose(rewards.distance_reward(d, 2.0, 0.1), [2.0, 1.0, 0.4, 0.2])
    # sigma = 1 m (the paper's literal formula): 1/(1 + 0.09) = 0.917431... at 30 cm, nearly flat
    np.testing.assert_allclose(rewards.distance_reward(np.array([0.3]), 1.0, 1.0), [1.0 / 1.09])


def test_exact_reward():
    d = np.array([0.01, 0.01, 0.03, 0.05])
    dq = np.zeros((4, 7))
    dq[0, 0] = 0.1  # |dq|^2 = 0.01
    dq[1, :2] = [0.3, 0.4]  # |dq|^2 = 0.25
    # d < eps = 0.03: lambda + 1 / (1 + 100 |dq|^2), lambda = 1.5
    #   world 0: 1.5 + 1/(1 + 1) = 2.0; world 1: 1.5 + 1/(1 + 25) = 1.5 + 0.0384615...
    # world 2: d = eps exactly is not below it -> 0; world 3: d > eps -> 0
    np.testing.assert_allclose(rewards.exact_reward(d, dq, 0.03, 1.5), [2.0, 1.5 + 1.0 / 26.0, 0.0, 0.0])
    # stillness scales the second part only: 0 leaves the bonus for being there, 0.5 halves the stillness part
    np.testing.assert_allclose(rewards.exact_reward(d, dq, 0.03, 1.5, stillness=0.0), [1.5, 1.5, 0.0, 0.0])
    np.testing.assert_allclose(rewards.exact_reward(d, dq, 0.03, 1.5, 0.5), [1.75, 1.5 + 0.5 / 26.0, 0.0, 0.0])


def test_velocity_penalty():
    dq = np.zeros((2, 7))
    dq[0, :2] = [1.0, 2.0]  # |dq|^2 = 1 + 4 = 5
    dq[1] = 0.5  # 7 * 0.25 = 1.75
    # lambda_q |dq|^2, lambda_q = 0.005: 0.025 and 0.00875
    np.testing.assert_allclose(rewards.velocity_penalty(dq, 0.005), [0.025, 0.00875])


def test_neutral_penalty():
    q = np.stack([Q_DEFAULT, Q_DEFAULT + np.array([0.3, 0.4, 0, 0, 0, 0, 0])])
    # lambda_n |q_def - q|, lambda_n = 0.01: 0; 0.01 * sqrt(0.09 + 0.16) = 0.01 * 0.5 = 0.005
    np.testing.assert_allclose(rewards.neutral_penalty(q, Q_DEFAULT, 0.01), [0.0, 0.005], atol=1e-15)


def test_limit_penalty():
    q_min, q_max = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    q = np.array([[0.0, 0.5], [0.9, 0.1]])
    # lambda_l sum_j exp(-30 (q_j - q_min)^2) + exp(-30 (q_j - q_max)^2), lambda_l = 0.1
    # world 0: joint 1 at its lower limit: e^0 + e^-30; joint 2 mid-range: 2 e^(-30 * 0.25) = 2 e^-7.5
    # world 1: e^(-30 * 0.81) + e^(-30 * 0.01) + e^(-30 * 0.01) + e^(-30 * 0.81) = 2 e^-24.3 + 2 e^-0.3
    expected = [0.1 * (1.0 + math.exp(-30) + 2 * math.exp(-7.5)), 0.1 * (2 * math.exp(-24.3) + 2 * math.exp(-0.3))]
    np.testing.assert_allclose(rewards.limit_penalty(q, q_min, q_max, 0.1), expected, rtol=1e-12)
    # At q_def the Panda is far from its limits: the penalty is negligible (largest term joint 4, e^-15.4).
    assert rewards.limit_penalty(Q_DEFAULT[None], JOINT.q_min, JOINT.q_max, 1.0)[0] < 1e-6


def test_smoothness_penalty():
    a = np.array([[1.0, 1.0], [0.0, 0.0]])
    a_previous = np.array([[0.4, 1.8], [0.0, 0.0]])
    # lambda_s |a - a_prev|, lambda_s = 0.01: |(0.6, -0.8)| = 1 -> 0.01; no change -> 0
    np.testing.assert_allclose(rewards.smoothness_penalty(a, a_previous, 0.01), [0.01, 0.0], atol=1e-15)


def test_approach_point():
    obj = np.array([[0.5, 0.0, 0.03], [0.5, 0.1, 0.03], [0.5, 0.0, 0.03]])
    goal = np.array([[0.7, 0.0, 0.03], [0.2, 0.5, 0.03], [0.5, 0.0, 0.03]])
    # behind the object, away from the goal, on the table: goal +x -> 5 cm toward -x;
    # goal (-0.3, +0.4) away (3-4-5) -> away (0.6, -0.8) * 0.05 = (0.03, -0.04); at the goal: the object itself
    expected = [[0.45, 0.0, 0.03], [0.53, 0.06, 0.03], [0.5, 0.0, 0.03]]
    np.testing.assert_allclose(rewards.approach_point(obj, goal, 0.05), expected, atol=1e-12)
    assert rewards.approach_point(obj, goal, 0.0) is obj  # offset 0: the paper's target, the object's centre


def test_collision_penalty():
    z = np.array([0.01, 0.02, 0.03, -0.1])
    # lambda_c 1(z < h), h = 0.02, lambda_c = 2: below -> 2; at h exactly -> 0; above -> 0; under the table -> 2
    np.testing.assert_allclose(rewards.collision_penalty(z, 0.02, 2.0), [2.0, 0.0, 0.0, 2.0])


SCALES = RewardConfig(
    distance=2.0,
    length_scale=0.1,
    exact=1.0,
    exact_epsilon=0.15,
    velocity=0.5,
    smoothness=0.1,
    neutral=0.2,
    limit=0.0,
    push=3.0,
    collision=4.0,
    collision_height=0.02,
)


def _reach() -> Reach:
    return Reach(SCALES, success_epsilon=0.03, goal_low=[0.3, -0.3, 0.2], goal_high=[0.7, 0.3, 0.6], init_noise=0.0)


def test_reach_reward_is_the_sum_of_its_terms():
    q = Q_DEFAULT + np.array([0.3, 0.4, 0, 0, 0, 0, 0])
    dq = np.zeros(7)
    dq[0] = 0.1
    s = WorldState(q[None], dq[None], ee=np.array([[0.5, 0.0, 0.4]]), goal=np.array([[0.5, 0.0, 0.5]]))
    a, a_previous = np.array([[1.0, 0.0]]), np.zeros((1, 2))
    # d = 0.1: r_dist = 2 / (1 + 1) = 1
    # d < 0.15: r_exact = 1 + 1 / (1 + 100 * 0.01) = 1.5
    # r_vel = 0.5 * 0.01 = 0.005; r_smooth = 0.1 * 1 = 0.1; r_neutral = 0.2 * 0.5 = 0.1; r_limit = 0 (lambda 0)
    # reward = 1 + 1.5 - 0.005 - 0.1 - 0.1 = 2.295
    np.testing.assert_allclose(_reach().reward(s, a, a_previous), [2.295])


def test_reach_success_and_observation():
    task = _reach()
    s = WorldState(
        np.zeros((2, 7)),
        np.zeros((2, 7)),
        ee=np.array([[0.5, 0, 0.4], [0.5, 0, 0.4]]),
        goal=np.array([[0.5, 0, 0.42], [0.5, 0, 0.45]]),
    )
    # d = 0.02 < 0.03: success; d = 0.05: not
    np.testing.assert_array_equal(task.success(s), [True, False])
    obs = task.observe(s)
    assert obs.shape == (2, task.obs_dim)
    np.testing.assert_allclose(obs[1, -3:], [0, 0, 0.05])  # goal - ee


def _push() -> Push:
    return Push(
        SCALES,
        success_epsilon=0.05,
        goal_low=[0.35, -0.25, 0.03],
        goal_high=[0.7, 0.25, 0.03],
        init_noise=0.0,
        object_low=[0.4, -0.15],
        object_high=[0.6, 0.15],
        object_half_size=0.03,
        min_goal_distance=0.1,
    )


def test_the_task_distance_is_computed_once_per_state_and_task():
    """Task.task_distance keeps its result on the WorldState (a step's reward, success and info read it):
    the same state gives the same array, another task (push: the box's distance) and another state their own."""
    reach, push = _reach(), _push()
    ee, goal, obj = np.array([[0.5, 0.0, 0.4]]), np.array([[0.5, 0.0, 0.5]]), np.array([[0.5, 0.2, 0.5]])
    s = WorldState(np.zeros((1, 7)), np.zeros((1, 7)), ee=ee, goal=goal, obj=obj)
    d = reach.task_distance(s)
    np.testing.assert_allclose(d, [0.1])
    assert reach.task_distance(s) is d and reach.success(s) == [False]
    np.testing.assert_allclose(push.task_distance(s), [0.2])
    moved = WorldState(np.zeros((1, 7)), np.zeros((1, 7)), ee=goal + [[0.0, 0.0, 0.01]], goal=goal, obj=obj)
    np.testing.assert_allclose(reach.task_distance(moved), [0.01])
    assert reach.success(moved) == [True] and reach.task_distance(s) is d


def test_push_reward_is_the_sum_of_its_terms():
    q = Q_DEFAULT[None]
    s = WorldState(
        q,
        np.zeros((1, 7)),
        ee=np.array([[0.5, 0.0, 0.01]]),
        goal=np.array([[0.7, 0.0, 0.03]]),
        obj=np.array([[0.5, 0.0, 0.03]]),
        obj_quat=np.array([[1.0, 0, 0, 0]]),
    )
    a = np.zeros((1, 7))
    # ee to object: d = 0.02: r_dist = 2 / (1 + 0.04) = 1.923077; r_exact (0.02 < 0.15, dq = 0) = 1 + 1 = 2
    # object to goal: 0.2: r_push = 3 / (1 + 4) = 0.6
    # penalties: dq = 0, a = a_prev, q = q_def, lambda_l = 0 -> 0; ee z = 0.01 < 0.02: r_col = 4
    # reward = 2/1.04 + 2 + 0.6 - 4
    np.testing.assert_allclose(_push().reward(s, a, a), [2 / 1.04 + 2 + 0.6 - 4])
    np.testing.assert_array_equal(_push().success(s), [False])  # object 0.2 m from the goal


def test_push_reach_terms_aim_behind_the_box():
    from dataclasses import replace

    task = _push()
    task.scales = replace(SCALES, push_approach_offset=0.05)
    s = WorldState(
        Q_DEFAULT[None],
        np.zeros((1, 7)),
        ee=np.array([[0.45, 0.0, 0.03]]),  # 5 cm behind the box, the goal 20 cm ahead of it
        goal=np.array([[0.7, 0.0, 0.03]]),
        obj=np.array([[0.5, 0.0, 0.03]]),
        obj_quat=np.array([[1.0, 0, 0, 0]]),
    )
    terms = task.reward_terms(s, np.zeros((1, 7)), np.zeros((1, 7)))
    # at the approach point: r_dist = lambda_r = 2, r_exact = 1 + 1 (still) = 2
    np.testing.assert_allclose([terms["distance"][0], terms["exact"][0]], [2.0, 2.0])
    task.scales = replace(task.scales, exact_stillness=0.0)  # no stillness bonus: r_exact = lambda_eps = 1
    assert task.reward_terms(s, np.zeros((1, 7)), np.zeros((1, 7)))["exact"][0] == 1.0


def test_push_goals_keep_their_distance_from_the_object():
    task = _push()
    rng = np.random.default_rng(0)
    start = task.sample_start(rng, 200)
    assert np.all(np.linalg.norm(start.goal[:, :2] - start.obj[:, :2], axis=1) >= 0.1)
    assert np.all((start.obj[:, :2] >= [0.4, -0.15]) & (start.obj[:, :2] <= [0.6, 0.15]))
    assert np.all((start.goal[:, :2] >= [0.35, -0.25]) & (start.goal[:, :2] <= [0.7, 0.25]))
    np.testing.assert_array_equal(start.obj[:, 2], 0.03)
    np.testing.assert_array_equal(start.q, np.tile(Q_DEFAULT, (200, 1)))  # init_noise 0


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_initial_configuration_noise(noise):
    task = Reach(SCALES, 0.03, [0.3, -0.3, 0.2], [0.7, 0.3, 0.6], init_noise=noise)
    start = task.sample_start(np.random.default_rng(1), 500)
    deviation = np.abs(start.q - Q_DEFAULT)
    assert deviation.max() <= noise
    if noise:
        assert deviation.max() > 0.9 * noise
    assert np.all((start.goal >= [0.3, -0.3, 0.2]) & (start.goal <= [0.7, 0.3, 0.6]))


def test_reward_terms_are_named_and_sum_to_the_reward():
    rng = np.random.default_rng(5)
    for task in (_reach(), _push()):
        s = WorldState(
            q=rng.normal(size=(4, 7)),
            dq=rng.normal(size=(4, 7)),
            ee=rng.uniform(0, 0.5, (4, 3)),
            goal=rng.uniform(0, 0.5, (4, 3)),
            obj=rng.uniform(0, 0.5, (4, 3)),
            obj_quat=np.tile([1.0, 0, 0, 0], (4, 1)),
        )
        a, a_previous = rng.uniform(-1, 1, (4, 7)), rng.uniform(-1, 1, (4, 7))
        terms = task.reward_terms(s, a, a_previous)
        assert tuple(terms) == task.reward_names
        np.testing.assert_allclose(sum(terms.values()), task.reward(s, a, a_previous), rtol=0, atol=1e-12)
        for name in ("velocity", "smoothness", "neutral", "limit"):
            assert np.all(terms[name] <= 0), name  # penalties enter with their sign


def test_chained_boxes_start_where_they_stopped_unless_the_rule_starts_them_afresh():
    """Push.next_objects, the chaining rule of evaluation (and of training with task.chain_episodes):
    a box that moved and stayed in the goal area (+ margin) starts there; one that did not move, left
    the area, fell off the table or has no position yet starts afresh."""
    push = _push()
    push.area_margin = 0.1
    start = np.tile([0.5, 0.0, 0.03], (5, 1))
    end = np.array(
        [
            [0.62, 0.1, 0.01],  # moved, inside: kept (at the box's resting height)
            [0.5, 0.005, 0.03],  # moved 5 mm < 1 cm
            [0.85, 0.0, 0.03],  # 15 cm beyond the goal area's x = 0.7
            [0.62, 0.1, 0.03],  # fell off the table
            [np.nan, np.nan, np.nan],  # a world whose physics blew up
        ]
    )
    lost = np.array([False, False, False, True, False])
    fresh = push.sample_object(np.random.default_rng(3), 5)
    objects = push.next_objects(np.random.default_rng(3), start, end, lost)
    np.testing.assert_allclose(objects[0], [0.62, 0.1, 0.03])
    np.testing.assert_allclose(objects[1:], fresh[1:])
    assert push.next_objects(np.random.default_rng(3), start, end + [0.05, 0, 0], lost)[2].tolist() == fresh[2].tolist()
