"""The single world's fast paths equal their general counterparts bit for bit: the kinematics' N = 1
path, envs/single.py's constraint flags and the backend's direct Batch call (the single Gymnasium env
steps with all three)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import metrics
from pipeline.envs.single import ConstraintFlags, RewardTerms
from pipeline.envs.tasks import WorldState
from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.limits import CONSTRAINTS, JOINT
from pipeline.robot.model import load_scene


def test_single_world_kinematics_is_the_batched_kinematics_bit_for_bit():
    kinematics = PandaKinematics(load_scene("reach", 1 / 120))
    rng = np.random.default_rng(0)
    qs = np.concatenate(
        [
            rng.uniform(JOINT.q_min, JOINT.q_max, (500, 7)),
            rng.uniform(-10, 10, (100, 7)),
            np.zeros((1, 7)),
            np.array([JOINT.q_min, JOINT.q_max]),
        ]
    )
    batched = kinematics(qs)
    for i, q in enumerate(qs):
        one = kinematics(q[None])
        for field in ("position", "rotation", "jacobian"):
            np.testing.assert_array_equal(
                getattr(one, field), getattr(batched, field)[i : i + 1], err_msg=f"{field} of row {i}"
            )
        assert one.position.shape == (1, 3) and one.rotation.shape == (1, 3, 3) and one.jacobian.shape == (1, 6, 7)
    # A 1-D configuration and float32 input take the batched path's shapes and values as before.
    np.testing.assert_array_equal(kinematics(qs[3]).jacobian, batched.jacobian[3:4])
    np.testing.assert_array_equal(
        kinematics(qs[3:4].astype(np.float32)).position,
        kinematics(np.repeat(qs[3:4].astype(np.float32), 2, axis=0)).position[:1],
    )


def _ticks(rng, t: int, scale: float):
    """One policy step's (1, t, 7) q, dq, tau, near and beyond the limits by `scale`."""
    q = rng.uniform(JOINT.q_min, JOINT.q_max, (1, t, 7)) * rng.choice([1.0, scale], (1, t, 7), p=[0.9, 0.1])
    dq = rng.uniform(-1, 1, (1, t, 7)) * JOINT.dq_max * scale
    tau = rng.uniform(-1, 1, (1, t, 7)) * JOINT.tau_max * scale
    return q, dq, tau


@pytest.mark.parametrize("t", [1, 2, 3, 17])
def test_single_world_constraint_flags_are_metrics_flags(t):
    fast, rng = ConstraintFlags(), np.random.default_rng(t)
    dt = 1 / 120 if t <= 3 else 1 / 1000
    history_fast = history_ref = None
    counts = {name: 0 for name in CONSTRAINTS}
    for step in range(400):
        # Small steps (few violations), large ones (many), a fresh episode now and then, and non-finite values.
        q, dq, tau = _ticks(rng, t, scale=rng.choice([0.01, 0.3, 1.02, 1.5]))
        if step % 37 == 5:
            dq[0, -1, 2] = np.nan
        if step % 53 == 7:
            tau[0, 0, 4] = np.inf
        fresh = np.array([step % 11 == 0])
        if step % 7 == 3:  # a history the fast path did not return itself (a restored checkpoint's)
            history_fast = {key: value.copy() for key, value in history_fast.items()}
        flags_fast, history_fast = fast(q, dq, tau, dt, history=history_fast, fresh=fresh if step % 3 else None)
        flags_ref, history_ref = metrics.constraint_violations(
            q, dq, tau, dt, history=history_ref, fresh=fresh if step % 3 else None
        )
        assert list(flags_fast) == list(flags_ref) == list(CONSTRAINTS)
        for name in CONSTRAINTS:
            np.testing.assert_array_equal(flags_fast[name], flags_ref[name], err_msg=f"{name} at step {step}")
            assert flags_fast[name].dtype == bool and flags_fast[name].shape == (1,)
            counts[name] += int(flags_ref[name][0])
        expected_bools = [bool(flags_ref[name][0]) for name in CONSTRAINTS]
        assert fast.as_bools(flags_fast) == fast.as_bools(flags_ref) == expected_bools
        for key in ("dq", "tau", "ticks"):
            np.testing.assert_array_equal(history_fast[key], history_ref[key], err_msg=key)
            assert history_fast[key].dtype == history_ref[key].dtype
    if t == 2:  # the training simulation's clock: every flag seen both ways
        assert all(0 < count < 400 for count in counts.values()), counts


