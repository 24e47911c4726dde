"""Batched rotation helpers (arrays shaped (..., 3, 3) and (..., k)).

CP represents orientation targets in the continuous 6D representation of Zhou et al. (CVPR 2019,
"On the continuity of rotation representations in neural networks"): the first two columns of the
rotation matrix. CV commands angular velocity as rates of intrinsic XYZ Euler angles
(R = Rx(roll) Ry(pitch) Rz(yaw)), as the paper does.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

_EPS = 1e-9


# Speed notes (the batched env calls these every step on (N, 3) and (N, 3, 3) arrays): a reduction over
# a last axis of length 3 costs several times a few elementwise operations on its components, and
# filling an empty array beats np.stack; so dot products go through einsum and matrices are filled.


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis; np.cross's generality costs more than the arithmetic at our sizes."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0], out[..., 1], out[..., 2] = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return out


def matvec(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Batched matrix times vector, (..., m, n), (..., n) -> (..., m): matmul is 3x faster than einsum here."""
    return (matrices @ vectors[..., None])[..., 0]


def transposed(matrices: np.ndarray) -> np.ndarray:
    """The batch's transposes, contiguous: matmul with a transposed view takes twice as long."""
    return np.ascontiguousarray(np.swapaxes(matrices, -1, -2))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(x, x))[..., None]


def to_6d(rotation: np.ndarray) -> np.ndarray:
    """First two columns of R, concatenated: (..., 3, 3) -> (..., 6)."""
    return np.concatenate([rotation[..., :, 0], rotation[..., :, 1]], axis=-1)


def from_6d(x6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt of the two 3-vectors in x6: (..., 6) -> (..., 3, 3).

    A degenerate input still gives a rotation, so a policy output can never produce NaN: a zero first
    vector stands for the x axis, and a second vector parallel to the first (or zero) is replaced by a
    unit vector orthogonal to it.
    """
    a1, a2 = x6[..., :3], x6[..., 3:6]
    n1 = _norm(a1)
    b1 = a1 / np.maximum(n1, _EPS)
    if np.any(n1 <= _EPS):  # rare: a zero first vector stands for the x axis
        b1[n1[..., 0] <= _EPS] = [1.0, 0.0, 0.0]
    a2 = a2 - _dot(b1, a2)[..., None] * b1
    n2 = _norm(a2)
    b2 = a2 / np.maximum(n2, _EPS)
    degenerate = n2[..., 0] <= _EPS
    if np.any(degenerate):  # rare: any unit vector orthogonal to b1 will do
        c1 = b1[degenerate]
        fallback = cross(c1, np.array([0.0, 0.0, 1.0]))
        fallback = np.where(_norm(fallback) > 1e-6, fallback, cross(c1, np.array([0.0, 1.0, 0.0])))
        b2[degenerate] = fallback / _norm(fallback)
    rotation = np.empty(x6.shape[:-1] + (3, 3))
    rotation[..., 0], rotation[..., 1], rotation[..., 2] = b1, b2, cross(b1, b2)
    return rotation


def log_map(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of R: (..., 3, 3) -> (..., 3)."""
    trace = rotation[..., 0, 0] + rotation[..., 1, 1] + rotation[..., 2, 2]
    cos = np.clip((trace - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    skew = np.empty(rotation.shape[:-1])
    skew[..., 0] = rotation[..., 2, 1] - rotation[..., 1, 2]
    skew[..., 1] = rotation[..., 0, 2] - rotation[..., 2, 0]
    skew[..., 2] = rotation[..., 1, 0] - rotation[..., 0, 1]
    sin = np.sin(angle)
    small = angle < 1e-6
    near_pi = np.pi - angle < 1e-4
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small | near_pi, 1.0, sin)))[..., None]
    result = scale * skew
    if np.any(near_pi):
        # Near pi the skew part vanishes; the axis comes from the symmetric part of R.
        sym = (rotation[near_pi] + np.swapaxes(rotation[near_pi], -1, -2)) / 2.0 - np.eye(3) * cos[near_pi][
            ..., None, None
        ]
        column = np.argmax(np.linalg.norm(sym, axis=-2), axis=-1)
        axis = np.take_along_axis(sym, column[..., None, None].repeat(3, axis=-2), axis=-1)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        # Pick the axis sign that agrees with the (small) skew part.
        sign = np.where(np.sum(axis * skew[near_pi], axis=-1, keepdims=True) < 0, -1.0, 1.0)
        result[near_pi] = sign * axis * angle[near_pi][..., None]
    return result


