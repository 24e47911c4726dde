"""Batched forward kinematics and end-effector Jacobian of the Panda, in numpy.

The chain (fixed body transforms, joint axes) is read from the MuJoCo model compiled from
`assets/panda.xml`, so it cannot drift from the simulated robot; tests check it against MuJoCo and
Pinocchio. One call costs the same for 1 or 256 worlds (a few dozen vectorised operations), which is
what makes Cartesian action spaces as cheap as joint ones in the batched environment.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.control.rotations import cross
from pipeline.robot.limits import N_JOINTS


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


def _homogeneous(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, position
    return transform


@dataclass(frozen=True)
class EndEffectorState:
    position: np.ndarray  # (N, 3) world frame
    rotation: np.ndarray  # (N, 3, 3) world frame
    jacobian: np.ndarray  # (N, 6, 7): rows 0..2 linear, 3..5 angular velocity, world frame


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
        self._fixed = np.array([_homogeneous(r, p) for r, p in zip(self._rotations, self._offsets)])
        self._tool = _homogeneous(rotation, position)

    def __call__(self, q: np.ndarray) -> EndEffectorState:
        q = np.atleast_2d(q)
        n = q.shape[0]
        # Homogeneous transforms: few, large numpy calls keep the cost flat in N.
        turns = np.zeros((n, N_JOINTS, 4, 4))
        cos, sin = np.cos(q), np.sin(q)
        turns[:, :, 0, 0], turns[:, :, 0, 1], turns[:, :, 1, 0], turns[:, :, 1, 1] = cos, -sin, sin, cos
        turns[:, :, 2, 2] = turns[:, :, 3, 3] = 1.0
        frames = np.empty((n, N_JOINTS, 4, 4))  # joint frames before their rotation
        transform = np.broadcast_to(self._fixed[0], (n, 4, 4))
        for j in range(N_JOINTS):
            if j:
                transform = transform @ self._fixed[j]
            frames[:, j] = transform
            transform = transform @ turns[:, j]
        tool = transform @ self._tool
        tcp = tool[:, :3, 3]
        axes, origins = frames[:, :, :3, 2], frames[:, :, :3, 3]
        jacobian = np.empty((n, 6, N_JOINTS))
        jacobian[:, :3] = np.swapaxes(cross(axes, tcp[:, None, :] - origins), 1, 2)
        jacobian[:, 3:] = np.swapaxes(axes, 1, 2)
        return EndEffectorState(tcp.copy(), tool[:, :3, :3].copy(), jacobian)
