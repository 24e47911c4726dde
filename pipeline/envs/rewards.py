"""The reward terms of the paper's appendix, one pure function each, batched over worlds.

Every scale (lambda) and threshold comes from conf/task/*.yaml. The distance term takes a length
scale sigma: lambda_r / (1 + (d / sigma)^2). sigma = 1 m is the paper's literal formula, which is
nearly flat over the workspace (0.92 at 30 cm); sigma = 0.1 m keeps the shape and makes it learnable.
"""

from __future__ import annotations

import numpy as np

try:  # np.einsum's C call, which np.einsum makes (optimize=False) after a microsecond of Python
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - another numpy layout: the public function, same results
    _einsum = np.einsum


def _squared_norm(x: np.ndarray) -> np.ndarray:
    """|x|^2 over the last axis; einsum takes a third of the time of a sum over a short axis."""
    return _einsum("...i,...i->...", x, x)


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance between rows: (N, 3), (N, 3) -> (N,)."""
    return np.sqrt(_squared_norm(a - b))


def approach_point(obj: np.ndarray, goal: np.ndarray, offset: float) -> np.ndarray:
    """The point `offset` behind the object on the table, on the side away from the goal: where a hand
    that pushes the object toward the goal touches it. offset 0 is the object itself."""
    if offset == 0.0:
        return obj
    away = obj[:, :2] - goal[:, :2]
    away = away / np.maximum(np.sqrt(_squared_norm(away)), 1e-6)[:, None]
    point = obj.copy()
    point[:, :2] += offset * away
    return point


def distance_reward(d: np.ndarray, scale: float, length_scale: float) -> np.ndarray:
    """r_dist = lambda_r / (1 + (d / sigma)^2)."""
    return scale / (1.0 + (d / length_scale) ** 2)


def exact_reward(d: np.ndarray, dq: np.ndarray, epsilon: float, scale: float, stillness: float = 1.0) -> np.ndarray:
    """r_exact = 1(d < eps) (lambda_eps + stillness / (1 + 100 |dq|^2)): a bonus for being there, and
    still. stillness 1 is the paper's term."""
    return (d < epsilon) * (scale + stillness / (1.0 + 100.0 * _squared_norm(dq)))


def velocity_penalty(dq: np.ndarray, scale: float) -> np.ndarray:
    """r_vel = lambda_q |dq|^2."""
    return scale * _squared_norm(dq)


def neutral_penalty(q: np.ndarray, q_default: np.ndarray, scale: float) -> np.ndarray:
    """r_neutral = lambda_n |q_def - q|."""
    return scale * np.sqrt(_squared_norm(q_default - q))


def limit_penalty(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, scale: float) -> np.ndarray:
    """r_limit = lambda_l sum over joints and both limits of exp(-30 (q - q_lim)^2)."""
    return scale * (np.exp(-30.0 * (q - q_min) ** 2) + np.exp(-30.0 * (q - q_max) ** 2)).sum(axis=-1)


def smoothness_penalty(a: np.ndarray, a_previous: np.ndarray, scale: float) -> np.ndarray:
    """r_smooth = lambda_s |a_t - a_{t-1}|."""
    return scale * np.sqrt(_squared_norm(a - a_previous))


def collision_penalty(z_ee: np.ndarray, height: float, scale: float) -> np.ndarray:
    """r_col = lambda_c 1(z_ee < height): the end effector too close to the table."""
    return scale * (z_ee < height)
