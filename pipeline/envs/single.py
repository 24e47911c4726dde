"""One world's per-step work on Python floats, where numpy's cost per call (about 1 us, whatever the
size) would dominate: the single Gymnasium env (pipeline/gym) steps one world at a time.

Each function here computes exactly what its batched counterpart computes for N = 1, with the same
operations in the same order (IEEE arithmetic is the same in Python and numpy), so the results are
bit-identical; tests/unit/test_single_world.py holds each equal to its counterpart.
"""

from __future__ import annotations

from itertools import repeat
from operator import le, lt, sub, truediv

import numpy as np

from pipeline import metrics
from pipeline.robot.limits import CONSTRAINTS, JOINT

# A flag as the batched function gives it for one world, (1,) bool; one read-only array per value, shared
# by every step (building six a step costs more than the checks).
_FLAGS = (np.array([False]), np.array([True]))
for _flag in _FLAGS:
    _flag.flags.writeable = False


class ConstraintFlags:
    """metrics.constraint_violations for one world: same arguments, flags and history."""

    def __init__(self, limits=JOINT):
        self.limits = limits
        self.q_min, self.q_max = np.asarray(limits.q_min, float).tolist(), np.asarray(limits.q_max, float).tolist()
        self.dq_max, self.ddq_max = (
            np.asarray(limits.dq_max, float).tolist(),
            np.asarray(limits.ddq_max, float).tolist(),
        )
        self.dddq_max, self.dtau_max = (
            np.asarray(limits.dddq_max, float).tolist(),
            np.asarray(limits.dtau_max, float).tolist(),
        )
        self.tau_bound = (np.asarray(limits.tau_max) * metrics.TORQUE_LIMIT_FRACTION).tolist()
        self.n_joints = len(self.q_min)
        self._bounds: dict[int, dict] = {}
        if CONSTRAINTS != (
            "joint_position",
            "joint_velocity",
            "joint_acceleration",
            "joint_jerk",
            "torque",
            "torque_rate",
        ):
            raise RuntimeError(f"limits.CONSTRAINTS {CONSTRAINTS} changed: update ConstraintFlags with metrics")

    def __call__(self, q, dq, tau, dt, history=None, fresh=None):
        if type(q) is not np.ndarray or q.shape[0] != 1 or q.dtype != np.float64:
            return metrics.constraint_violations(q, dq, tau, dt, limits=self.limits, history=history, fresh=fresh)
        dt = float(dt)
        j, t = self.n_joints, q.shape[1]
        bound = self._bounds.get(t) or self._repeat_bounds(t)
        qs, dqs, taus = q.ravel().tolist(), dq.ravel().tolist(), tau.ravel().tolist()  # tick-major, 7 joints a tick
        if history is None:
            dq_ext, tau_ext, ticks = [0.0] * (2 * j) + dqs, [0.0] * j + taus, 0
        else:
            dq_ext, tau_ext = history["dq"].ravel().tolist() + dqs, history["tau"].ravel().tolist() + taus
            ticks = int(history["ticks"][0])
        if fresh is not None and fresh[0]:
            ticks = 0
        # As in metrics: "not within" so that NaN counts as a violation (a comparison with NaN is False);
        # tick k has k + ticks real predecessors, a first difference needs one, a second two. The rows of
        # dq_ext are ticks -2, -1, 0, ..., t-1 of this step; map() over flat lists keeps the loops in C.
        flags = [
            not (all(map(le, bound["q_min"], qs)) and all(map(le, qs, bound["q_max"]))),
            not all(map(le, map(abs, dqs), bound["dq_max"])),
        ]
        first = max(0, 1 - ticks)  # the first tick with a real predecessor
        now, last = dq_ext[j * (first + 2) :], dq_ext[j * (first + 1) : j * (t + 1)]
        d1 = list(map(sub, now, last))
        flags.append(not all(map(le, map(abs, map(truediv, d1, repeat(dt))), bound["ddq_max"])))
        second = max(0, 2 - ticks) - first  # rows of d1 without a second real predecessor
        before = dq_ext[j * (first + second) : j * t]
        d2 = map(sub, d1[j * second :], map(sub, last[j * second :], before))
        flags.append(not all(map(le, map(abs, map(truediv, d2, repeat(dt * dt))), bound["dddq_max"])))
        flags.append(not all(map(lt, map(abs, taus), bound["tau"])))
        dtau = map(sub, tau_ext[j * (first + 1) :], tau_ext[j * first : j * t])
        flags.append(not all(map(le, map(abs, map(truediv, dtau, repeat(dt))), bound["dtau_max"])))
        new_history = {
            "dq": np.array(dq_ext[-2 * j :]).reshape(1, 2, j),
            "tau": np.array(tau_ext[-j:]).reshape(1, 1, j),
            "ticks": np.array([min(ticks + t, 2)], dtype=np.int64),
        }
        return {name: _FLAGS[flag] for name, flag in zip(CONSTRAINTS, flags)}, new_history  # CONSTRAINTS' order

    def _repeat_bounds(self, t: int) -> dict:
        """Each bound repeated for t ticks (flat lists as the ticks' values are)."""
        self._bounds[t] = {
            "q_min": self.q_min * t,
            "q_max": self.q_max * t,
            "dq_max": self.dq_max * t,
            "ddq_max": self.ddq_max * t,
            "dddq_max": self.dddq_max * t,
            "tau": self.tau_bound * t,
            "dtau_max": self.dtau_max * t,
        }
        return self._bounds[t]