def exp_map(rotvec: np.ndarray) -> np.ndarray:
    """R = exp([rotvec]x) by Rodrigues' formula, the inverse of log_map: (..., 3) -> (..., 3, 3).

    With the unit axis (x, y, z) and angle t: R = cos t I + sin t [axis]x + (1 - cos t) axis axis^T.
    """
    angle = np.sqrt(_dot(rotvec, rotvec))
    axis = rotvec / np.maximum(angle, _EPS)[..., None]
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    vx, vy, vz, sx, sy, sz = v * x, v * y, v * z, s * x, s * y, s * z
    vxy, vxz, vyz = vx * y, vx * z, vy * z
    rotation = np.empty(rotvec.shape[:-1] + (3, 3))
    rotation[..., 0, 0], rotation[..., 0, 1], rotation[..., 0, 2] = c + vx * x, vxy - sz, vxz + sy
    rotation[..., 1, 0], rotation[..., 1, 1], rotation[..., 1, 2] = vxy + sz, c + vy * y, vyz - sx
    rotation[..., 2, 0], rotation[..., 2, 1], rotation[..., 2, 2] = vxz - sy, vyz + sx, c + vz * z
    return rotation


def euler_xyz(rotation: np.ndarray) -> np.ndarray:
    """Intrinsic XYZ Euler angles (roll, pitch, yaw) with R = Rx Ry Rz: (..., 3, 3) -> (..., 3)."""
    roll = np.arctan2(-rotation[..., 1, 2], rotation[..., 2, 2])
    pitch = np.arctan2(rotation[..., 0, 2], np.hypot(rotation[..., 1, 2], rotation[..., 2, 2]))
    # Yaw from Rx(roll)^T R = Ry(pitch) Rz(yaw), whose second row is (sin yaw, cos yaw, 0). Unlike
    # atan2(-R01, R00) (0/0 at pitch = +-pi/2) this stays exact at and near gimbal lock, where it
    # absorbs whatever roll the first line returned.
    cos_roll, sin_roll = np.cos(roll), np.sin(roll)
    yaw = np.arctan2(
        cos_roll * rotation[..., 1, 0] + sin_roll * rotation[..., 2, 0],
        cos_roll * rotation[..., 1, 1] + sin_roll * rotation[..., 2, 1],
    )
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_rate_matrix(euler: np.ndarray) -> np.ndarray:
    """E(roll, pitch) with omega_world = E @ euler_rates for intrinsic XYZ angles: (..., 3) -> (..., 3, 3)."""
    roll, pitch = euler[..., 0], euler[..., 1]
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    matrix = np.zeros(euler.shape[:-1] + (3, 3))
    matrix[..., 0, 0], matrix[..., 0, 2] = 1.0, sp
    matrix[..., 1, 1], matrix[..., 1, 2] = cr, -sr * cp
    matrix[..., 2, 1], matrix[..., 2, 2] = sr, cr * cp
    return matrix


def euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """E(roll, pitch)^-1 omega in closed form, (..., 3), (..., 3) -> (..., 3). det E = cos(pitch): at
    gimbal lock (pitch = +-pi/2) the rates are undefined and come out huge rather than NaN."""
    roll, pitch = euler[..., 0], euler[..., 1]
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    cp = np.where(np.abs(cp) < 1e-12, np.copysign(1e-12, cp), cp)
    w0, w1, w2 = omega[..., 0], omega[..., 1], omega[..., 2]
    rates = np.empty(np.broadcast_shapes(euler.shape, omega.shape))
    rates[..., 2] = (cr * w2 - sr * w1) / cp
    rates[..., 1] = cr * w1 + sr * w2
    rates[..., 0] = w0 - sp * rates[..., 2]
    return rates