def test_constraint_flags_of_several_worlds_are_metrics_own():
    q, dq, tau = (np.zeros((3, 2, 7)) for _ in range(3))
    flags, history = ConstraintFlags()(q, dq, tau, 1 / 120)
    reference, _ = metrics.constraint_violations(q, dq, tau, 1 / 120)
    assert all(np.array_equal(flags[k], reference[k]) for k in CONSTRAINTS) and history["dq"].shape == (3, 2, 7)


def _states(rng, task, n: int):
    """n one-world states and actions: typical ones, a few at the joint limits, the goal or box reached
    (the exact term on), the hand low (collision), a box on its goal, and non-finite values."""
    for i in range(n):
        q = rng.uniform(JOINT.q_min, JOINT.q_max, (1, 7))
        dq = rng.uniform(-2, 2, (1, 7)) * rng.choice([1.0, 1e-3, 0.0])
        ee = rng.uniform([0.2, -0.4, 0.0], [0.8, 0.4, 0.6], (1, 3))
        goal = rng.uniform([0.3, -0.3, 0.025], [0.7, 0.3, 0.3], (1, 3))
        obj = rng.uniform([0.3, -0.3, 0.025], [0.7, 0.3, 0.03], (1, 3)) if task.has_object else None
        if i % 5 == 1:
            q[0, i % 7] = (JOINT.q_min if i % 2 else JOINT.q_max)[i % 7]
        if i % 4 == 2:  # within reach of the goal (reach) or of the box's approach point (push)
            ee = goal + rng.normal(0, 0.01, (1, 3)) if obj is None else obj + rng.normal(0, 0.01, (1, 3))
        if obj is not None and i % 9 == 3:
            obj = goal.copy()  # on its goal: the approach direction's norm is 0
        if i % 31 == 7:
            (dq if i % 2 else q)[0, i % 7] = [np.nan, np.inf, -np.inf][i % 3]
        a, a_previous = rng.uniform(-1, 1, (2, 1, 7)) * rng.choice([1.0, 0.0])
        quat = None if obj is None else np.array([[1.0, 0.0, 0.0, 0.0]])
        yield WorldState(q, dq, ee, goal, obj, quat), a, a_previous


@pytest.mark.parametrize(
    "overrides", [["task=reach"], ["task=push"], ["task=push", "task.rewards.exact_stillness=0.3"]], ids=str
)
def test_single_world_reward_terms_are_the_tasks_bit_for_bit(overrides):
    from pipeline.compose import load_config
    from pipeline.envs.factory import make_task

    task = make_task(load_config(overrides))
    fast, rng = RewardTerms(task), np.random.default_rng(1)
    exact_on = 0
    for state, a, a_previous in _states(rng, task, 3000):
        terms = fast(state, a, a_previous)
        expected = task.reward_terms(WorldState(state.q, state.dq, state.ee, state.goal, state.obj), a, a_previous)
        assert list(terms) == list(expected) == list(task.reward_names)
        for name, value in expected.items():
            assert terms[name].shape == (1,) and terms[name].dtype == np.float64
            np.testing.assert_array_equal(terms[name], value, err_msg=name)
            assert np.signbit(terms[name]) == np.signbit(value), name
        fast_terms, fast_sum = fast.reward_terms_and_sum(state, a, a_previous)
        task_terms, task_sum = task.reward_terms_and_sum(state, a, a_previous)
        assert fast_sum.shape == (1,) and fast_sum.dtype == np.float64
        np.testing.assert_array_equal(fast_sum, task_sum)
        np.testing.assert_array_equal(fast_sum, sum(expected.values()))
        assert np.signbit(fast_sum) == np.signbit(task_sum)
        assert list(fast_terms) == list(task_terms)
        exact_on += bool(expected["exact"][0] > 0)
    assert exact_on > 100  # the exact term seen on as well as off
    several = WorldState(
        *(
            np.repeat(x, 2, axis=0) if x is not None else None
            for x in (state.q, state.dq, state.ee, state.goal, state.obj, state.obj_quat)
        )
    )
    np.testing.assert_array_equal(
        fast(several, np.repeat(a, 2, 0), np.repeat(a_previous, 2, 0))["limit"],
        task.reward_terms(several, np.repeat(a, 2, 0), np.repeat(a_previous, 2, 0))["limit"],
    )


