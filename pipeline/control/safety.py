"""Safety layer on joint position targets: libfranka's low-pass filter and a rate limiter to Franka's limits, batched.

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
    """Joint position rate limiter to libfranka's velocity, acceleration and jerk limits, over a batch.

    Two modes share the velocity-level limiting and differ in the velocity they command:

    ``mode="libfranka"`` (libfranka's ``limitRate``): commanded velocity (q_d - q)/dt.
    ``mode="tracking"`` (default): commanded velocity v_cmd = u + f(e), u the target's feedforward velocity and
    f an approach law in the error e (both below): it brakes in time for a held target.

    Velocity-level limiting (both modes), per joint and step (dt): commanded jerk from v_cmd; jerk clipped to
    +-dddq_max and integrated to an acceleration; that acceleration clipped to safe bounds that depend on the
    velocity (they brake in time for the velocity limit, which is never clipped directly); integrated to
    velocity and position. State: last output position, velocity, acceleration (finite differences of the
    outputs, so the state is exactly what a constraint check measures).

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
    jerk limit, and velocity and acceleration stay within theirs, for any dt and limits and whatever
    velocity is commanded (so in both modes); (ii) a signal that respects all three limits and that can
    still brake in time (any signal that stays within the limits for good) never meets a clip and passes
    unchanged. "Within limits" is up to floating-point roundoff of the finite differences (a few ulp of
    q / dt^k).

    Caution (``mode="libfranka"``, libfranka's behaviour): the commanded velocity (q_d - q)/dt does not
    anticipate the stop at q_d, so a held target the limits cannot reach in one step (even 0.3 mrad through
    the 5 Hz filter) starts an oscillation about it that grows to ~0.15 rad at near dq_max. Kept for
    comparison; do not use it in the twin.

    Tracking mode, per joint (A = ddq_max, J = dddq_max, V = dq_max, after the margin):

    Feedforward. The target's finite-difference velocity dq_ref = (q_ref_k - q_ref_{k-1})/dt, limited to what
    a within-limits signal can have: u_k = sign(dq_ref) min(|dq_ref|, max(sign(dq_ref) u_{k-1}, 0) + A dt, V),
    i.e. |u| never exceeds |dq_ref| or V and grows by at most A dt per step (from 0 after a sign change);
    both caps carry a 1e-9 relative slack, so that a signal riding the limits is not clipped by roundoff.
    A signal within the limits has u = dq_ref exactly. A jumping target does not (after the 5 Hz filter a
    0.5 rad jump has dq_ref = 15 rad/s), and fed forward unlimited it makes the output chase the target's
    velocity instead of its position: with 60 Hz random targets the saturated acceleration integrates the
    sign of dq_ref, a random walk, and the output drifts ~0.5 rad outside the range of the targets.

    Error and command. e = q_ref_k - q_{k-1} - u dt, what is left after the feedforward step (computed as
    (q_ref_{k-1} - q_{k-1}) + (dq_ref - u) dt, exactly 0 while the output tracks), and v_cmd = u + f(e).
    While the limiter is inactive this step lands on q_ref_k (e = 0, u = dq_ref), so a signal the
    velocity-level limiting leaves alone passes unchanged and the error stays zero. (With f(e) = e/dt this
    is libfranka's (q_d - q)/dt for any u: libfranka's rule is the deadbeat end of the family.)

    Approach law (ArduPilot's "sqrt controller"): with a_b = approach * A,
        f(e) = sign(e) k_p |e|                                 for |e| <= e_1 = a_b / k_p^2,
        f(e) = sign(e) sqrt(2 a_b |e| - (a_b / k_p)^2)         beyond;
    continuous with its slope at e_1 (value a_b/k_p, slope k_p), concave, below sqrt(2 a_b |e|) (the
    velocity from which braking at a_b stops in |e|). Why the default does not oscillate (held target,
    e > 0, de/dt = -v):
    1. On the curve (exact, continuous time). Following v = f(e) takes acceleration -f f' (-k_p^2 e >= -a_b
       in the linear zone, -a_b beyond) and jerk f (f f')' (k_p^3 e <= k_p a_b in the linear zone, 0 beyond):
       within A and J for a_b < A and k_p a_b < J. e falls monotonically to 0 (exponentially at rate k_p over
       the last e_1) and never changes sign. In discrete time, with the limiter inactive,
       e_{n+1} = (1 - k_p dt) e_n: monotone for k_p dt <= 1.
    2. Onto the curve (a lag argument). The velocity step below (jerk-limited, deadbeat in velocity) meets
       the curve accelerating at up to +A and has to swing to -a_b, which takes tau = (A + a_b) / J;
       meanwhile the velocity runs above the curve. Beyond e_1 the reserve A - a_b absorbs that: the curve
       asks for a_b, the limiter can brake at A. In the linear zone the loop is de/dt = -k_p e through a lag
       of at most tau, and a first-order loop with a delay tau is non-oscillatory iff k_p tau <= 1/e_Euler
       = 0.37.
    Defaults: approach = 0.5 (half the deceleration in reserve) and k_p = min(0.3 / tau, 1 / dt)
    = min(0.3 J / (A + a_b), 1/dt). For Franka (J / A = 500/s on every joint, for any margin): tau = 3 ms,
    k_p = 100/s, e_1 = A / 2e4 (0.4-1 mrad), f(e_1) = A / 200. Checked numerically (held steps 1e-8 to 3 rad,
    dt 0.5-2 ms, raw and through the filter): the lag bound is conservative, overshoot first appears between
    k_p tau = 0.5 and 0.75; and the reserve is needed: with a_b = 0.9 A a filtered step overshoots by
    ~14 mrad for every k_p tried. The tests check what follows over all step sizes, dt and margins.
    Held step from rest: through the 5 Hz filter it lands without overshoot (to roundoff); unfiltered it can
    overshoot by up to J dt^3 (at most 1e-5 rad at 1 kHz): a limiter that passes within-limits signals
    unchanged has to follow the first step of a jump s <= J dt^3 exactly (it is also the first step of a
    within-limits motion that starts at full jerk), and then sits on the target with velocity s/dt, which
    it cannot stop at once. Either way the error changes sign at most once.
    Settling: accelerate at A, cruise at V, brake at a_b, so a held step of s takes at most about
    s/V + (V/2)(1/A + 1/a_b), plus the linear tail ln(e_1/tol)/k_p: 0.68 s to 1e-6 rad for 0.5 rad at 1 kHz
    (joint 2, the slowest), raw or through the filter.
    After any history a held target is passed at most by what braking at the limits takes beyond it, then
    approached monotonically; and 60 Hz jumping targets keep the output within their range (tests).
    """

    MODES = ("tracking", "libfranka")

    def __init__(self, dt: float, margin: float = 1.0, dq_max=None, ddq_max=None, dddq_max=None,
                 mode: str = "tracking", k_p=None, approach: float = 0.5):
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
        limits = [JOINT.dq_max if dq_max is None else dq_max,
                  JOINT.ddq_max if ddq_max is None else ddq_max,
                  JOINT.dddq_max if dddq_max is None else dddq_max]
        self.dq_max, self.ddq_max, self.dddq_max = (self.margin * np.asarray(l, dtype=np.float64) for l in limits)
        for l in (self.dq_max, self.ddq_max, self.dddq_max):
            if not (np.all(np.isfinite(l)) and np.all(l > 0)):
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

    def __init__(self, cutoff_hz: float = 5.0, dt: float = 1e-3, margin: float = 1.0, enabled: bool = True,
                 mode: str = "tracking", low_pass: bool = True, rate_limit: bool = True):
        self.enabled = bool(enabled)
        self.low_pass, self.rate_limit = bool(low_pass), bool(rate_limit)
        self.dt = float(dt)
        self.filter = LowPassFilter(cutoff_hz, dt)
        self.limiter = JointRateLimiter(dt, margin=margin, mode=mode)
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
        filtered = self.filter(q_target) if self.low_pass else q_target
        if self.rate_limit:
            q_safe, dq_safe = self.limiter(filtered)
        else:
            _check_finite(filtered, "commanded position")
            q_safe, dq_safe = np.array(filtered, dtype=np.float64), (filtered - self._q_last) / self.dt
        self._q_last = q_safe.copy()
        return q_safe, dq_safe
