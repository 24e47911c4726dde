"""The single world's fast paths equal their general counterparts bit for bit: the kinematics' N = 1
path, envs/single.py's constraint flags and the backend's direct Batch call (the single Gymnasium env
steps with all three)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import metrics
from pipeline.envs.single import ConstraintFlags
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
        flags_fast, history_fast = fast(q, dq, tau, dt, history=history_fast, fresh=fresh if step % 3 else None)
        flags_ref, history_ref = metrics.constraint_violations(
            q, dq, tau, dt, history=history_ref, fresh=fresh if step % 3 else None
        )
        assert list(flags_fast) == list(flags_ref) == list(CONSTRAINTS)
        for name in CONSTRAINTS:
            np.testing.assert_array_equal(flags_fast[name], flags_ref[name], err_msg=f"{name} at step {step}")
            assert flags_fast[name].dtype == bool and flags_fast[name].shape == (1,)
            counts[name] += int(flags_ref[name][0])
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
