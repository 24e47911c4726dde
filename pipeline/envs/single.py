"""One world's per-step work on Python floats, where numpy's cost per call (about 1 us, whatever the
size) would dominate: the single Gymnasium env (pipeline/gym) steps one world at a time.

Each function here computes exactly what its batched counterpart computes for N = 1, with the same
operations in the same order (IEEE arithmetic is the same in Python and numpy), so the results are
bit-identical; tests/unit/test_single_world.py holds each equal to its counterpart.
"""

from __future__ import annotations

import math
from itertools import repeat
from operator import le, lt, sub, truediv

import numpy as np

from pipeline import metrics
from pipeline.envs import rewards
from pipeline.robot.limits import CONSTRAINTS, JOINT, Q_DEFAULT

# A flag as the batched function gives it for one world, (1,) bool; one read-only array per value, shared
# by every step (building six a step costs more than the checks).
_FLAGS = (np.array([False]), np.array([True]))
# The same for the history's tick count (0, 1 or 2: metrics counts up to the two a second difference needs).
_TICKS = tuple(np.array([ticks], dtype=np.int64) for ticks in range(3))
for _flag in _FLAGS + _TICKS:
    _flag.flags.writeable = False


def out_of_bounds(obs: np.ndarray, reward: np.ndarray, bound: float) -> np.ndarray:
    """PandaVecEnv._out_of_bounds for one world: an observation beyond bound or a reward not finite
    (NaN fails both), as one of the shared (1,) flags."""
    within = all(map(lt, map(abs, obs[0].tolist()), repeat(bound)))
    return _FLAGS[not (within and math.isfinite(reward[0]))]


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
        self._returned: dict | None = None  # the history the last call returned (see _history)
        self._flags_returned: dict | None = None  # the flags the last call returned, and as bools (as_bools)
        self._bools: list[bool] = []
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
        elif history is self._returned:  # the last call's (read-only) history: its values are at hand as lists
            dq_ext, tau_ext, ticks = self._dq_tail + dqs, self._tau_tail + taus, self._ticks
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
        self._bools = flags
        self._flags_returned = {name: _FLAGS[flag] for name, flag in zip(CONSTRAINTS, flags)}  # CONSTRAINTS' order
        return self._flags_returned, self._history(dq_ext, tau_ext, ticks + t)

    def as_bools(self, flags: dict) -> list[bool]:
        """The flags as Python bools in CONSTRAINTS' order; those of the last call without converting them back."""
        if flags is self._flags_returned:
            return self._bools
        return [bool(flags[name][0]) for name in CONSTRAINTS]

    def _history(self, dq_ext: list, tau_ext: list, ticks: int) -> dict:
        """metrics' history of this step (the last two ticks of dq, the last of tau, the ticks seen up to 2),
        its arrays views of one read-only array; its values are kept as lists for the next call."""
        j = self.n_joints
        self._dq_tail, self._tau_tail, self._ticks = dq_ext[-2 * j :], tau_ext[-j:], min(ticks, 2)
        values = np.array(self._dq_tail + self._tau_tail)
        values.flags.writeable = False
        self._returned = {
            "dq": values[: 2 * j].reshape(1, 2, j),
            "tau": values[2 * j :].reshape(1, 1, j),
            "ticks": _TICKS[self._ticks],
        }
        return self._returned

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


class RewardTerms:
    """Task.reward_terms of reach and push for one world: the arithmetic on Python floats, the reductions
    by the batched path's own numpy calls (rewards._squared_norm's einsum, np.exp), whose order of
    summation depends on numpy's SIMD build; push's approach distance by the batched functions
    themselves. Any other task, or more than one world, is the task's own."""

    def __init__(self, task):
        self.task = task
        self._terms = {"reach": self._reach, "push": self._push}.get(task.name)
        self.q_default = Q_DEFAULT[None]
        self.q_min, self.q_max = np.asarray(JOINT.q_min, float).tolist(), np.asarray(JOINT.q_max, float).tolist()

    def __call__(self, s, a, a_previous) -> dict[str, np.ndarray]:
        return self.reward_terms_and_sum(s, a, a_previous)[0]

    def reward_terms_and_sum(self, s, a, a_previous) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Task.reward_terms_and_sum: the terms and the reward, their sum, added as sum() adds the arrays
        (0 + the first, then each next one in order)."""
        if self._terms is None or type(s.q) is not np.ndarray or s.q.shape != (1, 7) or a.shape[0] != 1:
            return self.task.reward_terms_and_sum(s, a, a_previous)
        terms = self._terms(s, a, a_previous)
        floats = list(terms.values())
        total = 0.0
        for value in floats:
            total += value
        floats.append(total)
        values = np.array(floats)[:, None]  # one array, a (1,) view of it per term and for the sum
        return dict(zip(terms, values)), values[-1]

    def _reach(self, s, a, a_previous) -> dict[str, float]:
        k, d = self.task.scales, self.task.task_distance(s).item()
        dq2 = _squared_norm(s.dq)
        return {
            "distance": _distance_reward(d, k.distance, k.length_scale),
            "exact": _exact_reward(d, dq2, k.exact_epsilon, k.exact, k.exact_stillness),
        } | self._penalties(s, a, a_previous, dq2)

    def _push(self, s, a, a_previous) -> dict[str, float]:
        k = self.task.scales
        reach = rewards.distance(s.ee, rewards.approach_point(s.obj, s.goal, k.push_approach_offset)).item()
        dq2 = _squared_norm(s.dq)
        return (
            {
                "distance": _distance_reward(reach, k.distance, k.length_scale),
                "exact": _exact_reward(reach, dq2, k.exact_epsilon, k.exact, k.exact_stillness),
                "push": _distance_reward(self.task.task_distance(s).item(), k.push, k.push_length_scale),
            }
            | self._penalties(s, a, a_previous, dq2)
            | {"collision": -(k.collision * (s.ee[0, 2].item() < k.collision_height))}
        )

    def _penalties(self, s, a, a_previous, dq2: float) -> dict[str, float]:
        """Task._penalties: velocity, smoothness, neutral and limit (rewards.py's formulas)."""
        k = self.task.scales
        # limit_penalty: exp(-30 (q - q_lim)^2) for both limits in one np.exp call, summed over the joints
        # in numpy's order for 7 values (the first, then each next one).
        q = s.q[0].tolist()
        arguments = [-30.0 * ((x - low) * (x - low)) for x, low in zip(q, self.q_min)]
        arguments += [-30.0 * ((x - high) * (x - high)) for x, high in zip(q, self.q_max)]
        exps = np.exp(arguments).tolist()
        n = len(q)
        limit = exps[0] + exps[n]
        for low, high in zip(exps[1:n], exps[n + 1 :]):
            limit += low + high
        return {
            "velocity": -(k.velocity * dq2),
            "smoothness": -(k.smoothness * math.sqrt(_squared_norm(a - a_previous))),
            "neutral": -(k.neutral * math.sqrt(_squared_norm(self.q_default - s.q))),
            "limit": -(k.limit * limit),
        }


def _squared_norm(x: np.ndarray) -> float:
    return rewards._squared_norm(x).item()


def _distance_reward(d: float, scale: float, length_scale: float) -> float:
    """rewards.distance_reward on a float (numpy's x ** 2 is x * x)."""
    x = d / length_scale
    return scale / (1.0 + x * x)


def _exact_reward(d: float, dq2: float, epsilon: float, scale: float, stillness: float) -> float:
    """rewards.exact_reward on floats, |dq|^2 given."""
    return (d < epsilon) * (scale + stillness / (1.0 + 100.0 * dq2))
