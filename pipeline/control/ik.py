"""Differential inverse kinematics: damped pseudo-inverse with a null-space pull towards q_def."""
from __future__ import annotations

import numpy as np


def damped_pinv(jacobian: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + damping^2 I)^-1 for a batch of Jacobians (N, m, n) -> (N, n, m).

    The damping keeps joint velocities bounded near singularities, where the plain
    pseudo-inverse blows up.
    """
    m = jacobian.shape[-2]
    gram = jacobian @ np.swapaxes(jacobian, -1, -2) + (damping**2) * np.eye(m)
    return np.swapaxes(np.linalg.solve(gram, jacobian), -1, -2)


def joint_velocity_for_twist(jacobian, twist, q, q_default, nullspace_gain: float, damping: float) -> np.ndarray:
    """dq_d = J^+ twist + (I - J^+ J) k_n (q_def - q), batched: (N,6,7), (N,6), (N,7) -> (N,7)."""
    pinv = damped_pinv(jacobian, damping)
    primary = np.einsum("nij,nj->ni", pinv, twist)
    pull = nullspace_gain * (q_default - q)
    projected = pull - np.einsum("nij,nj->ni", pinv, np.einsum("nij,nj->ni", jacobian, pull))
    return primary + projected
