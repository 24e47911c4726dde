"""Safety layer on joint position targets: libfranka's low-pass filter and a rate limiter to Franka's limits, batched.

Every array is shaped (N, 7): N worlds, joints 1..7. The "real" robot (twin) applies this layer to the
control targets of every action space but joint torque; with ``enabled=False`` the
layer is a passthrough so that torque control shares the code path.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.robot.limits import JOINT

__all__ = ["LowPassFilter", "JointRateLimiter", "SafetyLayer"]


def _check_finite(x: np.ndarray, what: str) -> None:
    # libfranka throws on NaN/inf instead of letting it reach the motors; so do we.
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what} is infinite or NaN.")


def _row_mask(mask, n: int) -> np.ndarray:
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (n,):
        raise ValueError(f"mask must have shape ({n},), got {mask.shape}")
    return mask[:, None]


class LowPassFilter:
    """First-order low-pass filter, libfranka's ``lowpassFilter`` over a batch.

    y_k = g x_k + (1 - g) y_{k-1},  g = 2 pi fc dt / (2 pi fc dt + 1)
    (the backward-Euler discretisation of tau dy/dt = x - y, tau = 1 / (2 pi fc)).
    The state is the last output; before the first ``reset`` the first sample passes through.
    """

    def __init__(self, cutoff_hz: float, dt: float):
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError("cutoff_hz must be positive and finite")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("dt must be positive and finite")
        self.cutoff_hz = float(cutoff_hz)
        self.dt = float(dt)
        h = 2.0 * math.pi * self.cutoff_hz * self.dt
        self.gain = h / (h + 1.0)
        self.state: np.ndarray | None = None

    def reset(self, x, mask=None) -> None:
        """Set the state to ``x``; with ``mask`` (N,) only in the worlds where it is True."""
        x = np.array(x, dtype=np.float64)
        _check_finite(x, "lowpass-filter reset value")
        if mask is None or self.state is None:
            if mask is not None:
                raise ValueError("a masked reset needs a state: reset all worlds first")
            self.state = x
        else:
            self.state = np.where(_row_mask(mask, self.state.shape[0]), x, self.state)

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        _check_finite(x, "lowpass-filter input")
        if self.state is None:
            self.state = x.copy()
        else:
            self.state = self.gain * x + (1.0 - self.gain) * self.state
        return self.state.copy()


class JointRateLimiter:
    """Joint position rate limiter to libfranka's velocity, acceleration and jerk limits, over a batch.

    ``mode="tracking"`` (default) commands v = u + f(e): the target's feedforward velocity u, limited to
    what a within-limits signal can have, plus a square-root approach law f in the remaining error, with
    the exact discrete braking bound on the acceleration. It never exceeds the three limits, passes a
    within-limits signal unchanged and cannot oscillate about a held target. ``mode="libfranka"`` is
    libfranka's ``limitRate`` ((q_d - q)/dt and its linear bound), kept for comparison: it oscillates
    about a held target. The derivation and its numerical checks: docs/safety_layer.md.
    """

    MODES = ("tracking", "libfranka")

    def __init__(
        self,
        dt: float,
        margin: float = 1.0,
        dq_max=None,
        ddq_max=None,
        dddq_max=None,
        mode: str = "tracking",
        k_p=None,
        approach: float = 0.5,
    ):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("dt must be positive and finite")
        if not (0.0 < margin <= 1.0):
            raise ValueError("margin must lie in (0, 1]")
        if mode not in self.MODES:
            raise ValueError(f"mode must be one of {self.MODES}, got {mode!r}")
        if not (0.0 < approach < 1.0):
            raise ValueError("approach (the approach deceleration as a fraction of ddq_max) must lie in (0, 1)")
        self.dt = float(dt)
        self.margin = float(margin)
        self.mode = mode
        limits = [
            JOINT.dq_max if dq_max is None else dq_max,
            JOINT.ddq_max if ddq_max is None else ddq_max,
            JOINT.dddq_max if dddq_max is None else dddq_max,
        ]
        self.dq_max, self.ddq_max, self.dddq_max = (
            self.margin * np.asarray(limit, dtype=np.float64) for limit in limits
        )
        for limit in (self.dq_max, self.ddq_max, self.dddq_max):
            if not (np.all(np.isfinite(limit)) and np.all(limit > 0)):
                raise ValueError("limits must be positive and finite")
        self._jerk_step = self.dddq_max * self.dt  # largest acceleration change per step
        self.approach = float(approach)
        self.a_approach = self.approach * self.ddq_max
        if k_p is None:
            k_p = np.minimum(0.3 * self.dddq_max / (self.ddq_max + self.a_approach), 1.0 / self.dt)
        self.k_p = np.broadcast_to(np.asarray(k_p, dtype=np.float64), self.ddq_max.shape).copy()
        if not (np.all(np.isfinite(self.k_p)) and np.all(self.k_p > 0) and np.all(self.k_p * self.dt <= 1.0 + 1e-12)):
            raise ValueError("k_p must be positive with k_p * dt <= 1")
        self._e_linear = self.a_approach / self.k_p**2  # end of the linear zone of the approach law
        self.q: np.ndarray | None = None
        self.dq: np.ndarray | None = None
        self.ddq: np.ndarray | None = None
        self.q_ref: np.ndarray | None = None  # last target (tracking mode)
        self.dq_ff: np.ndarray | None = None  # last feedforward velocity u (tracking mode)
        self.error: np.ndarray | None = None  # last tracking error e, after the feedforward step (tracking mode)

    def reset(self, q, mask=None) -> None:
        """Set the position to ``q`` at rest; with ``mask`` (N,) only in the worlds where it is True."""
        q = np.array(q, dtype=np.float64)
        _check_finite(q, "rate-limiter reset position")
        if mask is None or self.q is None:
            if mask is not None:
                raise ValueError("a masked reset needs a state: reset all worlds first")
            self.q, self.dq, self.ddq = q, np.zeros_like(q), np.zeros_like(q)
            self.q_ref, self.dq_ff = q.copy(), np.zeros_like(q)
        else:
            m = _row_mask(mask, self.q.shape[0])
            self.q = np.where(m, q, self.q)
            self.dq = np.where(m, 0.0, self.dq)
            self.ddq = np.where(m, 0.0, self.ddq)
            self.q_ref = np.where(m, q, self.q_ref)
            self.dq_ff = np.where(m, 0.0, self.dq_ff)

    def _max_braking_acceleration(self, headroom: np.ndarray) -> np.ndarray:
        """Largest a >= 0 with dt * sum_{i>=0} max(a - i J dt, 0) <= headroom (a velocity), capped at ddq_max.

        The sum is piecewise linear in a: on [m d, (m+1) d] (d = J dt) it is (m+1) a - d m (m+1) / 2,
        so invert it on the segment that holds R = headroom / dt.
        """
        d = self._jerk_step
        r = np.maximum(headroom, 0.0) / self.dt  # roundoff can put |v| a hair above the limit
        m = np.floor((np.sqrt(1.0 + 8.0 * r / d) - 1.0) / 2.0)
        a = (r + d * m * (m + 1.0) / 2.0) / (m + 1.0)
        return np.minimum(a, self.ddq_max)

    def approach_velocity(self, error) -> np.ndarray:
        """The approach law f(e): k_p e near the target, sqrt(2 a_b |e| - (a_b / k_p)^2) beyond (class docstring)."""
        error = np.asarray(error, dtype=np.float64)
        size = np.abs(error)
        braking = np.sqrt(np.maximum(2.0 * self.a_approach * size - (self.a_approach / self.k_p) ** 2, 0.0))
        return np.sign(error) * np.where(size <= self._e_linear, self.k_p * size, braking)

    def _tracking_velocity(self, q_desired: np.ndarray) -> np.ndarray:
        dt = self.dt
        dq_ref = (q_desired - self.q_ref) / dt
        direction = np.sign(dq_ref)
        # The 1 + 1e-9 lets a signal that rides the limits through unclipped despite roundoff (which a clip here
        # would turn into an error that the limits, being ridden, leave no room to correct).
        grown = (np.maximum(direction * self.dq_ff, 0.0) + self.ddq_max * dt) * (1.0 + 1e-9)
        self.dq_ff = direction * np.minimum(np.minimum(np.abs(dq_ref), grown), self.dq_max * (1.0 + 1e-9))
        # q_desired - q - u dt, written so that it is exactly 0 while the output tracks (q == q_ref, u == dq_ref)
        self.error = (self.q_ref - self.q) + (dq_ref - self.dq_ff) * dt
        self.q_ref = q_desired.copy()
        return self.dq_ff + self.approach_velocity(self.error)

    def __call__(self, q_desired) -> tuple[np.ndarray, np.ndarray]:
        if self.q is None:
            raise RuntimeError("reset the rate limiter before the first call")
        q_desired = np.asarray(q_desired, dtype=np.float64)
        _check_finite(q_desired, "commanded position")
        dt = self.dt
        if self.mode == "tracking":
            dq_cmd = self._tracking_velocity(q_desired)
        else:
            dq_cmd = (q_desired - self.q) / dt
        jerk_cmd = ((dq_cmd - self.dq) / dt - self.ddq) / dt
        ddq_cmd = self.ddq + np.clip(jerk_cmd, -self.dddq_max, self.dddq_max) * dt
        ddq_hi = self._max_braking_acceleration(self.dq_max - self.dq)
        ddq_lo = -self._max_braking_acceleration(self.dq_max + self.dq)
        ddq = np.clip(ddq_cmd, ddq_lo, ddq_hi)
        q_new = self.q + (self.dq + ddq * dt) * dt
        dq_new = (q_new - self.q) / dt
        self.ddq = (dq_new - self.dq) / dt
        self.q, self.dq = q_new, dq_new
        return q_new.copy(), dq_new.copy()


class SafetyLayer:
    """Low-pass filter, then rate limiter, on joint position targets; a passthrough when disabled.

    ``mode`` is the rate limiter's: "tracking" (default, brakes in time for held targets) or "libfranka"
    (libfranka's literal rule, which oscillates about held targets; see JointRateLimiter).
    Disabled, the target comes back unchanged with its finite-difference velocity. ``low_pass`` and
    ``rate_limit`` switch one stage off alone (the twin's gap budget); a skipped limiter leaves the
    finite-difference velocity of what the filter gave.
    """

    def __init__(
        self,
        cutoff_hz: float = 5.0,
        dt: float = 1e-3,
        margin: float = 1.0,
        enabled: bool = True,
        mode: str = "tracking",
        low_pass: bool = True,
        rate_limit: bool = True,
    ):
        self.enabled = bool(enabled)
        self.low_pass, self.rate_limit = bool(low_pass), bool(rate_limit)
        self.dt = float(dt)
        self.filter = LowPassFilter(cutoff_hz, dt)
        self.limiter = JointRateLimiter(dt, margin=margin, mode=mode)
        self._q_last: np.ndarray | None = None

    @classmethod
    def from_keys(cls, keys: dict, dt: float, torque_mode: bool = False) -> SafetyLayer:
        """The layer of a robot's safety keys (real.twin.safety's: enabled, low_pass, rate_limit,
        cutoff_hz, margin) at dt; disabled where no stage is on, and always for torque control."""
        low_pass, rate_limit = bool(keys["low_pass"]), bool(keys["rate_limit"])
        return cls(
            float(keys["cutoff_hz"]),
            dt,
            float(keys["margin"]),
            enabled=bool(keys["enabled"]) and (low_pass or rate_limit) and not torque_mode,
            low_pass=low_pass,
            rate_limit=rate_limit,
        )

    def reset(self, q, mask=None) -> None:
        """Start at rest at ``q``; with ``mask`` (N,) only in the worlds where it is True."""
        # Reset both stages even when disabled, so enabling later starts from a consistent state.
        self.filter.reset(q, mask)
        self.limiter.reset(q, mask)
        if mask is None:
            self._q_last = np.array(q, dtype=np.float64)
        else:
            self._q_last = np.where(_row_mask(mask, self._q_last.shape[0]), q, self._q_last)

    def state_dict(self) -> dict:
        """The arrays the next call depends on (a training checkpoint's); the layer must have been reset."""
        if self._q_last is None:
            raise RuntimeError("reset the safety layer before saving its state")
        f, r = self.filter, self.limiter
        arrays = {"filter": f.state, "q": r.q, "dq": r.dq, "ddq": r.ddq, "q_ref": r.q_ref, "dq_ff": r.dq_ff}
        return {name: value.copy() for name, value in arrays.items()} | {"q_last": self._q_last.copy()}

    def load_state_dict(self, state: dict) -> None:
        f, r = self.filter, self.limiter
        f.state, self._q_last = np.array(state["filter"], dtype=np.float64), np.array(state["q_last"], dtype=np.float64)
        r.q, r.dq, r.ddq = (np.array(state[k], dtype=np.float64) for k in ("q", "dq", "ddq"))
        r.q_ref, r.dq_ff = (np.array(state[k], dtype=np.float64) for k in ("q_ref", "dq_ff"))

    def __call__(self, q_target) -> tuple[np.ndarray, np.ndarray]:
        if self._q_last is None:
            raise RuntimeError("reset the safety layer before the first call")
        q_target = np.asarray(q_target, dtype=np.float64)
        if not self.enabled:
            _check_finite(q_target, "commanded position")
            dq = (q_target - self._q_last) / self.dt
            self._q_last = q_target.copy()
            return q_target.copy(), dq
        filtered = self.filter(q_target) if self.low_pass else q_target
        if self.rate_limit:
            q_safe, dq_safe = self.limiter(filtered)
        else:
            _check_finite(filtered, "commanded position")
            q_safe, dq_safe = np.array(filtered, dtype=np.float64), (filtered - self._q_last) / self.dt
        self._q_last = q_safe.copy()
        return q_safe, dq_safe
