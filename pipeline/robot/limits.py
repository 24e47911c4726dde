"""Franka Emika Panda limits, from Franka's datasheet (the one place they live).

Every controller, safety layer, constraint check and action-space scaling reads them from here.
Joint arrays are ordered joint 1..7.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_JOINTS = 7

#: The default ("neutral") configuration the episodes start from and the null space pulls towards.
Q_DEFAULT = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def _frozen(values) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class JointLimits:
    q_min: np.ndarray = field(
        default_factory=lambda: _frozen([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    )
    q_max: np.ndarray = field(
        default_factory=lambda: _frozen([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    )
    dq_max: np.ndarray = field(
        default_factory=lambda: _frozen([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
    )
    ddq_max: np.ndarray = field(default_factory=lambda: _frozen([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]))
    dddq_max: np.ndarray = field(
        default_factory=lambda: _frozen([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
    )
    tau_max: np.ndarray = field(default_factory=lambda: _frozen([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]))
    dtau_max: np.ndarray = field(default_factory=lambda: _frozen([1000.0] * N_JOINTS))


@dataclass(frozen=True)
class CartesianLimits:
    """End-effector limits: translation (m, m/s, ...) and rotation (rad, rad/s, ...)."""

    v_trans: float = 1.7
    a_trans: float = 13.0
    j_trans: float = 6500.0
    v_rot: float = 2.5
    a_rot: float = 25.0
    j_rot: float = 12500.0


JOINT = JointLimits()
CARTESIAN = CartesianLimits()

#: Names of the constraints that ECV counts, in the order the trajectory columns use.
CONSTRAINTS = ("joint_position", "joint_velocity", "joint_acceleration", "joint_jerk", "torque", "torque_rate")
