"""Joint targets at the controller rate from one policy step's JointCommand.

JP holds q_d and differentiates it (dq_d is the first-order difference of consecutive controller
ticks, so a jump shows up as one large dq_d tick); JV integrates q_d from dq_d at every tick; JT passes
a feed-forward torque. Shared by every backend: the training simulation, the twin and hardware.
"""

from __future__ import annotations

import numpy as np

from pipeline.control.action_spaces import JointCommand


class JointTargets:
    def __init__(self, n_worlds: int, n_joints: int = 7):
        self.q_d = np.zeros((n_worlds, n_joints))
        self._ramps: dict[tuple[int, float], np.ndarray] = {}  # (1, n_ticks, 1): dt, 2 dt, ..., n_ticks dt

    def _ramp(self, n_ticks: int, dt: float) -> np.ndarray:
        """The times of a step's ticks, computed once per (n_ticks, dt) (a single world's step counts them)."""
        ramp = self._ramps.get((n_ticks, dt))
        if ramp is None:
            ramp = self._ramps[n_ticks, dt] = dt * np.arange(1, n_ticks + 1)[None, :, None]
            ramp.flags.writeable = False
        return ramp

    def reset(self, q: np.ndarray, mask: np.ndarray) -> None:
        self.q_d[mask] = q[mask]

    def ticks(self, command: JointCommand, n_ticks: int, dt: float):
        """Returns q_d, dq_d, tau_ff, each (N, n_ticks, 7), and advances the integrator state."""
        n, dof = self.q_d.shape
        zeros = np.zeros((n, n_ticks, dof))
        if command.mode == "position":
            q_d = command.value[:, None, :].repeat(n_ticks, axis=1)
            dq_d = zeros.copy()
            dq_d[:, 0] = (command.value - self.q_d) / dt
            tau_ff = zeros
        elif command.mode == "velocity":
            dq_d = command.value[:, None, :].repeat(n_ticks, axis=1)
            q_d = self.q_d[:, None, :] + self._ramp(n_ticks, dt) * command.value[:, None, :]
            tau_ff = zeros
        elif command.mode == "torque":
            q_d = self.q_d[:, None, :].repeat(n_ticks, axis=1)
            dq_d = zeros
            tau_ff = command.value[:, None, :].repeat(n_ticks, axis=1)
        else:
            raise ValueError(f"unknown command mode {command.mode!r}; valid: position, velocity, torque")
        self.q_d = q_d[:, -1].copy()
        return q_d, dq_d, tau_ff
