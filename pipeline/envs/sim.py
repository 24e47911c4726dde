"""The training simulation: N MuJoCo worlds stepped together by `mujoco.rollout`.

The joint impedance controller runs as MuJoCo actuators (see control/jic.py), so a whole policy step
(all controller ticks of all worlds) is one multi-threaded rollout call. Per-world models let push
randomise each box's friction and mass.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from pipeline.control.action_spaces import JointCommand
from pipeline.control.jic import JointImpedance
from pipeline.control.targets import JointTargets
from pipeline.robot.limits import N_JOINTS

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS  # [time, qpos, qvel]


@dataclass
class Ticks:
    """The measured trajectory at the controller rate during one policy step, (N, T, 7) each."""

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray  # applied joint torque, gravity compensation included, after saturation
    q_d: np.ndarray  # the joint position target the controller tracked
    dt: float


class SimBackend:
    """Physics + joint impedance controller for N worlds, advanced one policy step at a time."""

    def __init__(self, model: mujoco.MjModel, n_worlds: int, impedance: JointImpedance, ticks_per_step: int,
                 n_threads: int = 2, max_joint_speed: float = 20.0, per_world_models: bool = False):
        self.n_worlds, self.ticks_per_step, self.dt = n_worlds, ticks_per_step, model.opt.timestep
        self.impedance = impedance
        impedance.configure_actuators(model)
        self.model = model
        self.per_world_models = per_world_models
        self.models = [copy.deepcopy(model) for _ in range(n_worlds)] if per_world_models else [model] * n_worlds
        self.nq, self.nv = model.nq, model.nv
        self.max_joint_speed = max_joint_speed
        self._datas = [mujoco.MjData(model) for _ in range(max(1, n_threads))]
        self._pool = rollout.Rollout(nthread=n_threads if n_threads > 1 else 0)
        self.state = np.zeros((n_worlds, mujoco.mj_stateSize(model, _STATE)))
        self.targets = JointTargets(n_worlds)
        self._outputs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.applied_tau = np.zeros((n_worlds, N_JOINTS))
        self.controller_tau = np.zeros((n_worlds, N_JOINTS))

    # State views -------------------------------------------------------------------------------
    @property
    def qpos(self) -> np.ndarray:
        return self.state[:, 1 : 1 + self.nq]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, 1 + self.nq : 1 + self.nq + self.nv]

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities as the controller and the policy see them."""
        return self.qpos[:, :N_JOINTS].copy(), self.qvel[:, :N_JOINTS].copy()

    def reset(self, mask: np.ndarray, qpos: np.ndarray) -> None:
        """Place the masked worlds at qpos (rows for the masked worlds only), at rest."""
        self.state[mask] = 0.0
        self.state[mask, 1 : 1 + self.nq] = qpos
        self.applied_tau[mask] = 0.0
        self.controller_tau[mask] = 0.0
        self.targets.reset(self.qpos[:, :N_JOINTS], mask)

    def step(self, command: JointCommand, n_ticks: int | None = None) -> tuple[Ticks, np.ndarray]:
        """Run one policy step of n_ticks controller ticks (default: ticks_per_step); returns the tick
        trajectory and a mask of worlds that went unstable."""
        n_ticks = n_ticks or self.ticks_per_step
        if n_ticks not in self._outputs:
            self._outputs[n_ticks] = (np.zeros((self.n_worlds, n_ticks, self.state.shape[1])),
                                      np.zeros((self.n_worlds, n_ticks, self.model.nsensordata)))
        states, sensors = self._outputs[n_ticks]
        q_d, dq_d, tau_ff = self.targets.ticks(command, n_ticks, self.dt)
        control = np.ascontiguousarray(self.impedance.actuator_ctrl(q_d, dq_d, tau_ff))
        self._pool.rollout(self.models, self._datas, self.state, control, state=states, sensordata=sensors,
                           nstep=n_ticks, skip_checks=True)
        q = states[:, :, 1 : 1 + N_JOINTS]
        dq = states[:, :, 1 + self.nq : 1 + self.nq + N_JOINTS]
        tau = sensors[:, :, :N_JOINTS]
        unstable = ~np.all(np.isfinite(states[:, -1]), axis=1) | np.any(np.abs(dq[:, -1]) > self.max_joint_speed, axis=1)
        self.state[:] = states[:, -1]
        self.applied_tau = tau[:, -1].copy()
        self.controller_tau = sensors[:, -1, N_JOINTS : 2 * N_JOINTS].copy()
        return Ticks(q.copy(), dq.copy(), tau.copy(), q_d, self.dt), unstable

    def state_dict(self) -> dict:
        state = {"state": self.state.copy(), "q_d": self.targets.q_d.copy(), "applied_tau": self.applied_tau.copy(),
                 "controller_tau": self.controller_tau.copy()}
        if self.per_world_models:  # the randomised box parameters are part of the worlds' state
            state["body_mass"] = np.array([m.body_mass.copy() for m in self.models])
            state["body_inertia"] = np.array([m.body_inertia.copy() for m in self.models])
            state["geom_friction"] = np.array([m.geom_friction.copy() for m in self.models])
        return state

    def load_state_dict(self, state: dict) -> None:
        self.state[:] = state["state"]
        self.targets.q_d[:] = state["q_d"]
        self.applied_tau[:], self.controller_tau[:] = state["applied_tau"], state["controller_tau"]
        if "body_mass" in state:
            for i, model in enumerate(self.models):
                model.body_mass[:], model.body_inertia[:], model.geom_friction[:] = (
                    state["body_mass"][i], state["body_inertia"][i], state["geom_friction"][i])

    def close(self) -> None:
        self._pool.close()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (N, 3) and orientation quaternion (N, 4) of the pushed object."""
        return self.qpos[:, N_JOINTS : N_JOINTS + 3].copy(), self.qpos[:, N_JOINTS + 3 : N_JOINTS + 7].copy()
