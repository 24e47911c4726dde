"""The Panda model: MuJoCo, Pinocchio (built from the same MJCF) and PandaKinematics agree.

No simulation: MuJoCo only evaluates kinematics and dynamics at given states (mj_forward).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio
import pytest

from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.limits import JOINT, N_JOINTS, Q_DEFAULT
from pipeline.robot.model import ROBOT_MJCF, JointDynamics, load_pinocchio, load_scene

TOL = 1e-8
N_CONFIGS = 100


def _configurations(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(JOINT.q_min, JOINT.q_max, (N_CONFIGS, N_JOINTS))


def _mujoco_reference(model: mujoco.MjModel, q: np.ndarray):
    """End-effector position, rotation, 6x7 Jacobian (linear; angular, world frame), g(q) twice."""
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    data.qpos[:N_JOINTS] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    jac_pos, jac_rot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac_pos, jac_rot, site)
    jacobian = np.vstack([jac_pos, jac_rot])[:, :N_JOINTS]
    # At zero velocity the bias force is gravity alone; qfrc_gravcomp is what the actuators add back.
    return (
        data.site_xpos[site].copy(),
        data.site_xmat[site].reshape(3, 3).copy(),
        jacobian,
        data.qfrc_bias[:N_JOINTS].copy(),
        data.qfrc_gravcomp[:N_JOINTS].copy(),
    )


def _pinocchio_reference(model, data, q: np.ndarray):
    frame = model.getFrameId("tcp")
    pinocchio.forwardKinematics(model, data, q)
    pinocchio.updateFramePlacements(model, data)
    jacobian = pinocchio.computeFrameJacobian(model, data, q, frame, pinocchio.LOCAL_WORLD_ALIGNED)
    gravity = pinocchio.computeGeneralizedGravity(model, data, q)
    placement = data.oMf[frame]
    return placement.translation.copy(), placement.rotation.copy(), jacobian.copy(), gravity.copy()


@pytest.fixture(scope="module")
def pin_model():
    return load_pinocchio()


def test_pinocchio_builds_the_arm_with_a_tcp_frame(pin_model):
    model, _ = pin_model
    assert model.nq == N_JOINTS and model.nv == N_JOINTS
    assert model.existFrame("tcp")
    assert np.allclose(model.gravity.linear, [0.0, 0.0, -9.81])


@pytest.mark.parametrize("scene", ["reach", "push"])
def test_mujoco_and_pinocchio_agree(scene, pin_model):
    """End-effector position, Jacobian and gravity torques within 1e-8 over 100 random configurations."""
    model = load_scene(scene, 1 / 120)
    pin, pin_data = pin_model
    assert np.allclose(model.opt.gravity, pin.gravity.linear)
    for q in _configurations():
        x_mj, r_mj, j_mj, g_mj, gc_mj = _mujoco_reference(model, q)
        x_pin, r_pin, j_pin, g_pin = _pinocchio_reference(pin, pin_data, q)
        np.testing.assert_allclose(x_mj, x_pin, rtol=0, atol=TOL)
        np.testing.assert_allclose(r_mj, r_pin, rtol=0, atol=TOL)
        np.testing.assert_allclose(j_mj, j_pin, rtol=0, atol=TOL)
        np.testing.assert_allclose(g_mj, g_pin, rtol=0, atol=TOL)
        np.testing.assert_allclose(gc_mj, g_pin, rtol=0, atol=TOL)
    # The comparison is not vacuous: gravity torques are tens of Nm somewhere in the sample.
    assert max(np.abs(_pinocchio_reference(pin, pin_data, q)[3]).max() for q in _configurations()[:10]) > 5.0


def test_panda_kinematics_agrees_with_mujoco_and_pinocchio(pin_model):
    model = load_scene("reach", 1 / 120)
    kinematics = PandaKinematics(model)
    pin, pin_data = pin_model
    qs = _configurations(seed=1)
    ee = kinematics(qs)  # batched: all 100 configurations in one call
    assert ee.position.shape == (N_CONFIGS, 3) and ee.rotation.shape == (N_CONFIGS, 3, 3)
    assert ee.jacobian.shape == (N_CONFIGS, 6, N_JOINTS)
    for i, q in enumerate(qs):
        x_mj, r_mj, j_mj, _, _ = _mujoco_reference(model, q)
        x_pin, r_pin, j_pin, _ = _pinocchio_reference(pin, pin_data, q)
        for x, r, j in ((x_mj, r_mj, j_mj), (x_pin, r_pin, j_pin)):
            np.testing.assert_allclose(ee.position[i], x, rtol=0, atol=TOL)
            np.testing.assert_allclose(ee.rotation[i], r, rtol=0, atol=TOL)
            np.testing.assert_allclose(ee.jacobian[i], j, rtol=0, atol=TOL)
    # A single configuration (1-D input) works too.
    single = kinematics(Q_DEFAULT)
    np.testing.assert_allclose(single.position[0], _mujoco_reference(model, Q_DEFAULT)[0], rtol=0, atol=TOL)


def test_default_pose_is_in_front_of_the_robot_pointing_down():
    ee = PandaKinematics(load_scene("reach", 1 / 120))(Q_DEFAULT)
    # Franka's "ready" pose: the flange about 0.3 m in front of the base and 0.5 m up, the tool along -z.
    assert 0.25 < ee.position[0, 0] < 0.35 and abs(ee.position[0, 1]) < 1e-9 and 0.4 < ee.position[0, 2] < 0.6
    np.testing.assert_allclose(ee.rotation[0][:, 2], [0.0, 0.0, -1.0], atol=1e-9)


def test_kinematics_rejects_an_unknown_site():
    with pytest.raises(ValueError, match="nowhere"):
        PandaKinematics(load_scene("reach", 1 / 120), site="nowhere")


def test_load_scene_applies_timestep_joint_dynamics_and_torque_limits():
    model = load_scene("push", 0.001, JointDynamics(armature=0.2, damping=3.0))
    assert model.opt.timestep == 0.001
    np.testing.assert_array_equal(model.dof_armature[:N_JOINTS], 0.2)
    np.testing.assert_array_equal(model.dof_damping[:N_JOINTS], 3.0)
    np.testing.assert_array_equal(model.jnt_actfrcrange[:N_JOINTS, 1], JOINT.tau_max)
    np.testing.assert_array_equal(model.jnt_range[:N_JOINTS, 0], JOINT.q_min)
    np.testing.assert_array_equal(model.jnt_range[:N_JOINTS, 1], JOINT.q_max)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET
    # The object's free joint keeps MuJoCo's defaults.
    assert model.dof_armature[N_JOINTS:].max() == 0.0
    with pytest.raises(ValueError, match="valid: reach, push"):
        load_scene("stack", 0.001)


def test_robot_mjcf_is_the_one_both_load():
    # The scenes include panda.xml; Pinocchio reads it directly (merging the fixed hand into link 7).
    pin, _ = load_pinocchio()
    model = mujoco.MjModel.from_xml_path(str(ROBOT_MJCF))
    assert model.nq == N_JOINTS and model.nu == 0
    np.testing.assert_allclose(sum(i.mass for i in pin.inertias), model.body_mass.sum(), atol=1e-12)
    np.testing.assert_allclose(pin.lowerPositionLimit, JOINT.q_min, atol=1e-12)
    np.testing.assert_allclose(pin.upperPositionLimit, JOINT.q_max, atol=1e-12)
