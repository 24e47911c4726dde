"""Load the Panda scenes for MuJoCo and the robot for Pinocchio, from the one MJCF source."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from pipeline.robot.limits import JOINT, N_JOINTS

ASSETS = Path(str(resources.files("pipeline.robot") / "assets"))
ROBOT_MJCF = ASSETS / "panda.xml"
SCENES = ("reach", "push")


@dataclass(frozen=True)
class JointDynamics:
    """Per-joint armature (kg m^2) and viscous damping (Nms/rad) of the simulated robot."""

    armature: float = 0.1
    damping: float = 1.0


def load_scene(scene: str, timestep: float, dynamics: JointDynamics = JointDynamics()) -> mujoco.MjModel:
    """The task's MuJoCo model with the simulation's timestep, joint dynamics and torque limits."""
    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; valid: {', '.join(SCENES)}")
    model = mujoco.MjModel.from_xml_path(str(ASSETS / f"{scene}.xml"))
    model.opt.timestep = timestep
    # An unstable world must show up as NaN for the environment to flag and reset, not be silently
    # reset to qpos0 by MuJoCo.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    model.dof_armature[:N_JOINTS] = dynamics.armature
    model.dof_damping[:N_JOINTS] = dynamics.damping
    # The joint saturates the total torque (controller + gravity compensation), as Franka's does.
    model.jnt_actfrclimited[:N_JOINTS] = 1
    model.jnt_actfrcrange[:N_JOINTS] = np.stack([-JOINT.tau_max, JOINT.tau_max], axis=1)
    # Armature feeds constants MuJoCo derives when it compiles (dof_M0, invweights): recompute them.
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def load_pinocchio():
    """(model, data) of the arm for Pinocchio, built from the same MJCF."""
    import pinocchio

    model = pinocchio.buildModelFromMJCF(str(ROBOT_MJCF))
    return model, model.createData()
