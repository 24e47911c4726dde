"""The 13 action spaces without a simulator: scaling, integrators, resets, joint targets, IK, rotations.

Feedback is built by hand: q, dq, tau chosen here, the end-effector state from PandaKinematics (which
needs only the MuJoCo model, checked against MuJoCo and Pinocchio in test_robot_model.py). Expected
values are written from the datasheet limits (pipeline/robot/limits.py's sources) and each space's domain
and order, not read back from the code under test.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.compose import load_config
from pipeline.control import ik, rotations
from pipeline.control.action_spaces import (
    ACTION_SPACE_NAMES,
    SPACES,
    ActionSpace,
    Feedback,
    JointCommand,
    JointVelocity,
    MultiStepIntegrator,
)
from pipeline.control.targets import JointTargets
from pipeline.envs.factory import make_action_space
from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.limits import JOINT, N_JOINTS, Q_DEFAULT
from pipeline.robot.model import load_scene

KIN = PandaKinematics(load_scene("reach", 1 / 120))
DT = 1 / 60  # policy period (conf/sim/train.yaml: policy_hz 60)
DELTA_SPACES = [n for n in ACTION_SPACE_NAMES if n.startswith(("oi_", "mi_"))]
ONE_STEP = [n for n in DELTA_SPACES if n.startswith("oi_")]
MULTI_STEP = [n for n in DELTA_SPACES if n.startswith("mi_")]
PROPERTY = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Cartesian limits from the datasheet: translation, rotation.
V_CART = np.array([1.7] * 3 + [2.5] * 3)
A_CART = np.array([13.0] * 3 + [25.0] * 3)
CP_BOX = (np.array([0.2, -0.6, 0.0]), np.array([0.8, 0.6, 0.8]))  # conf/action_space/*.yaml position_min/max
CP_MAX_TILT = np.radians(30.0)  # conf/action_space/cp.yaml max_tilt
JOINT_MAX_TILT = np.radians(20.0)  # the smallest bound of a joint space (oi_delta_jv.yaml, mi_delta_jv.yaml)


# Helpers --------------------------------------------------------------------------------------------
def _tilt_of(rotation: np.ndarray) -> np.ndarray:
    """The angle between each rotation's z axis and straight down, by the dot product."""
    return np.arccos(np.clip(-rotation[..., 2, 2], -1.0, 1.0))


def _tilting_axis_of(rotation: np.ndarray) -> np.ndarray:
    """The unit horizontal axis z x (-z_world) of one rotation, about which a positive turn uprights it."""
    axis = np.cross(rotation[:, 2], [0.0, 0.0, -1.0])
    return axis / np.linalg.norm(axis)


@functools.cache
def _config(name: str, *overrides: str):
    return load_config([f"action_space={name}", *overrides])


def space(name: str, *overrides: str) -> ActionSpace:
    return make_action_space(_config(name, *overrides))


def feedback(q, dq=None, tau=None) -> Feedback:
    q = np.atleast_2d(np.asarray(q, float))
    dq = np.zeros_like(q) if dq is None else np.atleast_2d(np.asarray(dq, float))
    tau = np.zeros_like(q) if tau is None else np.atleast_2d(np.asarray(tau, float))
    return Feedback(q, dq, tau, KIN(q))


def random_feedback(rng, n, spread=0.3, speed=0.1) -> Feedback:
    """Configurations around q_def with the end effector inside the cp target box and the tool within
    every space's tilt bound (a feasible cp target, and one no joint space's bound changes), slow motion."""
    q = np.empty((n, N_JOINTS))
    for i in range(n):
        while True:
            q[i] = np.clip(Q_DEFAULT + rng.uniform(-spread, spread, N_JOINTS), JOINT.q_min, JOINT.q_max)
            tool = KIN(q[i])
            inside = np.all((tool.position[0] > CP_BOX[0] + 0.01) & (tool.position[0] < CP_BOX[1] - 0.01))
            if inside and _tilt_of(tool.rotation[0]) < min(CP_MAX_TILT, JOINT_MAX_TILT) - 0.01:
                break
    return feedback(q, rng.uniform(-speed, speed, (n, N_JOINTS)), rng.uniform(-5, 5, (n, N_JOINTS)))


def test_random_feedback_is_within_every_default_tilt_bound():
    """random_feedback's tilt limit is below every space's default max_tilt, so no bound changes what the
    integrator tests check (a copy of the configs' smallest bound that drifted would fail here)."""
    bounds = [b for b in (getattr(space(n).base, "max_tilt", None) for n in ACTION_SPACE_NAMES) if b is not None]
    assert min(CP_MAX_TILT, JOINT_MAX_TILT) <= min(bounds) + 1e-12


def kind(name: str) -> tuple[str, str]:
    """(domain, order) of a space, as its base space declares them in the registry."""
    info = SPACES.describe(name)
    return info["domain"], info["order"]


def expected_limits(name: str, *overrides: str):
    """v_min, v_max of the space from the datasheet and the config fractions, by domain and order."""
    a = _config(name, *overrides).action_space
    expected = {
        ("joint", "position"): lambda: (np.asarray(JOINT.q_min), np.asarray(JOINT.q_max)),
        ("joint", "velocity"): lambda: (-a.velocity_fraction * JOINT.dq_max, a.velocity_fraction * JOINT.dq_max),
        ("joint", "torque"): lambda: (-a.torque_fraction * JOINT.tau_max, a.torque_fraction * JOINT.tau_max),
        ("cartesian", "velocity"): lambda: (-a.velocity_fraction * V_CART, a.velocity_fraction * V_CART),
        ("cartesian", "position"): lambda: (np.r_[a.position_min, -np.ones(6)], np.r_[a.position_max, np.ones(6)]),
    }
    return expected[kind(name)]()


def expected_step_bound(name: str, *overrides: str) -> np.ndarray:
    """c * (bound of dv/dt) * dt: joint position dq_max, joint velocity ddq_max, Cartesian velocity
    the Cartesian acceleration, Cartesian position the Cartesian velocity."""
    a = _config(name, *overrides).action_space
    rate = {
        ("joint", "position"): JOINT.dq_max,
        ("joint", "velocity"): JOINT.ddq_max,
        ("cartesian", "velocity"): A_CART,
        ("cartesian", "position"): np.r_[V_CART[:3], [2.5] * 6],
    }[kind(name)]
    return a.c * rate * DT


def expected_mode(name: str) -> str:
    """Joint spaces command their own order; Cartesian ones end in a joint velocity (IK)."""
    domain, order = kind(name)
    return order if domain == "joint" else "velocity"


def six_d_is_valid(x6: np.ndarray) -> bool:
    b1, b2 = x6[..., :3], x6[..., 3:6]
    return (
        np.allclose(np.linalg.norm(b1, axis=-1), 1, atol=1e-10)
        and np.allclose(np.linalg.norm(b2, axis=-1), 1, atol=1e-10)
        and np.allclose(np.sum(b1 * b2, axis=-1), 0, atol=1e-10)
    )


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """exp([w]x) for one rotation vector, written out independently of pipeline.control.rotations."""
    angle = np.linalg.norm(rotvec)
    if angle < 1e-15:
        return np.eye(3)
    k = rotvec / angle
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew


