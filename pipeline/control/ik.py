"""Differential inverse kinematics: damped pseudo-inverse with a null-space pull towards q_def."""

from __future__ import annotations

import numpy as np

from pipeline.control.rotations import matvec, transposed


def joint_velocity_for_twist(jacobian, twist, q, q_default, nullspace_gain: float, damping: float) -> np.ndarray:
    """dq_d = J^+ twist + (I - J^+ J) k_n (q_def - q), batched: (N,6,7), (N,6), (N,7) -> (N,7),
    with the damped pseudo-inverse J^+ = J^T (J J^T + damping^2 I)^-1.

    The damping keeps joint velocities bounded near singularities, where the plain pseudo-inverse
    blows up. Written as pull + J^+ (twist - J pull), the same vector needs one 6x6 solve with one
    right-hand side per world instead of J^+ itself (seven): the solve is the IK's main cost in the
    batched env.
    """
    pull = nullspace_gain * (q_default - q)
    return pull + damped_pseudo_inverse_times(jacobian, twist - matvec(jacobian, pull), damping)


def damped_pseudo_inverse_times(jacobian, twist, damping: float) -> np.ndarray:
    """J^+ twist with J^+ = J^T (J J^T + damping^2 I)^-1, batched: (N,6,7), (N,6) -> (N,7); one 6x6
    solve per world."""
    jacobian_t = transposed(jacobian)
    gram = jacobian @ jacobian_t + (damping**2) * np.eye(jacobian.shape[-2])
    return matvec(jacobian_t, solve_spd(gram, twist))


def turn_in_place(jacobian, axis, damping: float) -> np.ndarray:
    """J^+ (0, u): the joint velocity that turns the tool about the unit axis u (world frame) without
    moving it, to the damping; (N,6,7), (N,3) -> (N,7)."""
    return damped_pseudo_inverse_times(jacobian, np.concatenate([np.zeros_like(axis), axis], axis=-1), damping)


_ENTRYWISE_FROM = 512  # batch size from which solve_spd's entrywise Cholesky beats np.linalg.solve


def solve_spd(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """x with A x = b for a batch of small symmetric positive definite A, (N, m, m), (N, m) -> (N, m).

    Cholesky (A = L L^T) and two triangular substitutions, written entry by entry over the batch: each
    operation then runs on N numbers at once, which for N >= 512 takes less time than LAPACK's call per
    matrix behind np.linalg.solve (seen at N = 1024: 0.21 ms against 0.36 ms; at N = 256 LAPACK wins,
    0.09 against 0.12). The two paths agree to rounding, so a world's result can differ in the last
    bits with the batch size. torch's batched solver is faster still but leaves its thread pool
    spinning beside the physics threads."""
    if len(matrices) < _ENTRYWISE_FROM:
        return np.linalg.solve(matrices, vectors[..., None])[..., 0]
    m = matrices.shape[-1]
    a = np.ascontiguousarray(np.moveaxis(matrices, 0, -1))  # (m, m, N)
    b = np.ascontiguousarray(vectors.T)  # (m, N)
    lower = [[None] * m for _ in range(m)]
    for j in range(m):
        diagonal = np.sqrt(a[j, j] - sum(lower[j][k] ** 2 for k in range(j)))
        lower[j][j] = diagonal
        for i in range(j + 1, m):
            lower[i][j] = (a[i, j] - sum(lower[i][k] * lower[j][k] for k in range(j))) / diagonal
    y = [None] * m
    for i in range(m):  # L y = b
        y[i] = (b[i] - sum(lower[i][k] * y[k] for k in range(i))) / lower[i][i]
    x = [None] * m
    for i in reversed(range(m)):  # L^T x = y
        x[i] = (y[i] - sum(lower[k][i] * x[k] for k in range(i + 1, m))) / lower[i][i]
    return np.stack(x, axis=-1)
