"""One world's per-step work on Python floats, where numpy's cost per call (about 1 us, whatever the
size) would dominate: the single Gymnasium env (pipeline/gym) steps one world at a time.

Each function here computes exactly what its batched counterpart computes for N = 1, with the same
operations in the same order (IEEE arithmetic is the same in Python and numpy), so the results are
bit-identical; tests/unit/test_single_world.py holds each equal to its counterpart.
"""
from __future__ import annotations

import numpy as np

from pipeline import metrics
from pipeline.robot.limits import CONSTRAINTS, JOINT


class ConstraintFlags:
    """metrics.constraint_violations for one world: same arguments, flags and history."""

    def __init__(self, limits=JOINT):
        self.limits = limits
        self.q_min, self.q_max = np.asarray(limits.q_min, float).tolist(), np.asarray(limits.q_max, float).tolist()
        self.dq_max, self.ddq_max = np.asarray(limits.dq_max, float).tolist(), np.asarray(limits.ddq_max, float).tolist()
        self.dddq_max, self.dtau_max = np.asarray(limits.dddq_max, float).tolist(), np.asarray(limits.dtau_max, float).tolist()
        self.tau_bound = (np.asarray(limits.tau_max) * metrics.TORQUE_LIMIT_FRACTION).tolist()
        self.n_joints = len(self.q_min)
        if set(CONSTRAINTS) != {"joint_position", "joint_velocity", "joint_acceleration", "joint_jerk", "torque", "torque_rate"}:
            raise RuntimeError(f"limits.CONSTRAINTS {CONSTRAINTS} changed: update ConstraintFlags with metrics")

    def __call__(self, q, dq, tau, dt, history=None, fresh=None):
        if np.shape(q)[0] != 1 or np.asarray(q).dtype != np.float64:
            return metrics.constraint_violations(q, dq, tau, dt, limits=self.limits, history=history, fresh=fresh)
        dt = float(dt)
        qs, dqs, taus = q[0].tolist(), dq[0].tolist(), tau[0].tolist()  # T ticks of 7 joints each
        j = self.n_joints
        t = len(qs)
        if history is None:
            dq_ext, tau_ext, ticks = [[0.0] * j, [0.0] * j], [[0.0] * j], 0
        else:
            dq_ext, tau_ext, ticks = history["dq"][0].tolist(), history["tau"][0].tolist(), int(history["ticks"][0])
        if fresh is not None and fresh[0]:
            ticks = 0
        dq_ext += dqs
        tau_ext += taus
        # As in metrics: "not within" so that NaN counts as a violation; tick k has k + ticks real
        # predecessors (a first difference needs one, a second two). Plain loops: a violation-free step
        # (the common case) reads every value once.
        position = velocity = torque = acceleration = jerk = rate = False
        for row in qs:
            for v, lo, hi in zip(row, self.q_min, self.q_max):
                if not (lo <= v <= hi):
                    position = True
        for row in dqs:
            for v, bound in zip(row, self.dq_max):
                if not (abs(v) <= bound):
                    velocity = True
        for row in taus:
            for v, bound in zip(row, self.tau_bound):
                if not (abs(v) < bound):
                    torque = True
        dt2 = dt * dt
        for k in range(len(qs)):
            if k + ticks < 1:
                continue
            for now, last, amax in zip(dq_ext[k + 2], dq_ext[k + 1], self.ddq_max):
                if not (abs((now - last) / dt) <= amax):
                    acceleration = True
            for now, last, rmax in zip(tau_ext[k + 1], tau_ext[k], self.dtau_max):
                if not (abs((now - last) / dt) <= rmax):
                    rate = True
            if k + ticks >= 2:
                for now, last, before, jmax in zip(dq_ext[k + 2], dq_ext[k + 1], dq_ext[k], self.dddq_max):
                    if not (abs(((now - last) - (last - before)) / dt2) <= jmax):
                        jerk = True
        values = {"joint_position": position, "joint_velocity": velocity, "joint_acceleration": acceleration,
                  "joint_jerk": jerk, "torque": torque, "torque_rate": rate}
        flags = {name: np.array([values[name]]) for name in CONSTRAINTS}
        new_history = {"dq": np.array([dq_ext[-2:]]), "tau": np.array([tau_ext[-1:]]), "ticks": np.array([min(ticks + t, 2)], dtype=np.int64)}
        return flags, new_history
