"""Joint impedance control: the MuJoCo-actuator realisation equals the numpy law plus Pinocchio's g(q).

No simulation: MuJoCo evaluates the actuator forces at given states (mj_forward).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio
import pytest

from pipeline.compose import load_config
from pipeline.control.jic import JointImpedance
from pipeline.robot.limits import JOINT, N_JOINTS
from pipeline.robot.model import ROBOT_MJCF, load_pinocchio, load_scene

TOL = 1e-8


@pytest.fixture(scope="module")
def impedance() -> JointImpedance:
    c = load_config().controller
    return JointImpedance(np.asarray(c.stiffness), np.asarray(c.damping))


@pytest.fixture(scope="module")
def pin_model():
    return load_pinocchio()


def _actuated_torque(model, data, q, dq, ctrl):
    data.qpos[:N_JOINTS], data.qvel[:N_JOINTS], data.ctrl[:] = q, dq, ctrl
    mujoco.mj_forward(model, data)
    return data.qfrc_actuator[:N_JOINTS].copy(), data.actuator_force[:N_JOINTS].copy()


@pytest.mark.parametrize("scene", ["reach", "push"])
def test_actuators_realise_the_impedance_law_with_gravity(scene, impedance, pin_model):
    model = load_scene(scene, 1 / 120)
    impedance.configure_actuators(model)
    data = mujoco.MjData(model)
    pin, pin_data = pin_model
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.uniform(JOINT.q_min, JOINT.q_max)
        dq = rng.uniform(-1.0, 1.0, N_JOINTS) * JOINT.dq_max
        # Errors small enough that the total torque stays inside the limits (checked below).
        q_d = q + rng.uniform(-0.01, 0.01, N_JOINTS)
        dq_d = dq + rng.uniform(-0.1, 0.1, N_JOINTS)
        tau_ff = rng.uniform(-1.0, 1.0, N_JOINTS)
        law = impedance.torque(q_d, dq_d, q, dq, tau_ff)
        expected = law + pinocchio.computeGeneralizedGravity(pin, pin_data, q)
        assert np.all(np.abs(expected) < JOINT.tau_max), "sample must not saturate"
        total, actuator = _actuated_torque(model, data, q, dq, impedance.actuator_ctrl(q_d, dq_d, tau_ff))
        np.testing.assert_allclose(total, expected, rtol=0, atol=TOL)
        # The actuator force alone (the `ctrl_tau` sensors, Feedback.tau) is the law without g(q).
        np.testing.assert_allclose(actuator, law, rtol=0, atol=TOL)


def test_total_torque_saturates_at_the_joint_limits(impedance, pin_model):
    model = load_scene("reach", 1 / 120)
    impedance.configure_actuators(model)
    data = mujoco.MjData(model)
    pin, pin_data = pin_model
    rng = np.random.default_rng(1)
    saturated = 0
    for _ in range(50):
        q = rng.uniform(JOINT.q_min, JOINT.q_max)
        dq = rng.uniform(-1.0, 1.0, N_JOINTS)
        q_d = q + rng.uniform(-0.5, 0.5, N_JOINTS)  # large errors: 600 Nm/rad * 0.5 rad >> 87 Nm
        expected = impedance.torque(q_d, np.zeros(N_JOINTS), q, dq) + pinocchio.computeGeneralizedGravity(
            pin, pin_data, q
        )
        total, _ = _actuated_torque(model, data, q, dq, impedance.actuator_ctrl(q_d, np.zeros(N_JOINTS)))
        np.testing.assert_allclose(total, np.clip(expected, -JOINT.tau_max, JOINT.tau_max), rtol=0, atol=TOL)
        saturated += int(np.any(np.abs(expected) > JOINT.tau_max))
    assert saturated > 25


def test_torque_law_by_hand():
    law = JointImpedance(np.full(7, 100.0), np.full(7, 10.0))
    q, dq = np.zeros(7), np.ones(7)
    # 100 * (0.1 - 0) + 10 * (0 - 1) + 2 = 10 - 10 + 2 = 2 per joint
    np.testing.assert_allclose(law.torque(np.full(7, 0.1), np.zeros(7), q, dq, 2.0), np.full(7, 2.0))
    # ctrl = K q_d + D dq_d + tau_ff = 100 * 0.1 + 10 * 0.5 + 2 = 17
    np.testing.assert_allclose(law.actuator_ctrl(np.full(7, 0.1), np.full(7, 0.5), 2.0), np.full(7, 17.0))


def test_zero_gains_leave_only_feedforward_and_gravity(pin_model):
    """JT: no feedback loop; the actuators pass tau_ff and MuJoCo adds g(q)."""
    model = load_scene("reach", 1 / 120)
    zero = JointImpedance(np.zeros(7), np.zeros(7))
    zero.configure_actuators(model)
    data = mujoco.MjData(model)
    pin, pin_data = pin_model
    q, dq, tau = np.full(7, -0.3) + [0, 0, 0, -1.0, 0, 1.5, 0], np.full(7, 0.7), np.linspace(-5, 5, 7)
    total, _ = _actuated_torque(model, data, q, dq, zero.actuator_ctrl(q + 1.0, dq + 1.0, tau))
    np.testing.assert_allclose(total, tau + pinocchio.computeGeneralizedGravity(pin, pin_data, q), rtol=0, atol=TOL)


@pytest.mark.parametrize("bad", [np.full(7, -1.0), np.full(6, 1.0), np.array([1, 1, 1, np.nan, 1, 1, 1.0])])
def test_invalid_gains_are_refused(bad):
    with pytest.raises(ValueError, match="stiffness"):
        JointImpedance(bad, np.ones(7))
    with pytest.raises(ValueError, match="damping"):
        JointImpedance(np.ones(7), bad)


def test_configure_actuators_needs_seven_actuators(impedance):
    with pytest.raises(ValueError, match="7 joint actuators"):
        impedance.configure_actuators(mujoco.MjModel.from_xml_path(str(ROBOT_MJCF)))
