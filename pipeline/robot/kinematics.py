"""Batched forward kinematics and end-effector Jacobian of the Panda, in numpy.

The chain (fixed body transforms, joint axes) is read from the MuJoCo model compiled from
`assets/panda.xml`, so it cannot drift from the simulated robot; tests check it against MuJoCo and
Pinocchio. One call is a hundred or so vectorised operations on (3, N) arrays whatever N, which is what
makes Cartesian action spaces nearly as cheap as joint ones in the batched environment.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.robot.limits import N_JOINTS


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


def _snap(x: np.ndarray, tolerance: float = 1e-12) -> np.ndarray:
    """Entries within tolerance of 0 or +-1 set to exactly that."""
    x = np.where(np.abs(x) < tolerance, 0.0, x)
    return np.where(np.abs(np.abs(x) - 1.0) < tolerance, np.sign(x), x)


@dataclass(frozen=True)
class EndEffectorState:
    position: np.ndarray  # (N, 3) world frame
    rotation: np.ndarray  # (N, 3, 3) world frame
    jacobian: np.ndarray  # (N, 6, 7): rows 0..2 linear, 3..5 angular velocity, world frame

    def select(self, rows) -> "EndEffectorState":
        return EndEffectorState(self.position[rows], self.rotation[rows], self.jacobian[rows])


class PandaKinematics:
    """Forward kinematics of the tool centre point (site `tcp`)."""

    def __init__(self, model: mujoco.MjModel, site: str = "tcp"):
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            raise ValueError(f"site {site!r} not found in the model")
        joint_bodies = [int(model.jnt_bodyid[j]) for j in range(N_JOINTS)]
        for j in range(N_JOINTS):
            if not (np.allclose(model.jnt_axis[j], [0, 0, 1]) and np.allclose(model.jnt_pos[j], 0)):
                raise ValueError("the kinematics assume every joint turns about its body's z axis at its origin")
        # Fixed transform from each joint body's parent frame to the body frame.
        self._offsets = np.array([model.body_pos[b] for b in joint_bodies])
        self._rotations = np.array([_quat_to_matrix(model.body_quat[b]) for b in joint_bodies])
        base = int(model.body_parentid[joint_bodies[0]])
        if base != 0 and not (np.allclose(model.body_pos[base], 0) and np.allclose(model.body_quat[base], [1, 0, 0, 0])):
            raise ValueError("the kinematics assume the robot base sits at the world origin")
        # Site pose relative to the last joint body, composing any fixed bodies in between (the hand).
        position, rotation = model.site_pos[site_id].copy(), _quat_to_matrix(model.site_quat[site_id])
        body = int(model.site_bodyid[site_id])
        while body != joint_bodies[-1]:
            body_rotation = _quat_to_matrix(model.body_quat[body])
            position = model.body_pos[body] + body_rotation @ position
            rotation = body_rotation @ rotation
            body = int(model.body_parentid[body])
        # The quaternions' rounding leaves 1e-17 where the chain has exact zeros and ones; exact values
        # let _combine skip those terms (a change far below the 1e-8 agreement the tests ask).
        self._rotations, self._offsets = _snap(self._rotations), _snap(self._offsets)
        self._tool_rotation, self._tool_position = _snap(rotation), _snap(position)
        # _single's weights as (index, weight) lists of their nonzero entries: the joint offsets (7), the
        # joint rotations' columns (21), the tool position, the tool rotation's columns (3).
        weights = (*self._offsets, *(column for r in self._rotations for column in r.T), self._tool_position, *self._tool_rotation.T)
        self._plans = [[(k, float(w)) for k, w in enumerate(row) if w != 0.0] for row in weights]

    def __call__(self, q: np.ndarray) -> EndEffectorState:
        q = np.atleast_2d(q)
        n = q.shape[0]
        joint_major = np.ascontiguousarray(q.T)  # (7, N): one contiguous row per joint
        cos, sin = np.cos(joint_major), np.sin(joint_major)
        if n == 1 and q.dtype == np.float64:
            return self._single(cos[:, 0].tolist(), sin[:, 0].tolist())
        # Frames as columns (x, y, z axes and origin), each (3, N): the fixed transforms are constants,
        # so composing with one is a few scaled copies of columns (see _combine), and a joint's turn
        # about z mixes only the x and y columns.
        columns = [np.eye(3)[:, k, None] for k in range(3)]
        origin = np.zeros((3, 1))
        axes, origins = np.empty((N_JOINTS, 3, n)), np.empty((N_JOINTS, 3, n))
        for j in range(N_JOINTS):
            origin = origin + _combine(columns, self._offsets[j])
            x, y, z = (_combine(columns, self._rotations[j][:, k]) for k in range(3))
            columns = [cos[j] * x + sin[j] * y, cos[j] * y - sin[j] * x, np.broadcast_to(z, (3, n))]
            axes[j], origins[j] = columns[2], origin
        tcp = origin + _combine(columns, self._tool_position)
        rotation = np.stack([_combine(columns, self._tool_rotation[:, k]) for k in range(3)], axis=1)  # (3, 3, N)
        lever = tcp[None] - origins  # (7, 3, N)
        linear = np.stack([axes[:, 1] * lever[:, 2] - axes[:, 2] * lever[:, 1],
                           axes[:, 2] * lever[:, 0] - axes[:, 0] * lever[:, 2],
                           axes[:, 0] * lever[:, 1] - axes[:, 1] * lever[:, 0]], axis=1)
        jacobian = np.empty((n, 6, N_JOINTS))
        jacobian[:, :3], jacobian[:, 3:] = linear.transpose(2, 1, 0), axes.transpose(2, 1, 0)
        return EndEffectorState(np.ascontiguousarray(tcp.T), np.ascontiguousarray(rotation.transpose(2, 0, 1)), jacobian)

    def _single(self, cos: list[float], sin: list[float]) -> EndEffectorState:
        """One world (a single Gymnasium env): the same operations in the same order on Python floats,
        so bit-identical to the batched path, at a quarter of its time (numpy's per-call cost dominates
        at N = 1). tests/unit/test_robot_model.py holds the two equal."""
        plans = self._plans
        columns = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        o0 = o1 = o2 = 0.0
        axes, origins = [], []
        for j in range(N_JOINTS):
            d0, d1, d2 = _combine_single(columns, plans[j])
            o0, o1, o2 = o0 + d0, o1 + d1, o2 + d2
            base = N_JOINTS + 3 * j
            x0, x1, x2 = _combine_single(columns, plans[base])
            y0, y1, y2 = _combine_single(columns, plans[base + 1])
            z = _combine_single(columns, plans[base + 2])
            c, s = cos[j], sin[j]
            columns = ((c * x0 + s * y0, c * x1 + s * y1, c * x2 + s * y2), (c * y0 - s * x0, c * y1 - s * x1, c * y2 - s * x2), z)
            axes.append(z)
            origins.append((o0, o1, o2))
        d0, d1, d2 = _combine_single(columns, plans[4 * N_JOINTS])
        t0, t1, t2 = o0 + d0, o1 + d1, o2 + d2
        r0, r1, r2 = (_combine_single(columns, plans[4 * N_JOINTS + 1 + k]) for k in range(3))  # columns of R
        linear = []
        for (a0, a1, a2), (p0, p1, p2) in zip(axes, origins):
            l0, l1, l2 = t0 - p0, t1 - p1, t2 - p2
            linear.append((a1 * l2 - a2 * l1, a2 * l0 - a0 * l2, a0 * l1 - a1 * l0))
        jacobian = [*zip(*linear), *zip(*axes)]  # rows: linear x, y, z, angular x, y, z; one column per joint
        rotation = [[r0[0], r1[0], r2[0]], [r0[1], r1[1], r2[1]], [r0[2], r1[2], r2[2]]]
        return EndEffectorState(np.array([[t0, t1, t2]]), np.array([rotation]), np.array([jacobian]))


def _combine_single(columns, plan: list[tuple[int, float]]) -> tuple[float, float, float]:
    """_combine on one world's columns (3 floats each); plan: the nonzero (index, weight) pairs."""
    total = None
    for k, weight in plan:
        c0, c1, c2 = columns[k]
        term = (c0, c1, c2) if weight == 1.0 else (-c0, -c1, -c2) if weight == -1.0 else (weight * c0, weight * c1, weight * c2)
        total = term if total is None else (total[0] + term[0], total[1] + term[1], total[2] + term[2])
    return (0.0, 0.0, 0.0) if total is None else total


def _combine(columns: list[np.ndarray], weights: np.ndarray):
    """sum_k weights[k] * columns[k], skipping zero weights and multiplying by none of +-1: the Panda's
    fixed rotations are signed permutations and its link offsets lie along one axis, so most terms
    cost nothing."""
    total = None
    for column, weight in zip(columns, weights):
        if weight == 0.0:
            continue
        term = column if weight == 1.0 else -column if weight == -1.0 else weight * column
        total = term if total is None else total + term
    return np.zeros((3, 1)) if total is None else total