def elementary(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {
        0: np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        1: np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        2: np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def quaternion_matrix(quat) -> np.ndarray:
    w, x, y, z = np.asarray(quat) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


BASES = [n for n in ACTION_SPACE_NAMES if SPACES.describe(n)["variant"] == "base"]


def test_the_thirteen_spaces():
    assert sorted(ACTION_SPACE_NAMES) == sorted(
        ["jt", "jp", "jv", "cp", "cv"] + [p + b for p in ("oi_delta_", "mi_delta_") for b in ("jp", "jv", "cp", "cv")]
    )
    for name in ACTION_SPACE_NAMES:
        assert space(name).name == name


# s(a): [-1, 1] onto the limits ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ACTION_SPACE_NAMES)
def test_scale_maps_the_unit_box_onto_the_limits(name):
    sp = space(name)
    low, high = expected_limits(name)
    np.testing.assert_allclose(sp.limits()[0], low, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sp.limits()[1], high, rtol=0, atol=1e-12)
    k = sp.dim
    assert k == len(low)
    a = np.stack([-np.ones(k), np.ones(k), np.zeros(k), np.full(k, 0.5), np.full(k, -3.0), np.full(k, 3.0)])
    s = sp.base.scale(a)
    centre = expected_centre(name)
    np.testing.assert_allclose(s[0], low, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[1], high, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[2], centre, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[3], centre + 0.5 * (high - centre), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[4], low, rtol=0, atol=1e-12)  # out-of-range actions saturate
    np.testing.assert_allclose(s[5], high, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", BASES)
def test_scale_is_the_piecewise_map_bit_for_bit(name):
    """s(a) = centre + a * (v_max - centre where a >= 0, else centre - v_min), exactly (where both slopes
    are equal, scale skips the choice)."""
    sp = space(name)
    low, high = sp.limits()
    centre = sp.base.centre()
    a = np.random.default_rng(5).uniform(-1.5, 1.5, (200, sp.dim))
    a[:3] = [np.zeros(sp.dim), -np.zeros(sp.dim), np.full(sp.dim, np.nan)]
    clipped = np.clip(a, -1.0, 1.0)
    expected = centre + clipped * np.where(clipped >= 0, high - centre, centre - low)
    np.testing.assert_array_equal(sp.base.scale(a), expected)
    np.testing.assert_array_equal(np.signbit(sp.base.scale(a)), np.signbit(expected))


@pytest.mark.parametrize("name", BASES)
def test_spaces_without_integrator_target_s_of_a(name):
    sp = space(name)
    low, high = expected_limits(name)
    fb = random_feedback(np.random.default_rng(0), 3)
    sp.reset(fb)
    a = np.array([-np.ones(sp.dim), np.ones(sp.dim), np.zeros(sp.dim)])
    command, v_d = sp(a, fb)
    expected = np.stack([low, high, expected_centre(name)])
    np.testing.assert_allclose(v_d, expected, rtol=0, atol=1e-12)
    assert command.mode == expected_mode(name)
    if kind(name)[0] == "joint":
        np.testing.assert_array_equal(command.value, v_d)  # the joint spaces pass v_d to the controller


@pytest.mark.parametrize("name", BASES)
def test_unscale_inverts_scale(name):
    sp = space(name)
    low, high = sp.limits()
    v = np.random.default_rng(3).uniform(low, high, (50, sp.dim))
    np.testing.assert_allclose(sp.base.scale(sp.base.unscale(v)), v, rtol=0, atol=1e-12)


def expected_centre(name: str) -> np.ndarray:
    """s(0): the start pose for the absolute position spaces, the middle of the limits otherwise."""
    base = SPACES.bases[SPACES.split(name)[0]]
    if base.absolute:
        if base.domain == "joint":
            return Q_DEFAULT
        tool = PandaKinematics(load_scene("reach", 1 / 120))(Q_DEFAULT)
        return np.concatenate([tool.position[0], rotations.to_6d(tool.rotation)[0]])
    low, high = expected_limits(name)
    return (low + high) / 2


def test_a_fresh_policy_holds_the_start_pose():
    """a = 0 asks JP for q_def and CP for the tool's pose at q_def (where every episode starts)."""
    fb = random_feedback(np.random.default_rng(1), 2)
    for name in ("jp", "cp"):
        sp = space(name)
        sp.reset(fb)
        _, v_d = sp(np.zeros((2, sp.dim)), fb)
        np.testing.assert_allclose(v_d, np.tile(expected_centre(name), (2, 1)), atol=1e-12)


# Feedback: what each space measures -----------------------------------------------------------------
def test_feedback_of_each_base_space():
    rng = np.random.default_rng(3)
    fb = random_feedback(rng, 4, speed=0.5)
    np.testing.assert_array_equal(space("jp").feedback(fb), fb.q)
    np.testing.assert_array_equal(space("jv").feedback(fb), fb.dq)
    np.testing.assert_array_equal(space("jt").feedback(fb), fb.tau)
    cp = space("cp").feedback(fb)
    np.testing.assert_allclose(
        cp, np.concatenate([fb.ee.position, fb.ee.rotation[:, :, 0], fb.ee.rotation[:, :, 1]], axis=1)
    )
    # CV: linear velocity and intrinsic-XYZ Euler rates, checked by finite differences of the kinematics.
    cv, h = space("cv").feedback(fb), 1e-6
    ahead, behind = KIN(fb.q + h * fb.dq), KIN(fb.q - h * fb.dq)
    np.testing.assert_allclose(cv[:, :3], (ahead.position - behind.position) / (2 * h), atol=1e-7)
    euler_rate = (rotations.euler_xyz(ahead.rotation) - rotations.euler_xyz(behind.rotation)) / (2 * h)
    np.testing.assert_allclose(cv[:, 3:], euler_rate, atol=1e-6)


# One-step integrator ---------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides", [(), ("action_space.c=0.4",)])
@pytest.mark.parametrize("name", ONE_STEP)
def test_one_step_integrator_starts_from_the_current_feedback(name, overrides):
    sp = space(name, *overrides)
    low, high = expected_limits(name, *overrides)
    bound = expected_step_bound(name, *overrides)
    np.testing.assert_allclose(sp.integrator.step_bound, bound, rtol=1e-12)
    rng = np.random.default_rng(1)
    fb0 = random_feedback(rng, 5)
    sp.reset(fb0)
    sp(rng.uniform(-1, 1, (5, sp.dim)), fb0)  # an earlier step must not matter
    for _ in range(3):
        fb = random_feedback(rng, 5)
        a = rng.uniform(-1, 1, (5, sp.dim))
        _, v_d = sp(a, fb)
        v = sp.feedback(fb)
        if name == "oi_delta_cp":
            np.testing.assert_allclose(
                v_d[:, :3], np.clip(v[:, :3] + a[:, :3] * bound[:3], low[:3], high[:3]), atol=1e-12
            )
            assert six_d_is_valid(v_d[:, 3:])
            assert np.all(np.abs(v_d[:, 3:] - v[:, 3:]) <= bound[3:] + 1e-12)
        else:
            np.testing.assert_allclose(v_d, np.clip(v + a * bound, low, high), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["oi_delta_jp", "oi_delta_jv", "oi_delta_cv"])
def test_one_step_integrator_clips_to_the_limits(name):
    sp = space(name)
    low, high = expected_limits(name)
    rng = np.random.default_rng(2)
    if name == "oi_delta_jp":  # at the joint limits, pushing outwards
        fb = feedback(np.stack([JOINT.q_max - 1e-3, JOINT.q_min + 1e-3]))
    elif name == "oi_delta_jv":  # faster than the space's velocity limit
        fb = feedback(np.stack([Q_DEFAULT, Q_DEFAULT]), np.stack([0.99 * high, 0.99 * low]))
    else:  # fast joint motion: a twist beyond the Cartesian limits
        fb = feedback(np.stack([Q_DEFAULT, Q_DEFAULT]), np.stack([np.full(7, 2.0), np.full(7, -2.0)]))
    sp.reset(fb)
    a = np.stack([np.ones(sp.dim), -np.ones(sp.dim)])
    _, v_d = sp(a, fb)
    unclipped = sp.feedback(fb) + a * expected_step_bound(name)
    assert np.any(unclipped > high) and np.any(unclipped < low)  # the case exercises the clip
    np.testing.assert_allclose(v_d, np.clip(unclipped, low, high), rtol=0, atol=1e-12)
    if name != "oi_delta_cv":
        np.testing.assert_allclose(v_d[0], high, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v_d[1], low, rtol=0, atol=1e-12)
    del rng


def test_one_step_cp_clips_the_position_into_the_box():
    sp = space("oi_delta_cp", "action_space.c=1.0")
    low, high = expected_limits("oi_delta_cp")
    q = Q_DEFAULT.copy()
    q[1] -= 0.6  # arm lifted and pulled back: the end effector is behind the box's x_min = 0.2
    fb = feedback(q)
    assert fb.ee.position[0, 0] < low[0] - expected_step_bound("oi_delta_cp", "action_space.c=1.0")[0]
    sp.reset(fb)
    _, v_d = sp(np.zeros((1, 9)), fb)
    assert v_d[0, 0] == low[0]
    assert np.all(v_d[0, :3] >= low[:3]) and np.all(v_d[0, :3] <= high[:3])


# Multi-step integrator -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MULTI_STEP)
def test_multi_step_integrator_starts_from_the_previous_target(name):
    sp = space(name, "action_space.c=0.7")
    low, high = expected_limits(name, "action_space.c=0.7")
    bound = expected_step_bound(name, "action_space.c=0.7")
    np.testing.assert_allclose(sp.integrator.step_bound, bound, rtol=1e-12)
    rng = np.random.default_rng(4)
    fb0 = random_feedback(rng, 4)
    sp.reset(fb0)
    previous = sp.feedback(fb0)
    for _ in range(4):
        fb = random_feedback(rng, 4)  # a different feedback every step: the target ignores it
        a = rng.uniform(-1, 1, (4, sp.dim))
        if name == "mi_delta_cp":
            a[:2, 3:] = 0.0  # worlds 0, 1: rotation target held exactly
        _, v_d = sp(a, fb)
        if name == "mi_delta_cp":
            np.testing.assert_allclose(
                v_d[:, :3], np.clip(previous[:, :3] + a[:, :3] * bound[:3], low[:3], high[:3]), atol=1e-12
            )
            np.testing.assert_allclose(v_d[:2, 3:], previous[:2, 3:], atol=1e-12)
            assert six_d_is_valid(v_d[:, 3:])
            assert np.all(np.abs(v_d[:, 3:] - previous[:, 3:]) <= bound[3:] + 1e-12)
            assert np.all(np.abs(v_d[2:, 3:] - previous[2:, 3:]).max(axis=1) > 0.1 * bound[3])
        else:
            np.testing.assert_allclose(v_d, np.clip(previous + a * bound, low, high), rtol=0, atol=1e-12)
        previous = v_d.copy()


@pytest.mark.parametrize("name", MULTI_STEP)
def test_multi_step_integrator_accumulates_up_to_the_limits_and_no_further(name):
    sp = space(name)
    low, high = expected_limits(name)
    fb = feedback(np.stack([Q_DEFAULT, Q_DEFAULT]))
    sp.reset(fb)
    a = np.stack([np.ones(sp.dim), -np.ones(sp.dim)])
    n = 3 if name == "mi_delta_cp" else None
    for _ in range(400):
        _, v_d = sp(a, fb)
        assert np.all(v_d[:, :n] <= high[:n] + 1e-12) and np.all(v_d[:, :n] >= low[:n] - 1e-12)
    np.testing.assert_allclose(v_d[0, :n], high[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_d[1, :n], low[:n], rtol=0, atol=1e-12)
    if name == "mi_delta_cp":
        assert six_d_is_valid(v_d[:, 3:])


@st.composite
def _action_sequences(draw, dim):
    n = draw(st.integers(1, 3))
    steps = draw(st.integers(1, 12))
    actions = draw(arrays(np.float64, (steps, n, dim), elements=st.floats(-1.0, 1.0, allow_nan=False)))
    return actions, draw(st.integers(0, 2**32 - 1))


@pytest.mark.parametrize("name", DELTA_SPACES)
def test_a_delta_target_moves_at_most_c_rate_bound_dt_per_step(name):
    sp = space(name, "action_space.c=0.8")
    low, high = expected_limits(name, "action_space.c=0.8")
    bound = expected_step_bound(name, "action_space.c=0.8")
    multi = name.startswith("mi_")

    @PROPERTY
    @given(_action_sequences(sp.dim))
    def check(case):
        actions, seed = case
        rng = np.random.default_rng(seed)
        n = actions.shape[1]
        fb = random_feedback(rng, n)
        sp.reset(fb)
        reference = sp.feedback(fb)
        for a in actions:
            if not multi:
                fb = random_feedback(rng, n)
                reference = sp.feedback(fb)
            assert np.all(reference >= low) and np.all(reference <= high)  # the reference is feasible
            if multi:
                fb = random_feedback(rng, n)  # the multi-step target must not follow the feedback
            _, v_d = sp(a, fb)
            assert np.all(np.abs(v_d - reference) <= bound * (1 + 1e-9) + 1e-12), np.abs(v_d - reference) / bound
            assert np.all(v_d >= low - 1e-12) and np.all(v_d <= high + 1e-12)
            if name.endswith("cp"):
                assert six_d_is_valid(v_d[:, 3:])
            if multi:
                reference = v_d.copy()

    check()


# Reset -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MULTI_STEP)
def test_multi_step_reset_sets_the_target_to_the_feedback(name):
    sp = space(name)
    rng = np.random.default_rng(5)
    fb0, fb1 = random_feedback(rng, 3), random_feedback(rng, 3)
    sp.reset(fb0)
    for _ in range(5):
        sp(rng.uniform(-1, 1, (3, sp.dim)), fb0)
    sp.reset(fb1)
    _, v_d = sp(np.zeros((3, sp.dim)), fb0)  # a = 0 holds the target, which reset set to v(fb1)
    np.testing.assert_allclose(v_d, sp.feedback(fb1), rtol=0, atol=1e-12)
    assert not np.allclose(v_d, sp.feedback(fb0))


@pytest.mark.parametrize("name", MULTI_STEP)
def test_masked_reset_only_touches_the_masked_worlds(name):
    sp = space(name)
    rng = np.random.default_rng(6)
    fb0, fb1 = random_feedback(rng, 3), random_feedback(rng, 3)
    sp.reset(fb0)
    for _ in range(5):
        _, v_d = sp(rng.uniform(-1, 1, (3, sp.dim)), fb0)
    before = v_d.copy()
    sp.reset(fb1, np.array([False, True, False]))
    # The target returned by the last step is the caller's (trajectory records): reset must not write into it.
    np.testing.assert_array_equal(v_d, before)
    _, held = sp(np.zeros((3, sp.dim)), fb0)
    np.testing.assert_allclose(held[[0, 2]], before[[0, 2]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(held[1], sp.feedback(fb1)[1], rtol=0, atol=1e-12)
    assert not np.allclose(held[1], before[1])


def test_reset_with_a_new_world_count_reallocates():
    sp = space("mi_delta_jv")
    rng = np.random.default_rng(7)
    sp.reset(random_feedback(rng, 2, speed=0.5))
    fb = random_feedback(rng, 5, speed=0.5)
    sp.reset(fb, np.array([True, False, True, False, True]))
    assert sp.integrator.previous.shape == (5, 7)


def test_action_space_refuses_non_positive_c():
    for c in (0.0, -1.0):
        with pytest.raises(ValueError, match="c must be > 0"):
            ActionSpace(JointVelocity(), MultiStepIntegrator, c=c)


# Joint targets at the controller rate --------------------------------------------------------------------
def test_jv_integrates_q_d_at_the_controller_rate():
    sp = space("jv")
    q0 = np.stack([Q_DEFAULT, Q_DEFAULT + 0.1])
    fb = feedback(q0)
    sp.reset(fb)
    targets = JointTargets(2)
    targets.reset(q0, np.ones(2, bool))
    a = np.stack([np.full(7, 0.5), np.full(7, -1.0)])
    command, v_d = sp(a, fb)
    assert command.mode == "velocity"
    np.testing.assert_allclose(command.value, v_d)
    dt = 1 / 120
    q_d, dq_d, tau_ff = targets.ticks(command, 2, dt)
    # tick k (1-based) of the step: q_d = q0 + k dt dq_d
    np.testing.assert_allclose(q_d[:, 0], q0 + dt * v_d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q_d[:, 1], q0 + 2 * dt * v_d, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(dq_d, np.repeat(v_d[:, None], 2, axis=1))
    np.testing.assert_array_equal(tau_ff, 0.0)
    # The next step continues from the last tick (1 kHz: 17 ticks, then 16).
    q_d2, _, _ = targets.ticks(JointCommand("velocity", -v_d), 17, 0.001)
    np.testing.assert_allclose(q_d2[:, -1], q0 + 2 * dt * v_d - 17 * 0.001 * v_d, rtol=0, atol=1e-14)
    np.testing.assert_allclose(targets.q_d, q_d2[:, -1], rtol=0, atol=0)


def test_jp_differentiates_q_d_at_the_controller_rate():
    sp = space("jp")
    q0 = np.stack([Q_DEFAULT, Q_DEFAULT - 0.2])
    fb = feedback(q0)
    sp.reset(fb)
    targets = JointTargets(2)
    targets.reset(q0, np.ones(2, bool))
    a = np.stack([np.zeros(7), np.full(7, 0.1)])
    command, v_d = sp(a, fb)
    assert command.mode == "position"
    np.testing.assert_allclose(v_d, Q_DEFAULT + np.stack([np.zeros(7), 0.1 * (JOINT.q_max - Q_DEFAULT)]))
    dt = 0.001
    q_d, dq_d, _ = targets.ticks(command, 16, dt)
    np.testing.assert_array_equal(q_d, np.repeat(v_d[:, None], 16, axis=1))
    # First-order difference of consecutive ticks: the jump shows up in the first tick only.
    np.testing.assert_allclose(dq_d[:, 0], (v_d - q0) / dt, rtol=1e-12)
    np.testing.assert_array_equal(dq_d[:, 1:], 0.0)
    _, dq_d2, _ = targets.ticks(command, 17, dt)  # the same target again: no motion asked
    np.testing.assert_array_equal(dq_d2, 0.0)


def test_jt_passes_the_torque_and_holds_q_d():
    sp = space("jt")
    q0 = np.stack([Q_DEFAULT])
    fb = feedback(q0)
    sp.reset(fb)
    targets = JointTargets(1)
    targets.reset(q0, np.ones(1, bool))
    command, v_d = sp(np.full((1, 7), 1.0), fb)
    assert command.mode == "torque"
    np.testing.assert_allclose(v_d[0], 0.5 * JOINT.tau_max)  # torque_fraction 0.5
    q_d, dq_d, tau_ff = targets.ticks(command, 2, 1 / 120)
    np.testing.assert_array_equal(q_d, np.repeat(q0[:, None], 2, axis=1))
    np.testing.assert_array_equal(dq_d, 0.0)
    np.testing.assert_array_equal(tau_ff, np.repeat(v_d[:, None], 2, axis=1))


def test_joint_targets_masked_reset_and_unknown_mode():
    targets = JointTargets(3)
    targets.q_d[:] = 1.0
    targets.reset(np.full((3, 7), 2.0), np.array([False, True, False]))
    np.testing.assert_array_equal(targets.q_d[[0, 2]], 1.0)
    np.testing.assert_array_equal(targets.q_d[1], 2.0)
    with pytest.raises(ValueError, match="unknown command mode 'acceleration'; valid: position, velocity, torque"):
        targets.ticks(JointCommand("acceleration", np.zeros((3, 7))), 2, 0.01)


# CV / CP: inverse kinematics ----------------------------------------------------------------------------
def _twist_of(fb: Feedback, dq: np.ndarray) -> np.ndarray:
    return np.einsum("nij,nj->ni", fb.ee.jacobian, dq)


def test_cv_realises_the_asked_twist():
    """J dq_d = (v, E(euler) euler_rate) when feasible; with a negligible IK damping, to 1e-8."""
    sp = space("cv", "controller.ik_damping=1e-7")
    rng = np.random.default_rng(8)
    fb = random_feedback(rng, 8)  # q != q_def: the null-space pull is active
    sp.reset(fb)
    a = rng.uniform(-0.05, 0.05, (8, 6))
    command, v_d = sp(a, fb)
    np.testing.assert_allclose(v_d, a * expected_limits("cv")[1])
    assert np.all(np.abs(command.value) < 0.5 * JOINT.dq_max)  # feasible: no velocity scaling
    twist = _twist_of(fb, command.value)
    omega = np.einsum("nij,nj->ni", rotations.euler_rate_matrix(rotations.euler_xyz(fb.ee.rotation)), v_d[:, 3:])
    np.testing.assert_allclose(twist[:, :3], v_d[:, :3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(twist[:, 3:], omega, rtol=0, atol=1e-8)
    # And the CV feedback of that joint velocity is the target again.
    np.testing.assert_allclose(sp.feedback(Feedback(fb.q, command.value, fb.tau, fb.ee)), v_d, rtol=0, atol=1e-8)


def test_cv_with_the_configured_damping_is_accurate_to_the_damping_bound():
    sp = space("cv")
    damping = _config("cv").controller.ik_damping
    rng = np.random.default_rng(9)
    fb = random_feedback(rng, 8)
    sp.reset(fb)
    command, v_d = sp(rng.uniform(-0.05, 0.05, (8, 6)), fb)
    omega = np.einsum("nij,nj->ni", rotations.euler_rate_matrix(rotations.euler_xyz(fb.ee.rotation)), v_d[:, 3:])
    asked = np.concatenate([v_d[:, :3], omega], axis=1)
    pull = _twist_of(fb, Q_DEFAULT - fb.q) * _config("cv").controller.nullspace_gain
    # Damped least squares shrinks the component along singular value s by d^2 / (s^2 + d^2).
    sigma_min = np.linalg.svd(fb.ee.jacobian, compute_uv=False)[:, -1]
    shrink = damping**2 / (sigma_min**2 + damping**2)
    error = np.linalg.norm(_twist_of(fb, command.value) - asked, axis=1)
    assert np.all(error <= shrink * (np.linalg.norm(asked, axis=1) + np.linalg.norm(pull, axis=1)) + 1e-12)
    assert np.all(error < 0.1 * np.linalg.norm(asked, axis=1))


def test_ik_equals_the_pseudo_inverse_formula():
    # joint_velocity_for_twist solves for one vector; the textbook form builds J^+ and the projector.
    from pipeline.control.ik import joint_velocity_for_twist

    rng = np.random.default_rng(11)
    fb = random_feedback(rng, 8)
    jacobian, twist, damping, gain = fb.ee.jacobian, rng.normal(size=(8, 6)), 0.05, 1.5
    pinv = np.swapaxes(jacobian, 1, 2) @ np.linalg.inv(jacobian @ np.swapaxes(jacobian, 1, 2) + damping**2 * np.eye(6))
    pull = gain * (Q_DEFAULT - fb.q)
    expected = np.einsum("nij,nj->ni", pinv, twist) + np.einsum("nij,nj->ni", np.eye(7) - pinv @ jacobian, pull)
    np.testing.assert_allclose(
        joint_velocity_for_twist(jacobian, twist, fb.q, Q_DEFAULT, gain, damping), expected, rtol=0, atol=1e-10
    )


def test_solve_spd_equals_lapack():
    from pipeline.control.ik import solve_spd

    rng = np.random.default_rng(12)
    for m in (1, 3, 6):
        factor = rng.normal(size=(600, m, m + 1))  # above the size from which it stops calling LAPACK
        matrices = factor @ np.swapaxes(factor, 1, 2) + 1e-3 * np.eye(m)
        vectors = rng.normal(size=(600, m))
        expected = np.linalg.solve(matrices, vectors[..., None])[..., 0]
        np.testing.assert_allclose(solve_spd(matrices, vectors), expected, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(solve_spd(matrices[:5], vectors[:5]), expected[:5], rtol=1e-8, atol=1e-8)


def test_nullspace_pull_does_not_change_the_task_space_velocity():
    rng = np.random.default_rng(10)
    fb = random_feedback(rng, 8)
    a = rng.uniform(-0.05, 0.05, (8, 6))
    commands = {}
    for gain in (0.0, 1.0):
        sp = space("cv", "controller.ik_damping=1e-7", f"controller.nullspace_gain={gain}")
        sp.reset(fb)
        commands[gain] = sp(a, fb)[0].value
    difference = commands[1.0] - commands[0.0]
    assert np.all(np.linalg.norm(difference, axis=1) > 1e-3)  # the pull does act in joint space...
    assert np.all(np.sum(difference * (Q_DEFAULT - fb.q), axis=1) > 0)  # ...towards q_def...
    np.testing.assert_allclose(_twist_of(fb, difference), 0.0, atol=1e-8)  # ...and not in task space


def test_infeasible_twist_is_scaled_uniformly_keeping_its_direction():
    sp = space("cv", "controller.ik_damping=1e-7", "controller.nullspace_gain=0")
    fb = feedback(np.stack([Q_DEFAULT, Q_DEFAULT]))
    sp.reset(fb)
    command, v_d = sp(np.array([np.ones(6), [1, -1, 0.5, 0, 0, 0]]), fb)
    dq_limit = 0.5 * JOINT.dq_max
    ratio = np.abs(command.value) / dq_limit
    np.testing.assert_allclose(ratio.max(axis=1), 1.0, rtol=1e-12)  # at the limit, not beyond
    omega = np.einsum("nij,nj->ni", rotations.euler_rate_matrix(rotations.euler_xyz(fb.ee.rotation)), v_d[:, 3:])
    asked = np.concatenate([v_d[:, :3], omega], axis=1)
    realised = _twist_of(fb, command.value)
    scale = np.linalg.norm(realised, axis=1) / np.linalg.norm(asked, axis=1)
    assert np.all(scale < 1.0)
    np.testing.assert_allclose(realised, scale[:, None] * asked, atol=1e-8)


def test_cp_commands_the_pose_error_times_the_gain():
    sp = space("cp", "controller.ik_damping=1e-7")
    gain = _config("cp").action_space.pose_gain
    rng = np.random.default_rng(11)
    fb = random_feedback(rng, 4)
    sp.reset(fb)
    offsets = rng.uniform(-0.01, 0.01, (4, 3))
    rotvecs = rng.uniform(-0.02, 0.02, (4, 3))
    targets = []
    for i in range(4):
        rotation_d = rodrigues(rotvecs[i]) @ fb.ee.rotation[i]  # a small world-frame turn
        targets.append(np.r_[fb.ee.position[i] + offsets[i], rotation_d[:, 0], rotation_d[:, 1]])
    low, high = expected_limits("cp")
    a = sp.base.unscale(np.array(targets))
    command, v_d = sp(a, fb)
    np.testing.assert_allclose(v_d, targets, atol=1e-12)
    twist = _twist_of(fb, command.value)
    np.testing.assert_allclose(twist[:, :3], gain * offsets, rtol=0, atol=1e-8)
    np.testing.assert_allclose(twist[:, 3:], gain * rotvecs, rtol=0, atol=1e-8)


def test_cp_clips_the_commanded_twist_to_the_velocity_limits():
    sp = space("cp", "controller.ik_damping=1e-7", "controller.nullspace_gain=0")
    fb = feedback(Q_DEFAULT)
    sp.reset(fb)
    low, high = expected_limits("cp")
    target = np.r_[fb.ee.position[0] + [0.3, 0.0, 0.0], fb.ee.rotation[0][:, 0], fb.ee.rotation[0][:, 1]]
    command, _ = sp(sp.base.unscale(target[None]), fb)
    realised = _twist_of(fb, command.value)[0]
    # K_p * 0.3 m = 1.5 m/s > 0.5 * 1.7 m/s: clipped to 0.85 m/s along x (if the joints allow it, less otherwise).
    assert 0 < realised[0] <= 0.85 + 1e-9
    np.testing.assert_allclose(realised[1:], 0.0, atol=1e-8)


@pytest.mark.parametrize("name", ACTION_SPACE_NAMES)
def test_the_hold_action_commands_no_motion_at_q_def(name):
    """hold_action: a = 0, or s^-1 of the current pose for the absolute spaces without integrator (jp, cp)."""
    sp = space(name)
    fb = feedback(Q_DEFAULT)
    sp.reset(fb)
    a = sp.hold_action(fb)
    if name in ("jp", "cp"):
        np.testing.assert_array_equal(a, sp.base.unscale(sp.feedback(fb)))
    else:
        np.testing.assert_array_equal(a, np.zeros((1, sp.dim)))
    command, _ = sp(a, fb)
    expected = {"position": Q_DEFAULT, "velocity": 0.0, "torque": 0.0}[command.mode]
    np.testing.assert_allclose(command.value[0], expected, rtol=0, atol=1e-12)


# Rotation helpers -------------------------------------------------------------------------------------
_angle = st.floats(-np.pi + 1e-3, np.pi - 1e-3, allow_nan=False)
_quaternion = arrays(np.float64, 4, elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v) > 0.1
)
_rotvec = arrays(np.float64, 3, elements=st.floats(-1.8, 1.8, allow_nan=False))


@PROPERTY
@given(_rotvec, st.floats(0.1, 3.0))
def test_bound_tilt_moves_a_rotation_onto_the_cone_and_keeps_its_heading(rotvec, max_tilt):
    down = np.diag([1.0, -1.0, -1.0])  # the tool at q_def: z straight down
    rotation = rodrigues(rotvec) @ down
    bounded = rotations.bound_tilt(rotation[None], max_tilt)[0]
    np.testing.assert_allclose(bounded @ bounded.T, np.eye(3), atol=1e-10)
    tilt = _tilt_of(rotation)
    assert _tilt_of(bounded) == pytest.approx(min(tilt, max_tilt), abs=1e-7)
    if tilt <= max_tilt:
        np.testing.assert_allclose(bounded, rotation, atol=1e-12)
    else:  # the turn between them is about a horizontal axis: the heading about the vertical is kept
        turn = rotations.log_map((bounded @ rotation.T)[None])[0]
        assert abs(turn[2]) < 1e-7 and np.linalg.norm(turn) == pytest.approx(tilt - max_tilt, abs=1e-7)


def test_cp_spaces_bound_the_tilt_their_targets_ask():
    """action_space.max_tilt: a multi-step target turned about x for 300 steps stops at the bound (with
    none it turns on), and a base cp target tilted beyond it is commanded at the bound."""
    fb = feedback(np.stack([Q_DEFAULT, Q_DEFAULT]))
    a = np.zeros((2, 9))
    a[:, 5] = 1.0  # the z entry of the 6D second column (the tool's y axis): it turns about its x axis
    for max_tilt, expected in ((30.0, np.radians(30.0)), ("null", None)):
        sp = space("mi_delta_cp", f"action_space.max_tilt={max_tilt}")
        sp.reset(fb)
        for _ in range(300):
            _, v_d = sp(a, fb)
        tilt = _tilt_of(rotations.from_6d(v_d[:, 3:]))
        if expected is None:
            assert np.all(tilt > np.radians(60.0))
        else:
            np.testing.assert_allclose(tilt, expected, atol=1e-9)
    cp = space("cp", "action_space.max_tilt=5", "controller.ik_damping=1e-7")  # 5 degrees: within the twist limit
    tilted = rodrigues(np.array([np.radians(20.0), 0.0, 0.0])) @ fb.ee.rotation[0]
    target = np.r_[fb.ee.position[0], tilted[:, 0], tilted[:, 1]]
    cp.reset(fb)
    command, _ = cp(cp.base.unscale(np.stack([target, target])), fb)
    omega = _twist_of(fb, command.value)[:, 3:]
    pose_gain = _config("cp").action_space.pose_gain
    np.testing.assert_allclose(np.linalg.norm(omega, axis=1), pose_gain * np.radians(5.0), rtol=1e-6)


@PROPERTY
@given(_rotvec, arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False)), st.floats(0.1, 1.5))
def test_bound_tilt_rate_stops_only_what_tilts_further(rotvec, omega, max_tilt):
    """Within the cone a rate passes unchanged; at or beyond its edge the tilt it causes is at most 0, and
    only the part about the horizontal tilting axis changed."""
    rotation = rodrigues(rotvec) @ np.diag([1.0, -1.0, -1.0])
    bounded = rotations.bound_tilt_rate(rotation[None], omega[None], max_tilt)[0]
    h = 1e-6
    tilt_rate = (_tilt_of(rodrigues(bounded * h) @ rotation) - _tilt_of(rotation)) / h
    if _tilt_of(rotation) < max_tilt:
        np.testing.assert_array_equal(bounded, omega)
    else:
        assert tilt_rate <= 1e-4
        tilting_axis = _tilting_axis_of(rotation)
        change = bounded - omega
        np.testing.assert_allclose(change - np.dot(change, tilting_axis) * tilting_axis, 0.0, atol=1e-12)


def test_cv_spaces_bound_the_tilt_their_rates_ask():
    """action_space.max_tilt on a CV space: with the hand tilted beyond the bound, a rate that tilts it
    further is commanded without that part (with none it tilts on); within the bound it is unchanged."""
    q = Q_DEFAULT.copy()
    q[5] += 0.8  # joint 6 tilts the tool about 46 degrees from straight down
    tilted, upright = feedback(q), feedback(Q_DEFAULT)
    assert _tilt_of(tilted.ee.rotation[0]) > np.radians(40.0)
    z = tilted.ee.rotation[0][:, 2]
    further = -np.cross(z, [0.0, 0.0, -1.0])
    further = 0.5 * further / np.linalg.norm(further)  # rad/s, world frame: away from straight down
    for fb, bound, tilts_on in ((tilted, "30", False), (tilted, "null", True), (upright, "30", True)):
        sp = space("cv", f"action_space.max_tilt={bound}", "controller.ik_damping=1e-7")
        euler = rotations.euler_xyz(fb.ee.rotation)
        v_d = np.r_[0.0, 0.0, 0.0, rotations.euler_rates(euler, further[None])[0]][None]
        omega = _twist_of(fb, sp.base.command(v_d, fb).value)[0, 3:]
        rotation = fb.ee.rotation[0]
        tilt_rate = (_tilt_of(rodrigues(omega * 1e-6) @ rotation) - _tilt_of(rotation)) / 1e-6
        if tilts_on:
            assert tilt_rate == pytest.approx(0.5, rel=1e-3)
        else:
            assert abs(tilt_rate) < 1e-3


@pytest.mark.parametrize("keep_hand_velocity", [False, True])
@PROPERTY
@given(arrays(np.float64, 7, elements=st.floats(-0.9, 0.9)), arrays(np.float64, 7, elements=st.floats(-1, 1)))
def test_bound_tilt_joint_motion_stops_only_what_tilts_further(keep_hand_velocity, offset, motion):
    """Within the cone a joint motion passes unchanged; at or beyond its edge the tilt its angular velocity
    J_w m causes is at most 0, and the motion changed only along g = J_w^T u (u the tilting axis), or,
    given the linear Jacobian, along J^+ (0, u), the motion that turns the tool about u in place, which
    (undamped) keeps the hand's linear velocity J_v m."""
    fb = feedback(np.clip(Q_DEFAULT + offset, JOINT.q_min, JOINT.q_max))
    rotation, linear, angular = fb.ee.rotation[0], fb.ee.jacobian[0, :3], fb.ee.jacobian[0, 3:]
    max_tilt = np.radians(20.0)

    def turn_in_place(rows, axis):
        return ik.turn_in_place(fb.ee.jacobian[rows], axis, damping=1e-6)

    keep = turn_in_place if keep_hand_velocity else None
    bounded = rotations.bound_tilt_joint_motion(rotation[None], angular[None], motion[None], max_tilt, keep)[0]
    if _tilt_of(rotation) < max_tilt:
        np.testing.assert_array_equal(bounded, motion)
        return
    h = 1e-6
    tilt_rate = (_tilt_of(rodrigues(angular @ bounded * h) @ rotation) - _tilt_of(rotation)) / h
    assert tilt_rate <= 1e-4
    axis = _tilting_axis_of(rotation)
    if keep_hand_velocity:
        direction = np.linalg.pinv(fb.ee.jacobian[0]) @ np.r_[0.0, 0.0, 0.0, axis]
        np.testing.assert_allclose(linear @ bounded, linear @ motion, atol=1e-6)
    else:
        direction = angular.T @ axis
    change = bounded - motion
    along = np.dot(change, direction) / np.dot(direction, direction) * direction
    np.testing.assert_allclose(change, along, atol=1e-6 if keep_hand_velocity else 1e-12)


def test_bound_tilt_joint_motion_asks_turn_in_place_only_for_the_rows_it_changes():
    """The direction keep_hand_velocity takes the tilt out along costs a 6x6 solve a world: it is asked
    for the rows beyond the bound whose motion tilts further, and no other; a batch without one asks
    nothing."""
    q = np.repeat(Q_DEFAULT[None], 3, axis=0)
    q[1:, 5] += 0.8  # rows 1 and 2 tilted about 46 degrees
    fb = feedback(q)
    g = rotations.matvec(
        rotations.transposed(fb.ee.jacobian[:, 3:]), np.stack([_tilting_axis_of(r) for r in fb.ee.rotation])
    )
    motion = np.stack([-np.sign(g[0]), -np.sign(g[1]), np.sign(g[2])])  # row 1 tilts further, row 2 back
    asked = []

    def turn_in_place(rows, axis):
        asked.append(rows.copy())
        return ik.turn_in_place(fb.ee.jacobian[rows], axis, 0.05)

    max_tilt = np.radians(30.0)
    bounded = rotations.bound_tilt_joint_motion(fb.ee.rotation, fb.ee.jacobian[:, 3:], motion, max_tilt, turn_in_place)
    assert len(asked) == 1 and asked[0].tolist() == [False, True, False]
    np.testing.assert_array_equal(bounded[[0, 2]], motion[[0, 2]])
    assert not np.array_equal(bounded[1], motion[1])
    asked.clear()
    rotations.bound_tilt_joint_motion(
        fb.ee.rotation[[0]], fb.ee.jacobian[[0], 3:], motion[[0]], max_tilt, turn_in_place
    )
    assert asked == []


JOINT_TILT_SPACES = [n for n in ACTION_SPACE_NAMES if SPACES.split(n)[0] in ("jp", "jv")]


@pytest.mark.parametrize("name", JOINT_TILT_SPACES)
def test_joint_spaces_bound_the_tilt_their_motions_ask(name):
    """action_space.max_tilt on a joint position or velocity space: with the hand tilted beyond the bound,
    an action whose joint motion tilts it further is commanded without that part (with none it tilts on);
    within the bound it is unchanged. For a multi-step space the kept target is the bounded one. With
    tilt_correction=keep_hand_velocity the hand's linear velocity is (to the damping) the unbounded one's;
    least_change changes it."""
    q = Q_DEFAULT.copy()
    q[5] += 0.8  # joint 6 tilts the tool about 46 degrees from straight down
    tilted, upright = feedback(q), feedback(Q_DEFAULT)
    g = tilted.ee.jacobian[0, 3:].T @ _tilting_axis_of(tilted.ee.rotation[0])  # m . g < 0: m tilts the hand further
    cases = {
        "least": (tilted, "30", "least_change", False),
        "keep": (tilted, "30", "keep_hand_velocity", False),
        "none": (tilted, "null", "least_change", True),
        "upright": (upright, "30", "least_change", True),
    }
    hand_velocity = {}
    for case, (fb, bound, correction, tilts_on) in cases.items():
        sp = space(name, f"action_space.max_tilt={bound}", f"action_space.tilt_correction={correction}")
        sp.reset(fb)
        if name == "jp":  # an absolute target: the action that asks for q_d = q - 0.02 sign(g)
            a = sp.base.unscale(fb.q - 0.02 * np.sign(g))
        else:
            a = -0.1 * np.sign(g)[None]
        command, v_d = sp(a, fb)
        motion = command.value - fb.q if command.mode == "position" else command.value
        np.testing.assert_array_equal(sp.integrator.previous, v_d)
        rotation = fb.ee.rotation[0]
        omega = fb.ee.jacobian[0, 3:] @ motion[0]
        hand_velocity[case] = fb.ee.jacobian[0, :3] @ motion[0]
        turn = omega * 1e-6 / max(np.linalg.norm(omega), 1e-12)  # 1e-6 rad about omega, however slow it is
        tilt_rate = (_tilt_of(rodrigues(turn) @ rotation) - _tilt_of(rotation)) / 1e-6  # per unit of turn
        if tilts_on:
            assert tilt_rate > 1e-2
        else:
            assert abs(tilt_rate) < 1e-3
    asked = np.linalg.norm(hand_velocity["none"])
    assert np.linalg.norm(hand_velocity["keep"] - hand_velocity["none"]) < 0.05 * asked
    assert np.linalg.norm(hand_velocity["least"] - hand_velocity["none"]) > 0.3 * asked


@PROPERTY
@given(_angle, st.floats(-np.pi / 2 + 1e-2, np.pi / 2 - 1e-2), _angle)
def test_euler_round_trip(roll, pitch, yaw):
    euler = np.array([roll, pitch, yaw])
    rotation = rotations.rotation_xyz(euler)
    # Intrinsic XYZ: R = Rx(roll) Ry(pitch) Rz(yaw), written out independently.
    np.testing.assert_allclose(rotation, elementary(0, roll) @ elementary(1, pitch) @ elementary(2, yaw), atol=1e-12)
    np.testing.assert_allclose(rotations.euler_xyz(rotation), euler, atol=1e-9)


@PROPERTY
@given(_quaternion)
def test_rotation_from_euler_of_any_rotation(quat):
    rotation = quaternion_matrix(quat)
    np.testing.assert_allclose(rotations.rotation_xyz(rotations.euler_xyz(rotation)), rotation, atol=1e-7)


@PROPERTY
@given(_angle, st.floats(-1.4, 1.4), _angle, arrays(np.float64, 3, elements=st.floats(-2, 2, allow_nan=False)))
def test_euler_rate_matrix_maps_euler_rates_to_world_angular_velocity(roll, pitch, yaw, rates):
    euler, h = np.array([roll, pitch, yaw]), 1e-6
    ahead, behind = rotations.rotation_xyz(euler + h * rates), rotations.rotation_xyz(euler - h * rates)
    skew = (ahead - behind) / (2 * h) @ rotations.rotation_xyz(euler).T  # dR/dt R^T = [omega]x
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(rotations.euler_rate_matrix(euler) @ rates, omega, atol=1e-6)
    # euler_rates inverts it in closed form.
    np.testing.assert_allclose(
        rotations.euler_rates(euler, rotations.euler_rate_matrix(euler) @ rates), rates, atol=1e-9
    )


def test_euler_rates_stay_finite_at_gimbal_lock():
    rates = rotations.euler_rates(np.array([[0.3, np.pi / 2, 0.0], [0.3, -np.pi / 2, 0.0]]), np.ones((2, 3)))
    assert np.all(np.isfinite(rates))


@PROPERTY
@given(_quaternion)
def test_6d_round_trip(quat):
    rotation = quaternion_matrix(quat)
    x6 = rotations.to_6d(rotation)
    np.testing.assert_array_equal(x6, np.r_[rotation[:, 0], rotation[:, 1]])
    np.testing.assert_allclose(rotations.from_6d(x6), rotation, atol=1e-12)


@PROPERTY
@given(arrays(np.float64, 6, elements=st.floats(-1, 1, allow_nan=False)))
def test_from_6d_is_a_projection_onto_rotations(x6):
    rotation = rotations.from_6d(x6)
    assert np.all(np.isfinite(rotation))  # degenerate inputs (zero, parallel) fall back, never NaN
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-9)
    np.testing.assert_allclose(rotations.from_6d(rotations.to_6d(rotation)), rotation, atol=1e-9)
    if np.linalg.norm(x6[:3]) > 1e-6:  # Gram-Schmidt keeps the first vector's direction
        np.testing.assert_allclose(rotation[:, 0], x6[:3] / np.linalg.norm(x6[:3]), atol=1e-9)


def test_from_6d_degenerate_inputs():
    for x6 in (np.zeros(6), np.r_[1.0, 0, 0, 2.0, 0, 0], np.r_[0, 0, 1.0, 0, 0, -3.0]):
        rotation = rotations.from_6d(x6)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-12)


@PROPERTY
@given(_rotvec)
def test_log_and_exp_round_trip(rotvec):
    rotation = rodrigues(rotvec)
    np.testing.assert_allclose(rotations.exp_map(rotvec), rotation, atol=1e-12)
    np.testing.assert_allclose(rotations.log_map(rotation), rotvec, atol=1e-9)
    np.testing.assert_allclose(rotations.exp_map(rotations.log_map(rotation)), rotation, atol=1e-9)


def test_log_map_near_pi():
    for axis in (
        np.array([1.0, 0, 0]),
        np.array([0, 1.0, 1.0]) / np.sqrt(2),
        np.array([1.0, -2.0, 0.5]) / np.sqrt(5.25),
    ):
        for angle in (np.pi - 1e-6, np.pi):
            rotvec = rotations.log_map(rodrigues(angle * axis))
            np.testing.assert_allclose(np.linalg.norm(rotvec), angle, atol=1e-7)
            np.testing.assert_allclose(rodrigues(rotvec), rodrigues(angle * axis), atol=1e-7)


# The refactoring into the registry kept every space's numbers ------------------------------------------
GOLDEN = Path(__file__).parent / "data" / "action_space_targets.npz"
#: The file holds each space at its values of then: the delta-JV spaces' c was 0.5 (it is 1.0 since), and the
#: CP spaces, JP, OI-dJP and the delta-JV spaces had no tilt bound (30 or 20 degrees since).
GOLDEN_OVERRIDES = {
    "oi_delta_jv": ("action_space.c=0.5", "action_space.max_tilt=null"),
    "mi_delta_jv": ("action_space.c=0.5", "action_space.max_tilt=null"),
    # no tilt bound then
    **{name: ("action_space.max_tilt=null",) for name in ("cp", "oi_delta_cp", "mi_delta_cp", "jp", "oi_delta_jp")},
}


def golden_targets(names) -> dict[str, np.ndarray]:
    """Targets and commands of each space for seeded random feedback and actions over a few steps."""
    out = {}
    for name in names:
        rng = np.random.default_rng(sum(map(ord, name)))
        sp, n = space(name, *GOLDEN_OVERRIDES.get(name, ())), 4
        q = np.clip(Q_DEFAULT + rng.uniform(-0.3, 0.3, (n, 7)), JOINT.q_min, JOINT.q_max)
        sp.reset(Feedback(q, rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-5, 5, (n, 7)), KIN(q)))
        for step in range(3):
            a = rng.uniform(-1.2, 1.2, (n, sp.dim))
            q = np.clip(q + rng.uniform(-0.02, 0.02, (n, 7)), JOINT.q_min, JOINT.q_max)
            command, v_d = sp(a, Feedback(q, rng.uniform(-0.2, 0.2, (n, 7)), rng.uniform(-5, 5, (n, 7)), KIN(q)))
            out[f"{name}/{step}/v_d"], out[f"{name}/{step}/command"] = v_d, command.value
    return out


def test_every_space_gives_the_targets_it_gave_before_the_registry():
    """The targets and commands of the code before the registry (commit 3ef2d24, which wrote the file
    with golden_targets): bit for bit on that machine; on another CPU, LAPACK's kernels round the
    Cartesian spaces' pseudo-inverse differently (up to 2e-14 relative seen on an AMD EPYC against the
    file), so the check allows rounding and nothing more."""
    expected = np.load(GOLDEN)
    actual = golden_targets(ACTION_SPACE_NAMES)
    assert sorted(actual) == sorted(expected.files)
    for key, value in actual.items():
        np.testing.assert_allclose(value, expected[key], rtol=1e-12, atol=1e-12, err_msg=key)
