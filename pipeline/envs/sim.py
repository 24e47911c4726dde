"""The training simulation: N MuJoCo worlds stepped together by one `mujoco.batch.Batch`.

The joint impedance controller runs as MuJoCo actuators (see control/jic.py), so a whole policy step
(all controller ticks of all worlds) is one multi-threaded call. Per-world values of model fields let
push randomise each box's friction and mass without a model per world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import repeat
from operator import le

import mujoco
import numpy as np
from mujoco.batch import Batch

from pipeline.control.action_spaces import JointCommand
from pipeline.control.jic import JointImpedance
from pipeline.control.safety import SafetyLayer
from pipeline.control.targets import JointTargets
from pipeline.robot.limits import N_JOINTS

# The model fields a backend lets the environment set per world (see ObjectRandomization).
PER_WORLD_FIELDS = ("body_mass", "body_inertia", "geom_friction")
# What a checkpoint's world states are; training's resume fingerprint includes it, so a run folder
# written by another layout (the earlier mujoco.rollout backend's FULLPHYSICS rows) is not resumed.
STATE_LAYOUT = "mujoco.batch mjSTATE_INTEGRATION"
RECORDED = ("qpos", "qvel", "sensordata")  # what a policy step records at every substep
CTRL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL.value)


@dataclass
class Ticks:
    """The measured trajectory at the controller rate during one policy step, (N, T, 7) each."""

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray  # applied joint torque, gravity compensation included, after saturation
    q_d: np.ndarray  # the joint position target the controller tracked
    dt: float
    # The same step on the clock constraints are judged on, where it differs from the controller's (the
    # 1 kHz twin's, judged at the training simulation's 120 Hz: pipeline/real/twin.py); None: these ticks.
    judged: Ticks | None = None

    @property
    def for_constraints(self) -> Ticks:
        return self if self.judged is None else self.judged


class SimBackend:
    """Physics + joint impedance controller for N worlds, advanced one policy step at a time.

    The worlds step in one `mujoco.batch.Batch`, which gives model fields per-world values (push's box
    friction and mass) at no cost; why not `mujoco.rollout`, with the measurements: docs/physics.md.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        n_worlds: int,
        impedance: JointImpedance,
        ticks_per_step: int,
        n_threads: int = 2,
        max_joint_speed: float = 20.0,
        safety: SafetyLayer | None = None,
    ):
        self.n_worlds, self.ticks_per_step, self.dt = n_worlds, ticks_per_step, model.opt.timestep
        self.impedance = impedance
        impedance.configure_actuators(model)
        self.model = model
        self.max_joint_speed = max_joint_speed
        self.batch = Batch(model, n_worlds, nthread=max(1, n_threads))  # threads including the caller's
        self.state = self.batch.state  # (N, nstate) rows of mjSTATE_INTEGRATION, the worlds' whole state
        self.qpos, self.qvel = self.batch.bind("qpos"), self.batch.bind("qvel")  # live views of the rows
        # A fresh batch's rows hold MuJoCo's reset state (qpos0, at rest, no warm start, zero controls);
        # writing that row is Batch.reset without its per-world cost (2 us a world).
        self._reset_row = self.state[0].copy()
        self.targets = JointTargets(n_worlds)
        # sim.safety: the robot's filter and rate limiter between the targets and the controller (None: off)
        self.safety = safety
        if safety is not None:
            safety.reset(np.zeros((n_worlds, N_JOINTS)))  # every world gets a state; episodes reset theirs
        self._records: dict[int, dict] = {}
        self._record_lists: dict[int, list] = {}  # the same arrays as Batch's C call takes them
        self.applied_tau = np.zeros((n_worlds, N_JOINTS))
        self.controller_tau = np.zeros((n_worlds, N_JOINTS))

    def per_world(self, field: str) -> np.ndarray:
        """The live (N, ...) per-world values of a model field, one of PER_WORLD_FIELDS."""
        if field not in PER_WORLD_FIELDS:
            raise ValueError(f"unknown per-world field {field!r}; valid: {', '.join(PER_WORLD_FIELDS)}")
        return self.batch.expand(field)

    def refresh_constants(self, worlds: np.ndarray | None = None) -> None:
        """Recompute the constants MuJoCo derives from the model (mj_setConst) in the given worlds (all
        by default), after their per-world mass or inertia changed: the mass matrix of a simple body such
        as the box comes from them (dof_M0), the gravity and contact forces from body_mass itself."""
        self.batch.set_const(None if worlds is None else np.asarray(worlds))

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities as the controller and the policy see them."""
        return self.qpos[:, :N_JOINTS].copy(), self.qvel[:, :N_JOINTS].copy()

    def reset(self, mask: np.ndarray, qpos: np.ndarray) -> None:
        """Place the masked worlds at qpos (rows for the masked worlds only), at rest."""
        self.state[mask] = self._reset_row
        self.qpos[mask] = qpos
        self.applied_tau[mask] = 0.0
        self.controller_tau[mask] = 0.0
        self.targets.reset(self.qpos[:, :N_JOINTS], mask)
        if self.safety is not None:
            self.safety.reset(self.qpos[:, :N_JOINTS], mask)

    def step(self, command: JointCommand, n_ticks: int | None = None) -> tuple[Ticks, np.ndarray]:
        """Run one policy step of n_ticks controller ticks (default: ticks_per_step); returns the tick
        trajectory and a mask of worlds that went unstable."""
        n_ticks = n_ticks or self.ticks_per_step
        q_d, dq_d, tau_ff = self.targets.ticks(command, n_ticks, self.dt)
        if self.safety is not None:  # the targets alone feed the layer: it runs ahead of the rollout
            for k in range(n_ticks):
                q_d[:, k], dq_d[:, k] = self.safety(q_d[:, k])
        control = np.ascontiguousarray(self.impedance.actuator_ctrl(q_d, dq_d, tau_ff))
        records = self._rollout(n_ticks, control)
        q, dq = records["qpos"][:, :, :N_JOINTS], records["qvel"][:, :, :N_JOINTS]
        sensors = records["sensordata"]
        unstable = self._unstable()
        self.applied_tau = sensors[:, -1, :N_JOINTS].copy()
        self.controller_tau = sensors[:, -1, N_JOINTS : 2 * N_JOINTS].copy()
        return Ticks(q.copy(), dq.copy(), sensors[:, :, :N_JOINTS].copy(), q_d, self.dt), unstable

    def _unstable(self) -> np.ndarray:
        """The worlds whose state is not finite, or with a joint faster than max_joint_speed (NaN fails
        "<=" as it fails isfinite), (N,) bool. One world's on Python floats: numpy's cost per call is
        most of the test's time there (tests/unit/test_single_world.py holds both equal)."""
        if self.n_worlds == 1:
            qvel = self.qvel[0].tolist()
            stable = all(map(math.isfinite, self.qpos[0].tolist())) and all(map(math.isfinite, qvel))
            return np.array([not (stable and all(map(le, map(abs, qvel[:N_JOINTS]), repeat(self.max_joint_speed))))])
        # Array methods, not np.all: their Python layer costs more than the test itself at small N.
        stable = np.isfinite(self.qpos).all(axis=1) & np.isfinite(self.qvel).all(axis=1)
        stable &= (np.abs(self.qvel[:, :N_JOINTS]) <= self.max_joint_speed).all(axis=1)
        return ~stable

    def _rollout(self, n_ticks: int, control: np.ndarray) -> dict:
        """Batch.rollout of n_ticks substeps, recorded into the arrays of the first call of that length.
        From the second call on, Batch's C call itself: Batch.rollout's argument checks and conversions
        cost 12 us of Python a call, a tenth of a single world's step; the arrays and control are the ones
        they checked (mujoco is pinned; tests/unit/test_single_world.py holds both paths equal)."""
        records = self._records.get(n_ticks)
        if (
            records is None
            or control.shape != (self.n_worlds, n_ticks, self.model.nu)
            or control.dtype != np.float64
            or not hasattr(self.batch, "_b")
        ):  # another mujoco than the pinned one: the public call only
            records = self.batch.rollout(n_ticks, control, record=RECORDED, out=records)
            self._records[n_ticks] = records
            self._record_lists[n_ticks] = [(item, 0, records[item]) for item in RECORDED]
        else:
            self.batch._check(
                None, self.batch._b.rollout(None, n_ticks, control, CTRL_SPEC, self._record_lists[n_ticks])
            )
        return records

    def state_dict(self) -> dict:
        state = {
            "state": self.state.copy(),
            "q_d": self.targets.q_d.copy(),
            "applied_tau": self.applied_tau.copy(),
            "controller_tau": self.controller_tau.copy(),
        }
        if self.safety is not None:
            state["safety"] = self.safety.state_dict()
        for field in PER_WORLD_FIELDS:  # randomised box parameters are part of the worlds' state
            values = self.batch.expanded(field)
            if values is not None:
                state[field] = values.copy()
        return state

    def load_state_dict(self, state: dict) -> None:
        if state["state"].shape != self.state.shape:  # another scene, N, or a checkpoint of the rollout backend
            raise ValueError(
                f"checkpoint holds world states of shape {state['state'].shape}; this backend's are "
                f"{self.state.shape} (N worlds x mjSTATE_INTEGRATION of its scene)"
            )
        self.state[:] = state["state"]
        self.targets.q_d[:] = state["q_d"]
        self.applied_tau[:], self.controller_tau[:] = state["applied_tau"], state["controller_tau"]
        if self.safety is not None:
            self.safety.load_state_dict(state["safety"])
        restored = [field for field in PER_WORLD_FIELDS if field in state]
        for field in restored:
            self.per_world(field)[:] = state[field]
        if restored:
            self.refresh_constants()

    def close(self) -> None:
        # The views of the state rows keep the batch (and its threads) alive: drop them all.
        self.batch = self.state = self.qpos = self.qvel = None
        self._records.clear()
        self._record_lists.clear()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (N, 3) and orientation quaternion (N, 4) of the pushed object."""
        return self.qpos[:, N_JOINTS : N_JOINTS + 3].copy(), self.qpos[:, N_JOINTS + 3 : N_JOINTS + 7].copy()
