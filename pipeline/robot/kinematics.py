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

    def select(self, rows) -> EndEffectorState:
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
        if base != 0 and not (
            np.allclose(model.body_pos[base], 0) and np.allclose(model.body_quat[base], [1, 0, 0, 0])
        ):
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
        weights = (
            *self._offsets,
            *(column for r in self._rotations for column in r.T),
            self._tool_position,
            *self._tool_rotation.T,
        )
        self._plans = [[(k, float(w)) for k, w in enumerate(row) if w != 0.0] for row in weights]
        self._fk = None  # _single's function, compiled on first use

    def __call__(self, q: np.ndarray) -> EndEffectorState:
        q = q if type(q) is np.ndarray and q.ndim == 2 else np.atleast_2d(q)
        n = q.shape[0]
        if n == 1 and q.dtype == np.float64:
            return self._single(np.cos(q[0]).tolist(), np.sin(q[0]).tolist())
        joint_major = np.ascontiguousarray(q.T)  # (7, N): one contiguous row per joint
        cos, sin = np.cos(joint_major), np.sin(joint_major)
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
        linear = np.stack(
            [
                axes[:, 1] * lever[:, 2] - axes[:, 2] * lever[:, 1],
                axes[:, 2] * lever[:, 0] - axes[:, 0] * lever[:, 2],
                axes[:, 0] * lever[:, 1] - axes[:, 1] * lever[:, 0],
            ],
            axis=1,
        )
        jacobian = np.empty((n, 6, N_JOINTS))
        jacobian[:, :3], jacobian[:, 3:] = linear.transpose(2, 1, 0), axes.transpose(2, 1, 0)
        return EndEffectorState(
            np.ascontiguousarray(tcp.T), np.ascontiguousarray(rotation.transpose(2, 0, 1)), jacobian
        )

    def _single(self, cos: list[float], sin: list[float]) -> EndEffectorState:
        """One world (a single Gymnasium env): the batched path's operations in the same order on Python
        floats, so bit-identical to it, as one straight-line function of this chain (_single_world_source),
        at a tenth of its time (numpy's per-call cost dominates at N = 1). tests/unit/test_single_world.py
        holds the two equal."""
        if self._fk is None:
            namespace: dict = {}
            exec(compile(_single_world_source(self._plans), f"<PandaKinematics {id(self)}>", "exec"), namespace)
            self._fk = namespace["fk"]
        values = np.array(self._fk(cos, sin))  # one array for the three: a conversion costs more than its size
        return EndEffectorState(values[None, :3], values[3:12].reshape(1, 3, 3), values[12:].reshape(1, 6, 7))


def _single_world_source(plans: list[list[tuple[int, float]]]) -> str:
    """Python source of fk(cos, sin) -> [tcp (3), rotation (9), jacobian (42)], row-major, for one world:
    __call__'s loop unrolled over the joints with _combine's terms written out (plans: the nonzero (index,
    weight) pairs of the joint offsets (7), the joint rotations' columns (21), the tool position and rotation
    columns (3)). Every product and sum of the batched path appears once, in its order; variables hold floats."""
    lines = ["def fk(cos, sin):"]
    columns = [[repr(float(i == k)) for i in range(3)] for k in range(3)]  # the identity's columns, as numbers
    origin = ["0.0"] * 3

    def combine(plan):  # _combine: terms in order, a weight of 1 or -1 multiplies nothing
        total = None
        for k, weight in plan:
            term = [c if weight == 1.0 else f"(-{c})" if weight == -1.0 else f"({weight!r} * {c})" for c in columns[k]]
            total = term if total is None else [f"({a} + {b})" for a, b in zip(total, term)]
        return ["0.0"] * 3 if total is None else total

    def assign(names, values):
        lines.append(f"    {', '.join(names)} = {', '.join(values)}")
        return names

    n = len(plans) // 4 - 1  # the joints: 7 offsets + 21 rotation columns + 4 tool rows
    for j in range(n):
        origin = assign([f"o{j}_{i}" for i in range(3)], [f"{o} + {d}" for o, d in zip(origin, combine(plans[j]))])
        x, y, z = (assign([f"r{j}_{k}_{i}" for i in range(3)], combine(plans[n + 3 * j + k])) for k in range(3))
        columns = [
            assign([f"x{j}_{i}" for i in range(3)], [f"cos[{j}] * {a} + sin[{j}] * {b}" for a, b in zip(x, y)]),
            assign([f"y{j}_{i}" for i in range(3)], [f"cos[{j}] * {b} - sin[{j}] * {a}" for a, b in zip(x, y)]),
            z,
        ]
    tcp = assign(["t0", "t1", "t2"], [f"{o} + {d}" for o, d in zip(origin, combine(plans[4 * n]))])
    rotation = [combine(plans[4 * n + 1 + k]) for k in range(3)]  # its columns
    axes = [[f"r{j}_2_{i}" for i in range(3)] for j in range(n)]
    linear = [[], [], []]
    for j in range(n):
        a, o = axes[j], [f"o{j}_{i}" for i in range(3)]
        lever = assign([f"l{j}_{i}" for i in range(3)], [f"{t} - {p}" for t, p in zip(tcp, o)])
        for i, (p, q, r, s) in enumerate([(1, 2, 2, 1), (2, 0, 0, 2), (0, 1, 1, 0)]):
            linear[i].append(f"{a[p]} * {lever[q]} - {a[r]} * {lever[s]}")
    flat = [*tcp, *(rotation[k][i] for i in range(3) for k in range(3))]
    flat += [entry for row in linear for entry in row] + [a[i] for i in range(3) for a in axes]
    lines.append(f"    return [{', '.join(flat)}]")
    return "\n".join(lines) + "\n"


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
