"""Unit tests for pipeline.metrics on small hand-built inputs (answers worked out in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.metrics import (
    accuracy_cm,
    constraint_violations,
    ecv,
    ecv_breakdown,
    er_final,
    final_distances,
    nte,
    ote,
    success_rate,
)
from pipeline.robot.limits import CONSTRAINTS, JOINT, N_JOINTS, Q_DEFAULT

DT = 1e-3  # 1 kHz: small enough that jerk can be violated without violating acceleration


def quiet(n=2, t=3):
    """N worlds resting at the default pose: violates nothing."""
    q = np.broadcast_to(Q_DEFAULT, (n, t, N_JOINTS)).copy()
    return q, np.zeros((n, t, N_JOINTS)), np.zeros((n, t, N_JOINTS))


def only(name, world0=True):
    """Expected flags for 2 worlds: `name` set in world 0 only, everything else clear."""
    return {c: [c == name and world0, False] for c in CONSTRAINTS}


def as_lists(flags):
    return {name: flags[name].tolist() for name in flags}


# --------------------------------------------------------------------------- constraint_violations


def test_quiet_trajectory_violates_nothing_and_keys_follow_constraints():
    flags, _ = constraint_violations(*quiet(), DT)
    assert list(flags) == list(CONSTRAINTS)
    for value in flags.values():
        assert value.dtype == bool and value.shape == (2,)
    assert as_lists(flags) == only(None)


def test_joint_position_upper_and_lower():
    # Joint 4's upper limit is q_max[3] = -0.0698: 1e-4 above it is out, exactly on it is in (strict >).
    q, dq, tau = quiet()
    q[0, 1, 3] = JOINT.q_max[3] + 1e-4
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("joint_position")
    q[0, 1, 3] = JOINT.q_max[3]
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)
    # Joint 6's lower limit q_min[5] = -0.0175: 1e-4 below is out, 1e-4 above is in.
    q, dq, tau = quiet()
    q[0, 2, 5] = JOINT.q_min[5] - 1e-4
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("joint_position")
    q[0, 2, 5] = JOINT.q_min[5] + 1e-4
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_joint_velocity():
    # Joint 5 held at a constant |dq| (constant, so no acceleration): dq_max[4] = 2.61.
    q, dq, tau = quiet()
    dq[0, :, 4] = -(JOINT.dq_max[4] + 1e-3)  # 2.611 > 2.61
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("joint_velocity")
    dq[0, :, 4] = -(JOINT.dq_max[4] - 1e-3)  # 2.609 < 2.61
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_joint_acceleration():
    # Joint 2 (ddq_max[1] = 7.5 rad/s^2) ramps dq = [0, x, 2x]: acceleration x/dt, second difference
    # (2x - x) - (x - 0) = 0 exactly, so no jerk.
    q, dq, tau = quiet()
    dq[0, :, 1] = np.arange(3) * 0.0076  # 0.0076 / 1e-3 = 7.6 > 7.5
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("joint_acceleration")
    dq[0, :, 1] = np.arange(3) * 0.0074  # 7.4 < 7.5
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_joint_jerk():
    # Joint 1 (dddq_max[0] = 7500, ddq_max[0] = 15): dq = [0, x, 0] has accelerations +-x/dt and
    # second difference -2x, jerk 2x/dt^2.
    q, dq, tau = quiet()
    dq[0, 1, 0] = 0.004  # jerk 0.008 / 1e-6 = 8000 > 7500; acceleration 4 < 15
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("joint_jerk")
    dq[0, 1, 0] = 0.0037  # jerk 7400 < 7500
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_torque_at_the_clamp_counts():
    # Joint 6 (tau_max[5] = 12 Nm), constant torque so no torque rate.
    q, dq, tau = quiet()
    for value in (JOINT.tau_max[5], -JOINT.tau_max[5], JOINT.tau_max[5] * (1 - 1e-6)):
        tau[0, :, 5] = value  # exactly at the clamp, either sign, or at the tolerance: violation
        assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("torque")
    tau[0, :, 5] = JOINT.tau_max[5] * (1 - 1e-5)  # 11.99988 < 11.999988: inside
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_torque_rate():
    # Joint 3 (dtau_max[2] = 1000 Nm/s): tau = [0, x, 2x], rate x/dt, far below 87 Nm.
    q, dq, tau = quiet()
    tau[0, :, 2] = np.arange(3) * 1.1  # 1.1 / 1e-3 = 1100 > 1000
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only("torque_rate")
    tau[0, :, 2] = np.arange(3) * 0.9  # 900 < 1000
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_episode_start_does_not_difference_against_nothing():
    # A first tick of dq = 2 and tau = 50 would be huge jumps from zero, but at episode start there is
    # no previous tick: constant signals inside the step violate nothing.
    q, dq, tau = quiet(t=2)
    dq[0, :, 0] = 2.0
    tau[0, :, 0] = 50.0
    assert as_lists(constraint_violations(q, dq, tau, DT)[0]) == only(None)


def test_history_carries_differences_across_steps():
    # Step 1 ends at dq = 0, step 2 starts at 0.0076 on joint 2: acceleration 7.6 > 7.5 at the boundary.
    q, dq, tau = quiet(t=2)
    _, hist = constraint_violations(q, dq, tau, DT)
    dq2 = dq.copy()
    dq2[:, :, 1] = 0.0076  # both worlds; constant inside the step
    # Second difference at the boundary: (0.0076 - 0) - (0 - 0) = 0.0076 -> jerk 7600 > dddq_max[1] = 3750.
    flags, _ = constraint_violations(q, dq2, tau, DT, history=hist)
    assert flags["joint_acceleration"].tolist() == [True, True]
    assert flags["joint_jerk"].tolist() == [True, True]
    # Without history the same step is constant, hence clean.
    flags, _ = constraint_violations(q, dq2, tau, DT)
    assert not flags["joint_acceleration"].any() and not flags["joint_jerk"].any()


def test_jerk_needs_two_ticks_of_history_with_one_tick_steps():
    # Three one-tick steps dq = [0], [0.004], [0] on joint 1: the jerk (8000 > 7500, see test_joint_jerk)
    # only shows in the third call, which needs both remembered ticks.
    q, dq, tau = quiet(n=1, t=1)
    seen = []
    hist = None
    for value in (0.0, 0.004, 0.0):
        dq[0, 0, 0] = value
        flags, hist = constraint_violations(q, dq, tau, DT, history=hist)
        seen.append(bool(flags["joint_jerk"][0]))
        assert not flags["joint_acceleration"].any()  # 4 rad/s^2 < 15
    assert seen == [False, False, True]


def test_fresh_mask_ignores_history_of_those_worlds_only():
    q, dq, tau = quiet(t=2)
    tau[:, :, 2] = 5.0
    _, hist = constraint_violations(q, dq, tau, DT)
    tau2 = np.zeros_like(tau)  # drop of 5 Nm in one tick: 5000 Nm/s > 1000 at the boundary
    fresh = np.array([True, False])
    flags, hist = constraint_violations(q, dq, tau2, DT, history=hist, fresh=fresh)
    assert flags["torque_rate"].tolist() == [False, True]
    # The fresh world's history now starts from its new episode: a further jump flags both worlds.
    tau3 = np.full_like(tau, 5.0)
    flags, _ = constraint_violations(q, dq, tau3, DT, history=hist, fresh=np.array([False, False]))
    assert flags["torque_rate"].tolist() == [True, True]


def test_history_is_a_copy_of_the_inputs():
    q, dq, tau = quiet(t=2)
    _, hist = constraint_violations(q, dq, tau, DT)
    dq[:] = 1.0  # caller reuses its buffer for the next step
    tau[:] = 1.0
    assert not hist["dq"].any() and not hist["tau"].any()


def test_non_finite_values_count_as_violations():
    q, dq, tau = quiet()
    dq[0, 1, 3] = np.nan
    flags, _ = constraint_violations(q, dq, tau, DT)
    assert flags["joint_velocity"].tolist() == [True, False]
    assert flags["joint_acceleration"].tolist() == [True, False]
    q, dq, tau = quiet()
    q[0, 0, 0] = np.inf
    tau[0, 0, 0] = np.nan
    flags, _ = constraint_violations(q, dq, tau, DT)
    assert flags["joint_position"].tolist() == [True, False]
    assert flags["torque"].tolist() == [True, False]


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda a: dict(a, q=a["q"][..., :6]), "q must have shape"),
        (lambda a: dict(a, q=a["q"][0]), "q must have shape"),
        (lambda a: dict(a, dq=a["dq"][:, :2]), "share one shape"),
        (lambda a: dict(a, tau=a["tau"][:1]), "share one shape"),
        (lambda a: dict(a, dt=0.0), "dt"),
        (lambda a: dict(a, dt=float("nan")), "dt"),
        (lambda a: dict(a, fresh=np.array([True, False, True])), "fresh"),
        (lambda a: dict(a, fresh=np.array([1, 0])), "fresh"),
        (lambda a: dict(a, history={"dq": np.zeros((2, 2, 7))}), "history"),
        (
            lambda a: dict(
                a, history={"dq": np.zeros((3, 2, 7)), "tau": np.zeros((3, 1, 7)), "ticks": np.zeros(3, int)}
            ),
            r"history\['dq'\]",
        ),
    ],
)
def test_constraint_violations_rejects_bad_shapes(change, match):
    q, dq, tau = quiet()
    args = change(dict(q=q, dq=dq, tau=tau, dt=DT))
    with pytest.raises(ValueError, match=match):
        constraint_violations(**args)


def reference_tick_flags(q, dq, tau, dt):
    """Per-tick flags (N, T) over a whole episode, written as plain loops, independent of the code."""
    n, t, j = q.shape
    out = {name: np.zeros((n, t), dtype=bool) for name in CONSTRAINTS}
    for w in range(n):
        for k in range(t):
            for i in range(j):
                if q[w, k, i] < JOINT.q_min[i] or q[w, k, i] > JOINT.q_max[i]:
                    out["joint_position"][w, k] = True
                if abs(dq[w, k, i]) > JOINT.dq_max[i]:
                    out["joint_velocity"][w, k] = True
                if abs(tau[w, k, i]) >= JOINT.tau_max[i] * (1 - 1e-6):
                    out["torque"][w, k] = True
                if k >= 1:
                    if abs(dq[w, k, i] - dq[w, k - 1, i]) / dt > JOINT.ddq_max[i]:
                        out["joint_acceleration"][w, k] = True
                    if abs(tau[w, k, i] - tau[w, k - 1, i]) / dt > JOINT.dtau_max[i]:
                        out["torque_rate"][w, k] = True
                if k >= 2:
                    d2 = (dq[w, k, i] - dq[w, k - 1, i]) - (dq[w, k - 1, i] - dq[w, k - 2, i])
                    if abs(d2) / (dt * dt) > JOINT.dddq_max[i]:
                        out["joint_jerk"][w, k] = True
    return out


@st.composite
def episodes(draw):
    """A short episode of N worlds cut into policy steps of varying length, near the limits."""
    n = draw(st.integers(1, 3))
    chunks = draw(st.lists(st.integers(1, 4), min_size=2, max_size=4))
    t = sum(chunks)
    dt = draw(st.sampled_from([1e-3, 1 / 120]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # Scales put each signal near its limit so that flags come out both ways.
    dq_scale = draw(st.sampled_from([0.2, 1.0, 2.5])) * dt * np.asarray(JOINT.ddq_max)
    q = Q_DEFAULT + rng.uniform(-1, 1, (n, t, N_JOINTS)) * draw(st.sampled_from([0.5, 3.0]))
    dq_offset = rng.uniform(-1, 1, (n, 1, N_JOINTS)) * np.asarray(JOINT.dq_max) * draw(st.sampled_from([0.5, 1.1]))
    dq = dq_offset + np.cumsum(rng.uniform(-1, 1, (n, t, N_JOINTS)) * dq_scale, axis=1)
    tau = rng.uniform(-1, 1, (n, t, N_JOINTS)) * np.asarray(JOINT.tau_max) * draw(st.sampled_from([0.01, 1.0]))
    if draw(st.booleans()):  # simulator clamp: some ticks sit exactly at the limit
        tau = np.clip(tau * 2, -np.asarray(JOINT.tau_max), np.asarray(JOINT.tau_max))
    return q, dq, tau, dt, chunks


@settings(max_examples=150, deadline=None)
@given(episodes())
def test_history_split_equals_one_call_and_reference(case):
    q, dq, tau, dt, chunks = case
    whole, _ = constraint_violations(q, dq, tau, dt)
    reference = reference_tick_flags(q, dq, tau, dt)
    merged = {name: np.zeros(q.shape[0], dtype=bool) for name in CONSTRAINTS}
    hist, start = None, 0
    for size in chunks:
        part = slice(start, start + size)
        flags, hist = constraint_violations(q[:, part], dq[:, part], tau[:, part], dt, history=hist)
        for name in CONSTRAINTS:
            # Each step's flag is exactly "some tick of this step violates" on the whole trajectory.
            np.testing.assert_array_equal(flags[name], reference[name][:, part].any(axis=1), err_msg=name)
            merged[name] |= flags[name]
        start += size
    for name in CONSTRAINTS:
        np.testing.assert_array_equal(merged[name], whole[name], err_msg=name)


@settings(max_examples=60, deadline=None)
@given(episodes(), st.integers(0, 2**32 - 1))
def test_fresh_worlds_behave_as_episode_start(case, seed):
    q, dq, tau, dt, chunks = case
    n, first = q.shape[0], chunks[0]
    fresh = np.random.default_rng(seed).random(n) < 0.5
    _, hist = constraint_violations(q[:, :first], dq[:, :first], tau[:, :first], dt)
    rest = slice(first, None)
    got, _ = constraint_violations(q[:, rest], dq[:, rest], tau[:, rest], dt, history=hist, fresh=fresh)
    restarted, _ = constraint_violations(q[:, rest], dq[:, rest], tau[:, rest], dt)
    continued, _ = constraint_violations(q[:, rest], dq[:, rest], tau[:, rest], dt, history=hist)
    for name in CONSTRAINTS:
        np.testing.assert_array_equal(got[name], np.where(fresh, restarted[name], continued[name]), err_msg=name)


# --------------------------------------------------------------------------- trajectory tables


def reach_table():
    """Three reach episodes; rows shuffled so that 'last row' must come from max step, not position.

    ep 0: last ee (0.01, 0, 0), goal 0          -> 0.01 m, success True
    ep 1: last ee (0, 0.03, 0.04), goal 0       -> 0.05 m, success False (True earlier: must be ignored)
    ep 2: last ee (0.5, 0.2, 0.3), goal (0.5, 0.2, 0.32) -> 0.02 m, success True
    Earlier rows sit 1 m away, so using a wrong row changes every answer.
    """
    rows = [
        # episode, step, ee, goal, success
        (0, 0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), False),
        (0, 2, (0.01, 0.0, 0.0), (0.0, 0.0, 0.0), True),
        (0, 1, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), False),
        (1, 1, (0.0, 0.03, 0.04), (0.0, 0.0, 0.0), False),
        (1, 0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), True),
        (2, 0, (1.5, 0.2, 0.3), (0.5, 0.2, 0.32), False),
        (2, 1, (0.5, 0.2, 0.3), (0.5, 0.2, 0.32), True),
    ]
    return pd.DataFrame(
        [
            {
                "episode": e,
                "step": s,
                "ee_x": ee[0],
                "ee_y": ee[1],
                "ee_z": ee[2],
                "goal_x": g[0],
                "goal_y": g[1],
                "goal_z": g[2],
                "success": ok,
            }
            for e, s, ee, g, ok in rows
        ]
    )


def test_success_rate_uses_each_episodes_last_row():
    # Last rows: ep0 True, ep1 False, ep2 True -> 2/3.
    assert success_rate(reach_table()) == pytest.approx(2 / 3)


def test_final_distances_reach():
    d = final_distances(reach_table())
    assert d.index.tolist() == [0, 1, 2]
    np.testing.assert_allclose(d.to_numpy(), [0.01, 0.05, 0.02], atol=1e-12)


def test_accuracy_successful_only_and_all():
    # Successful: (0.01 + 0.02) / 2 = 0.015 m = 1.5 cm. All: (0.01 + 0.05 + 0.02) / 3 = 0.02667 m = 2.667 cm.
    df = reach_table()
    assert accuracy_cm(df) == pytest.approx(1.5)
    assert accuracy_cm(df, successful_only=True) == pytest.approx(1.5)
    assert accuracy_cm(df, successful_only=False) == pytest.approx(8 / 3)


def test_accuracy_is_nan_when_nothing_succeeded():
    df = reach_table().assign(success=False)
    assert math.isnan(accuracy_cm(df))
    assert accuracy_cm(df, successful_only=False) == pytest.approx(8 / 3)


def test_success_accepts_zero_one_and_rejects_other_values():
    df = reach_table()
    assert success_rate(df.assign(success=df["success"].astype(int))) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="success"):
        success_rate(df.assign(success=df["success"].astype(int) * 2))
    with pytest.raises(ValueError, match="success"):
        success_rate(df.assign(success=["yes"] * len(df)))


def test_push_distance_is_object_to_goal():
    # ee sits on the goal, the object 0.06 / 0.08 away: distance sqrt(0.06^2 + 0.08^2) = 0.1 m = 10 cm.
    df = pd.DataFrame(
        {
            "episode": [0, 0],
            "step": [0, 1],
            "ee_x": [0.3, 0.3],
            "ee_y": [0.0, 0.0],
            "ee_z": [0.1, 0.1],
            "obj_x": [0.0, 0.36],
            "obj_y": [0.0, 0.08],
            "obj_z": [0.1, 0.1],
            "goal_x": [0.3, 0.3],
            "goal_y": [0.0, 0.0],
            "goal_z": [0.1, 0.1],
            "success": [False, False],
        }
    )
    np.testing.assert_allclose(final_distances(df).to_numpy(), [0.1], atol=1e-12)
    assert accuracy_cm(df, successful_only=False) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="obj_z"):
        final_distances(df.drop(columns="obj_z"))


def violation_table():
    # row 0: acceleration and jerk; row 3: torque. ECV = 2/4 = 0.5 (any, not the sum 3/4);
    # breakdown: acceleration, jerk, torque each 1/4, the rest 0.
    viol = {name: [False] * 4 for name in CONSTRAINTS}
    viol["joint_acceleration"][0] = viol["joint_jerk"][0] = viol["torque"][3] = True
    df = pd.DataFrame({"episode": [0] * 4, "step": range(4), "violation": [True, False, False, True]})
    for name, values in viol.items():
        df[f"viol_{name}"] = values
    return df


def test_ecv_and_breakdown():
    df = violation_table()
    assert ecv(df) == pytest.approx(0.5)
    expected = {name: 0.0 for name in CONSTRAINTS}
    expected.update(joint_acceleration=0.25, joint_jerk=0.25, torque=0.25)
    assert ecv_breakdown(df) == pytest.approx(expected)
    assert list(ecv_breakdown(df)) == list(CONSTRAINTS)


def test_ecv_missing_columns():
    df = violation_table()
    with pytest.raises(ValueError, match="violation"):
        ecv(df.drop(columns="violation"))
    with pytest.raises(ValueError, match="viol_torque_rate"):
        ecv_breakdown(df.drop(columns="viol_torque_rate"))
    with pytest.raises(ValueError, match="violation"):
        ecv(df.assign(violation=[True, None, False, True]))


def nte_table():
    return pd.DataFrame(
        {
            "episode": [0, 0],
            "step": [0, 1],
            "target_0": [0.5, -1.0],
            "target_1": [4.0, 10.0],
            "next_feedback_0": [0.0, 0.0],
            "next_feedback_1": [6.0, 9.0],
        }
    )


def test_nte_two_dims():
    # ranges: [1 - (-1), 10 - 0] = [2, 10]
    # row 0: |0.5 - 0| / 2 = 0.25, |4 - 6| / 10 = 0.2
    # row 1: |-1 - 0| / 2 = 0.5,  |10 - 9| / 10 = 0.1
    # mean = (0.25 + 0.2 + 0.5 + 0.1) / 4 = 0.2625
    assert nte(nte_table(), [-1.0, 0.0], [1.0, 10.0]) == pytest.approx(0.2625)


def test_nte_malformed():
    df = nte_table()
    with pytest.raises(ValueError, match="next_feedback_1"):
        nte(df.drop(columns="next_feedback_1"), [-1.0, 0.0], [1.0, 10.0])
    with pytest.raises(ValueError, match="2 target_"):
        nte(df, [-1.0], [1.0])  # bounds of a 1-D space for a 2-D table
    with pytest.raises(ValueError, match="target_2"):
        nte(df, [-1.0, 0.0, 0.0], [1.0, 10.0, 1.0])
    with pytest.raises(ValueError, match="v_max > v_min"):
        nte(df, [-1.0, 10.0], [1.0, 10.0])
    with pytest.raises(ValueError, match="1-D"):
        nte(df, [[-1.0, 0.0]], [[1.0, 10.0]])


def trajectory(episode, steps, q_offset=0.0, ee_offset=(0.0, 0.0, 0.0)):
    """q_j = 0.1 * step + 0.01 * j (+ offset); ee = (0.1 * step, 0, 0.4) (+ offset)."""
    rows = []
    for s in steps:
        row = {"episode": episode, "step": s}
        row.update({f"q_{j}": 0.1 * s + 0.01 * j + q_offset for j in range(N_JOINTS)})
        row.update(ee_x=0.1 * s + ee_offset[0], ee_y=ee_offset[1], ee_z=0.4 + ee_offset[2])
        rows.append(row)
    return pd.DataFrame(rows)


def test_ote_constant_offsets_per_episode_and_row_order():
    # ep 0 sim = real + 0.02 rad on every joint, ee + (0.03, 0.04, 0) -> 0.05 m;
    # ep 1 sim = real + 0.04 rad, ee + (0, 0, 0.01)                  -> 0.01 m.
    # Same row counts: OTE = (0.02 + 0.04) / 2 = 0.03 rad, (0.05 + 0.01) / 2 = 0.03 m.
    real = pd.concat([trajectory(0, range(3)), trajectory(1, range(3))], ignore_index=True)
    sim = pd.concat([trajectory(0, range(3), 0.02, (0.03, 0.04, 0.0)), trajectory(1, range(3), 0.04, (0, 0, 0.01))])
    sim = sim.sample(frac=1.0, random_state=0)  # order must not matter
    rad, metres = ote(real, sim)
    assert rad == pytest.approx(0.03)
    assert metres == pytest.approx(0.03)
    assert ote(real, real) == (0.0, 0.0)


def test_ote_time_shifted_replay():
    # sim lags real by one step: sim(step s) = real(step s - 1) for s = 1, 2, 3. Common steps 1, 2.
    # q and ee_x both move 0.1 per step, so |q_sim - q_real| = 0.1 rad and the ee distance 0.1 m.
    real = trajectory(0, range(3))
    sim = trajectory(0, range(3)).assign(step=lambda d: d["step"] + 1)
    with pytest.raises(ValueError, match="allow_partial"):
        ote(real, sim)
    rad, metres = ote(real, sim, allow_partial=True)
    assert rad == pytest.approx(0.1)
    assert metres == pytest.approx(0.1)


def test_ote_malformed():
    real = trajectory(0, range(3))
    with pytest.raises(ValueError, match="q_6"):
        ote(real, real.drop(columns="q_6"))
    with pytest.raises(ValueError, match="duplicate"):
        ote(pd.concat([real, real]), real)
    with pytest.raises(TypeError):
        ote(real, real.to_numpy())


def test_er_final():
    train = pd.DataFrame({"frames": [100, 200, 300, 400], "er_mean": [1.0, 2.0, 3.0, 10.0]})
    assert er_final(train) == 10.0
    assert er_final(train, last=2) == pytest.approx(6.5)  # (3 + 10) / 2
    assert er_final(train, last=10) == pytest.approx(4.0)  # (1 + 2 + 3 + 10) / 4: all rows
    with pytest.raises(ValueError, match="last"):
        er_final(train, last=0)
    with pytest.raises(ValueError, match="er_mean"):
        er_final(train.drop(columns="er_mean"))


def test_missing_columns_are_named():
    df = reach_table()
    with pytest.raises(ValueError, match="goal_z"):
        final_distances(df.drop(columns="goal_z"))
    with pytest.raises(ValueError, match="success"):
        accuracy_cm(df.drop(columns="success"))
    with pytest.raises(ValueError, match="step"):
        success_rate(df.drop(columns="step"))
    with pytest.raises(ValueError, match="duplicate"):
        success_rate(pd.concat([df, df]))


def test_empty_tables_give_nan():
    for empty in (reach_table().iloc[:0], pd.DataFrame()):
        assert math.isnan(success_rate(empty))
        assert math.isnan(accuracy_cm(empty))
        assert math.isnan(accuracy_cm(empty, successful_only=False))
        assert len(final_distances(empty)) == 0
    for empty in (violation_table().iloc[:0], pd.DataFrame()):
        assert math.isnan(ecv(empty))
        assert all(math.isnan(v) for v in ecv_breakdown(empty).values())
    for empty in (nte_table().iloc[:0], pd.DataFrame()):
        assert math.isnan(nte(empty, [-1.0, 0.0], [1.0, 10.0]))
    for empty in (trajectory(0, []).reindex(columns=trajectory(0, [0]).columns), pd.DataFrame()):
        assert all(math.isnan(v) for v in ote(empty, empty))
    for empty in (pd.DataFrame({"er_mean": []}), pd.DataFrame()):
        assert math.isnan(er_final(empty))
    # An empty table with the wrong columns is still malformed.
    with pytest.raises(ValueError, match="goal_x"):
        final_distances(reach_table().iloc[:0].drop(columns="goal_x"))