@pytest.mark.parametrize("task", ["reach", "push"])
def test_the_backends_direct_batch_call_is_batch_rollout(task, tmp_path, monkeypatch):
    """SimBackend._rollout calls mujoco.batch's C function itself from its second call on; the results
    are those of the public Batch.rollout, step for step."""
    from pipeline.compose import load_config
    from pipeline.envs import sim
    from pipeline.envs.factory import make_sim_env

    monkeypatch.chdir(tmp_path)  # MuJoCo's warnings file
    cfg = load_config([f"task={task}", "action_space=jv"])
    direct, public = make_sim_env(cfg, 3, 0), make_sim_env(cfg, 3, 0)

    def public_rollout(n_ticks, control):
        return public.backend.batch.rollout(n_ticks, control, record=sim.RECORDED)

    public.backend._rollout = public_rollout
    calls, wrapped = [], direct.backend.batch.rollout
    direct.backend.batch.rollout = lambda *args, **kwargs: calls.append(1) or wrapped(*args, **kwargs)
    try:
        direct.reset(), public.reset()
        rng = np.random.default_rng(0)
        for step in range(12):
            a = rng.uniform(-1, 1, (3, 7))
            r_direct, r_public = direct.step(a), public.step(a)
            np.testing.assert_array_equal(r_direct.obs, r_public.obs)
            np.testing.assert_array_equal(direct.backend.state, public.backend.state)
            np.testing.assert_array_equal(direct.backend.applied_tau, public.backend.applied_tau)
            if step == 5:
                mask = np.array([True, False, True])
                direct.reset(mask), public.reset(mask)
        assert len(calls) == 1  # the public call once (it sizes the records), the C call ever after
    finally:
        direct.close(), public.close()


@pytest.mark.parametrize("task", ["reach", "push"])
def test_one_worlds_stability_check_is_the_batched_one(task, tmp_path, monkeypatch):
    """SimBackend._unstable on Python floats for one world flags what the array test flags for N worlds."""
    from pipeline.compose import load_config
    from pipeline.envs.factory import make_sim_env

    monkeypatch.chdir(tmp_path)
    cfg = load_config([f"task={task}", "action_space=jv"])
    one, many = make_sim_env(cfg, 1, 0).backend, make_sim_env(cfg, 64, 0).backend
    rng = np.random.default_rng(2)
    try:
        nq, nv = many.qpos.shape[1], many.qvel.shape[1]
        many.qpos[:] = rng.uniform(-3, 3, (64, nq))
        many.qvel[:] = rng.uniform(-1.2, 1.2, (64, nv)) * many.max_joint_speed
        for i, value in enumerate([np.nan, np.inf, -np.inf] * 6):
            (many.qpos if i % 2 else many.qvel)[i + 4, i % (nq if i % 2 else nv)] = value
        expected = many._unstable()
        assert 0 < expected.sum() < 64
        for i in range(64):
            one.qpos[:], one.qvel[:] = many.qpos[i], many.qvel[i]
            flag = one._unstable()
            assert flag.shape == (1,) and flag.dtype == bool and flag[0] == expected[i], i
    finally:
        one.close(), many.close()


def test_one_worlds_observation_bound_check_is_the_batched_one():
    """PandaVecEnv._out_of_bounds on Python floats for one world flags what the array test flags for N."""
    from types import SimpleNamespace

    from pipeline.envs.vec_env import OBSERVATION_BOUND, PandaVecEnv

    rng = np.random.default_rng(3)
    obs = rng.uniform(-2, 2, (64, 33)) * np.where(rng.random((64, 1)) < 0.2, OBSERVATION_BOUND, 1.0)
    reward = rng.uniform(-5, 5, 64)
    for i, value in enumerate([np.nan, np.inf, -np.inf, OBSERVATION_BOUND, -OBSERVATION_BOUND] * 3):
        (obs[i + 2] if i % 2 else reward[i + 2 : i + 3])[i % 33 if i % 2 else 0] = value
    many, one = SimpleNamespace(n_worlds=64), SimpleNamespace(n_worlds=1)
    expected = PandaVecEnv._out_of_bounds(many, obs, reward)
    assert 0 < expected.sum() < 64
    for i in range(64):
        flag = PandaVecEnv._out_of_bounds(one, obs[i : i + 1], reward[i : i + 1])
        assert flag.shape == (1,) and flag.dtype == bool and flag[0] == expected[i], i