def rotation_xyz(euler: np.ndarray) -> np.ndarray:
    """R = Rx(roll) Ry(pitch) Rz(yaw): (..., 3) -> (..., 3, 3)."""

    def axis_rotation(angle, i, j):
        c, s = np.cos(angle), np.sin(angle)
        r = np.broadcast_to(np.eye(3), angle.shape + (3, 3)).copy()
        r[..., i, i], r[..., j, j], r[..., i, j], r[..., j, i] = c, c, -s, s
        return r

    return axis_rotation(euler[..., 0], 1, 2) @ axis_rotation(euler[..., 1], 2, 0) @ axis_rotation(euler[..., 2], 0, 1)


def tilt(rotation: np.ndarray) -> np.ndarray:
    """The angle (rad) between each rotation's z axis and straight down (world -z): (..., 3, 3) -> (...)."""
    return np.arccos(np.clip(-rotation[..., 2, 2], -1.0, 1.0))


def bound_tilt(rotation: np.ndarray, max_tilt: float) -> np.ndarray:
    """Rotations whose z axis is tilted more than max_tilt (rad) from straight down (world -z), turned
    back onto that cone's edge about the horizontal axis z x (-z_world): the least turn that does it, so
    the heading about the vertical is kept. (..., 3, 3) -> (..., 3, 3); within the cone, unchanged."""
    axis, defined = _tilting_axis(rotation)
    excess = np.maximum(tilt(rotation) - max_tilt, 0.0)
    axis = np.where(defined[..., None], axis, np.array([1.0, 0.0, 0.0]))  # z straight up: any
    return exp_map(axis * excess[..., None]) @ rotation


def _tilting_axis(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unit horizontal axis z x (-z_world) about which a positive turn brings the z axis towards
    straight down, and where it is defined (not with z straight down or up): (..., 3), (...)."""
    axis = cross(rotation[..., :, 2], np.array([0.0, 0.0, -1.0]))
    length = _norm(axis)
    return axis / np.maximum(length, _EPS), length[..., 0] > _EPS


def bound_tilt_rate(rotation: np.ndarray, omega: np.ndarray, max_tilt: float) -> np.ndarray:
    """Angular velocities (world frame) with the part that tilts the z axis further from straight down
    (world -z) taken out where a rotation is at or beyond max_tilt (rad): the velocity's analogue of
    bound_tilt, for spaces that command a rate. (..., 3, 3), (..., 3) -> (..., 3); within the cone, unchanged."""
    axis, defined = _tilting_axis(rotation)
    toward = _dot(omega, axis)
    away = (tilt(rotation) >= max_tilt) & (toward < 0.0) & defined
    return omega - np.where(away, toward, 0.0)[..., None] * axis


def bound_tilt_joint_motion(
    rotation: np.ndarray,
    angular_jacobian: np.ndarray,
    motion: np.ndarray,
    max_tilt: float,
    turn_in_place: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Joint motions (velocities, or offsets q_d - q) with the part that tilts the z axis further from
    straight down (world -z) taken out where a rotation is at or beyond max_tilt (rad): bound_tilt_rate
    for spaces that command joints. A motion m turns the tool at J_w m, whose part about the tilting
    axis u is m . g with g = J_w^T u; where that tilts further (m . g < 0) it is taken out along a
    direction d, m - (m . g) / (g . d) d. Without turn_in_place d = g, the least change of m; with it
    d = turn_in_place(rows, u[rows]) for the rows that tilt further (a boolean mask over the batch),
    e.g. ik.turn_in_place, the motion that turns the tool about u without moving it, so the hand's
    linear velocity is kept; it is called only for those rows.
    (..., 3, 3), (..., 3, 7), (..., 7) -> (..., 7); within the cone, unchanged."""
    axis, defined = _tilting_axis(rotation)
    g = matvec(transposed(angular_jacobian), axis)
    toward = _dot(motion, g)
    further = (tilt(rotation) >= max_tilt) & (toward < 0.0) & defined
    direction = g
    if turn_in_place is not None:
        direction = np.zeros_like(g)
        if further.any():
            direction[further] = turn_in_place(further, axis[further])
    along = _dot(g, direction)
    away = further & (along > _EPS)
    return motion - np.where(away, toward / np.maximum(along, _EPS), 0.0)[..., None] * direction
