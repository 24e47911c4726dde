"""Safety layer on joint position targets: libfranka's low-pass filter and rate limiter, batched.

Every array is shaped (N, 7): N worlds, joints 1..7. The "real" robot (twin) applies this layer to the
control targets of every action space but joint torque (DESIGN.md §4); with ``enabled=False`` the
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
    """Joint position rate limiter with libfranka's ``limitRate`` semantics, over a batch.

    Per joint and step (dt): commanded velocity (q_d - q)/dt, commanded jerk from it; jerk clipped to
    +-dddq_max and integrated to an acceleration; that acceleration clipped to safe bounds that depend
    on the velocity (they brake in time for the velocity limit, which is never clipped directly);
    integrated to velocity and position. State: last output position, velocity, acceleration (finite
    differences of the outputs, so the state is exactly what a constraint check measures).

    Change from libfranka (only the safe acceleration bound): libfranka uses the linear bound
    a <= min(dddq/ddq * (dq_max - dq), ddq_max). That bound is conservative (it reserves about twice the
    braking distance a jerk-limited stop needs), so it alters signals that are within all limits as
    they approach dq_max; it keeps the velocity below dq_max only while dt * dddq / ddq <= 1 (0.5 for
    Franka at 1 kHz), and past that the velocity overshoots and the next clip breaks the acceleration
    limit too; and fed a state it could not have produced, it can sit more than dddq*dt below the last
    acceleration, so that clipping to it outputs a jerk above the limit. Here the bound is the exact
    discrete one: the largest a (capped at ddq_max) from which braking at full jerk, a, a - J dt,
    a - 2 J dt, ... down to 0, keeps the velocity within dq_max (mirrored below).
    With it, from any state the limiter produced (reset has zero velocity and acceleration), (i) the
    previous acceleration minus J dt is always admissible, so clipping to the bound never exceeds the
    jerk limit, and velocity and acceleration stay within theirs, for any dt and limits; (ii) a signal
    that respects all three limits and that can still brake in time (any signal that stays within the
    limits for good) never meets a clip and passes unchanged. "Within limits" is up to floating-point
    roundoff of the finite differences (a few ulp of q / dt^k).

    Caution (libfranka's behaviour, kept): the commanded velocity (q_d - q)/dt does not anticipate the
    stop at q_d, so a held target the limits cannot reach in one step (even 0.3 mrad through the 5 Hz
    filter) starts an oscillation about it that grows to ~0.15 rad at near dq_max.
    """

    def __init__(self, dt: float, margin: float = 1.0, dq_max=None, ddq_max=None, dddq_max=None):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("dt must be positive and finite")
        if not (0.0 < margin <= 1.0):
            raise ValueError("margin must lie in (0, 1]")
        self.dt = float(dt)
        self.margin = float(margin)
        limits = [JOINT.dq_max if dq_max is None else dq_max,
                  JOINT.ddq_max if ddq_max is None else ddq_max,
                  JOINT.dddq_max if dddq_max is None else dddq_max]
        self.dq_max, self.ddq_max, self.dddq_max = (self.margin * np.asarray(l, dtype=np.float64) for l in limits)
        for l in (self.dq_max, self.ddq_max, self.dddq_max):
            if not (np.all(np.isfinite(l)) and np.all(l > 0)):
                raise ValueError("limits must be positive and finite")
        self._jerk_step = self.dddq_max * self.dt  # largest acceleration change per step
        self.q: np.ndarray | None = None
        self.dq: np.ndarray | None = None
        self.ddq: np.ndarray | None = None

    def reset(self, q, mask=None) -> None:
        """Set the position to ``q`` at rest; with ``mask`` (N,) only in the worlds where it is True."""
        q = np.array(q, dtype=np.float64)
        _check_finite(q, "rate-limiter reset position")
        if mask is None or self.q is None:
            if mask is not None:
                raise ValueError("a masked reset needs a state: reset all worlds first")
            self.q, self.dq, self.ddq = q, np.zeros_like(q), np.zeros_like(q)
        else:
            m = _row_mask(mask, self.q.shape[0])
            self.q = np.where(m, q, self.q)
            self.dq = np.where(m, 0.0, self.dq)
            self.ddq = np.where(m, 0.0, self.ddq)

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

    def __call__(self, q_desired) -> tuple[np.ndarray, np.ndarray]:
        if self.q is None:
            raise RuntimeError("reset the rate limiter before the first call")
        q_desired = np.asarray(q_desired, dtype=np.float64)
        _check_finite(q_desired, "commanded position")
        dt = self.dt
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

    Disabled, the target comes back unchanged with its finite-difference velocity.
    """

    def __init__(self, cutoff_hz: float = 5.0, dt: float = 1e-3, margin: float = 1.0, enabled: bool = True):
        self.enabled = bool(enabled)
        self.dt = float(dt)
        self.filter = LowPassFilter(cutoff_hz, dt)
        self.limiter = JointRateLimiter(dt, margin=margin)
        self._q_last: np.ndarray | None = None

    def reset(self, q, mask=None) -> None:
        """Start at rest at ``q``; with ``mask`` (N,) only in the worlds where it is True."""
        # Reset both stages even when disabled, so enabling later starts from a consistent state.
        self.filter.reset(q, mask)
        self.limiter.reset(q, mask)
        if mask is None:
            self._q_last = np.array(q, dtype=np.float64)
        else:
            self._q_last = np.where(_row_mask(mask, self._q_last.shape[0]), q, self._q_last)

    def __call__(self, q_target) -> tuple[np.ndarray, np.ndarray]:
        if self._q_last is None:
            raise RuntimeError("reset the safety layer before the first call")
        q_target = np.asarray(q_target, dtype=np.float64)
        if not self.enabled:
            _check_finite(q_target, "commanded position")
            dq = (q_target - self._q_last) / self.dt
            self._q_last = q_target.copy()
            return q_target.copy(), dq
        q_safe, dq_safe = self.limiter(self.filter(q_target))
        self._q_last = q_safe.copy()
        return q_safe, dq_safe
