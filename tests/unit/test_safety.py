"""Safety layer: libfranka's low-pass filter and (tightened, tracking) joint rate limiter, batched."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.control.safety import JointRateLimiter, LowPassFilter, SafetyLayer
from pipeline.robot.limits import JOINT, Q_DEFAULT

MODES = JointRateLimiter.MODES

EPS = np.finfo(np.float64).eps
PROPERTY = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SMALL = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _derivatives(q0: np.ndarray, outputs: np.ndarray, dt: float):
    """Velocity, acceleration, jerk of (T, N, 7) outputs by finite differences, starting at rest at q0."""
    traj = np.concatenate([np.repeat(q0[None], 3, axis=0), outputs], axis=0)  # q_{-2} = q_{-1} = q_0: at rest
    dq = np.diff(traj, axis=0) / dt
    ddq = np.diff(dq, axis=0) / dt
    dddq = np.diff(ddq, axis=0) / dt
    return dq[2:], ddq[1:], dddq


def _roundoff(outputs: np.ndarray, dt: float, order: int) -> float:
    # Each stored position carries a rounding error of at most a few ulp (~eps * |q|), and a k-th finite
    # difference adds 2^k such errors and divides by dt^k; 64 covers 2^3 times the handful of roundings
    # inside one limiter step. For jerk at |q| ~ 20 rad and dt = 1 ms this is ~3e-4 rad/s^3, about 1e-7
    # of the smallest jerk limit: far below any violation a wrong algorithm makes.
    return 64.0 * EPS * (1.0 + float(np.max(np.abs(outputs)))) / dt**order


def _assert_within_limits(q0, outputs, dt, limiter: JointRateLimiter):
    dq, ddq, dddq = _derivatives(q0, outputs, dt)
    for name, x, limit, order in (
        ("velocity", dq, limiter.dq_max, 1),
        ("acceleration", ddq, limiter.ddq_max, 2),
        ("jerk", dddq, limiter.dddq_max, 3),
    ):
        excess = np.max(np.abs(x) - limit)
        assert excess <= _roundoff(outputs, dt, order), f"{name} limit exceeded by {excess:g}"


def _run(limiter: JointRateLimiter, targets: np.ndarray):
    qs, dqs = zip(*(limiter(t) for t in targets))
    return np.array(qs), np.array(dqs)


class _LinearBound(JointRateLimiter):
    """libfranka's own safe acceleration bound, min(J/A * headroom, A), everything else unchanged.

    Built with ``mode="libfranka"`` it is libfranka's ``limitRate`` as published.
    """

    def _max_braking_acceleration(self, headroom):
        return np.minimum(self.dddq_max / self.ddq_max * headroom, self.ddq_max)


# ----------------------------------------------------------------------------------------------------
# Low-pass filter


@pytest.mark.parametrize("fc,dt", [(5.0, 1e-3), (1.0, 1e-3), (20.0, 1e-3), (5.0, 4e-3)])
def test_filter_gain_is_libfrankas(fc, dt):
    h = 2 * math.pi * fc * dt
    assert LowPassFilter(fc, dt).gain == pytest.approx(h / (h + 1), rel=1e-15)
    assert LowPassFilter(fc, dt).gain == pytest.approx(dt / (dt + 1 / (2 * math.pi * fc)), rel=1e-14)


@pytest.mark.parametrize("fc,dt", [(5.0, 1e-3), (1.0, 1e-3), (20.0, 1e-3), (5.0, 4e-3)])
def test_filter_step_response(fc, dt):
    n_steps = int(5.0 / (fc * dt))  # five time-constants' worth and more: the response has settled
    lpf = LowPassFilter(fc, dt)
    lpf.reset(np.zeros((2, 7)))
    y = np.array([lpf(np.ones((2, 7)))[:, 3] for _ in range(n_steps)])  # (n_steps, 2)
    k = np.arange(1, n_steps + 1)
    h = 2 * math.pi * fc * dt

    discrete = 1.0 - (1.0 / (1.0 + h)) ** k
    np.testing.assert_allclose(y, np.repeat(discrete[:, None], 2, axis=1), rtol=0, atol=1e-12)

    # The filter is the backward-Euler discretisation of tau y' = x - y, so after k steps it decays as
    # (1 + h)^-k = exp(-k ln(1 + h)) instead of exp(-k h), h = 2 pi fc dt. With ln(1+h) >= h - h^2/2 and
    # the mean-value theorem, 0 <= y_cont - y_disc = exp(-k ln(1+h)) - exp(-k h) <= k (h^2/2) (1+h)^-k,
    # whose maximum over k is h^2 / (2 e ln(1+h)) ~ h / (2e) (5.8e-3 at 5 Hz, 1 kHz). The sign matters:
    # a forward-Euler gain (g = h) would overshoot the continuous response and fail the lower bound.
    continuous = 1.0 - np.exp(-h * k)
    err = continuous - y[:, 0]
    bound = k * h**2 / 2 * (1.0 + h) ** (-k.astype(float))
    assert np.all(err >= -1e-12)
    assert np.all(err <= bound + 1e-12)
    worst = h**2 / (2 * math.e * math.log1p(h))
    assert err.max() <= worst
    assert err.max() >= 0.5 * worst  # the tolerance is tight, not vacuous


def test_filter_masked_reset():
    lpf = LowPassFilter(5.0, 1e-3)
    lpf.reset(np.zeros((4, 7)))
    for _ in range(10):
        lpf(np.ones((4, 7)))
    before = lpf.state.copy()
    mask = np.array([True, False, True, False])
    lpf.reset(np.full((4, 7), -2.0), mask=mask)
    np.testing.assert_array_equal(lpf.state[mask], -2.0)
    np.testing.assert_array_equal(lpf.state[~mask], before[~mask])
    out = lpf(np.ones((4, 7)))
    g = lpf.gain
    np.testing.assert_allclose(out[mask], g * 1.0 + (1 - g) * -2.0, atol=1e-15)
    np.testing.assert_allclose(out[~mask], g * 1.0 + (1 - g) * before[~mask], atol=1e-15)
    with pytest.raises(ValueError):
        lpf.reset(np.zeros((4, 7)), mask=np.array([True, False]))


def test_filter_rejects_nonfinite_and_bad_parameters():
    lpf = LowPassFilter(5.0, 1e-3)
    lpf.reset(np.zeros((1, 7)))
    with pytest.raises(ValueError):
        lpf(np.full((1, 7), np.nan))
    for fc, dt in ((0.0, 1e-3), (-1.0, 1e-3), (5.0, 0.0), (math.inf, 1e-3)):
        with pytest.raises(ValueError):
            LowPassFilter(fc, dt)


# ----------------------------------------------------------------------------------------------------
# Rate limiter

_q0 = st.lists(st.floats(-0.9, 0.9), min_size=7, max_size=7).map(
    lambda u: (JOINT.q_min + JOINT.q_max) / 2 + np.array(u) * (JOINT.q_max - JOINT.q_min) / 2
)


@st.composite
def wild_targets(draw):
    """Piecewise-constant targets with jumps from 1e-4 rad to 20 rad, plus per-step jitter (T, N, 7)."""
    n_worlds = draw(st.integers(1, 3))
    n_segments = draw(st.integers(1, 8))
    lengths = draw(st.lists(st.integers(1, 50), min_size=n_segments, max_size=n_segments))
    offsets = draw(arrays(np.float64, (n_segments, n_worlds, 7), elements=st.floats(-1.0, 1.0)))
    scales = draw(
        st.lists(st.sampled_from([1e-4, 1e-3, 1e-2, 0.1, 1.0, 20.0]), min_size=n_segments, max_size=n_segments)
    )
    jitter = draw(st.sampled_from([0.0, 1e-3, 0.1, 1.0]))
    seed = draw(st.integers(0, 2**31 - 1))
    q0 = np.repeat(draw(_q0)[None], n_worlds, axis=0)
    targets = np.concatenate([np.repeat((q0 + s * o)[None], n, axis=0) for n, s, o in zip(lengths, scales, offsets)])
    targets = targets + jitter * np.random.default_rng(seed).uniform(-1, 1, targets.shape)
    return q0, targets


@PROPERTY
@given(
    data=wild_targets(),
    dt=st.sampled_from([1e-3, 4e-3]),
    margin=st.sampled_from([1.0, 0.5, 0.1]),
    mode=st.sampled_from(MODES),
)
def test_limiter_never_exceeds_limits(data, dt, margin, mode):
    # Whatever velocity a mode commands, the velocity-level limiting keeps every limit.
    q0, targets = data
    limiter = JointRateLimiter(dt, margin=margin, mode=mode)
    limiter.reset(q0)
    qs, dqs = _run(limiter, targets)
    _assert_within_limits(q0, qs, dt, limiter)
    dq, _, _ = _derivatives(q0, qs, dt)
    np.testing.assert_allclose(dqs, dq, rtol=0, atol=1e-12)  # returned velocity is the output's own


@SMALL
@given(
    data=wild_targets(),
    dt=st.sampled_from([1e-3, 4e-3]),
    modes=st.tuples(st.sampled_from(MODES), st.sampled_from(MODES)),
)
def test_limiter_output_passes_a_second_limiter_unchanged(data, dt, modes):
    # The output rides the limits (and their boundary) wherever the targets jump: a sharp passthrough check.
    q0, targets = data
    first, second = JointRateLimiter(dt, mode=modes[0]), JointRateLimiter(dt, mode=modes[1])
    first.reset(q0)
    second.reset(q0)
    qs, _ = _run(first, targets)
    again, _ = _run(second, qs)
    np.testing.assert_allclose(again, qs, rtol=0, atol=1e-9)


@st.composite
def smooth_signals(draw):
    """Sums of sin^3 (which start at rest), scaled per joint to a fraction <= 0.95 of the limits."""
    n_steps = draw(st.integers(50, 600))
    dt = draw(st.sampled_from([1e-3, 2e-3]))
    margin = draw(st.sampled_from([1.0, 0.5]))
    coeffs = draw(arrays(np.float64, (3, 7), elements=st.floats(-1.0, 1.0)))
    omegas = draw(arrays(np.float64, (3, 7), elements=st.floats(0.5, 40.0)))
    fraction = draw(st.floats(0.3, 0.95))
    t = np.arange(1, n_steps + 1)[:, None, None] * dt
    shape = np.sum(coeffs * np.sin(omegas * t) ** 3, axis=1)  # (T, 7)
    q0 = draw(_q0)
    dq, ddq, dddq = (x[:, 0] for x in _derivatives(np.zeros((1, 7)), shape[:, None], dt))
    with np.errstate(divide="ignore", over="ignore"):
        scale = (
            fraction
            * margin
            * np.min(
                [
                    JOINT.dq_max / np.abs(dq).max(0),
                    JOINT.ddq_max / np.abs(ddq).max(0),
                    JOINT.dddq_max / np.abs(dddq).max(0),
                ],
                axis=0,
            )
        )
    scale = np.where(np.isfinite(scale), scale, 0.0)
    return q0[None], (q0 + scale * shape)[:, None], dt, margin


@PROPERTY
@given(signal=smooth_signals(), mode=st.sampled_from(MODES))
def test_smooth_signal_within_limits_passes_unchanged(signal, mode):
    q0, q_ref, dt, margin = signal
    limiter = JointRateLimiter(dt, margin=margin, mode=mode)
    limiter.reset(q0)
    qs, dqs, errors, feedforward = [], [], [], []
    for target in q_ref:
        q, dq = limiter(target)
        qs.append(q)
        dqs.append(dq)
        if mode == "tracking":
            errors.append(limiter.error.copy())
            feedforward.append(limiter.dq_ff.copy())
    np.testing.assert_allclose(np.array(qs), q_ref, rtol=0, atol=1e-9)
    dq_ref = _derivatives(q0, q_ref, dt)[0]
    np.testing.assert_allclose(np.array(dqs), dq_ref, rtol=0, atol=1e-6)
    if mode == "tracking":  # the limiter never acts: the feedforward is the target's velocity, the error stays 0
        np.testing.assert_allclose(np.array(errors), 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(feedforward), dq_ref, rtol=0, atol=1e-9)


def _time_optimal_to_dq_max(dt: float) -> np.ndarray:
    """Accelerations (T, 7): jerk-limited ramp to +dq_max exactly, cruise, stop, same to -dq_max, stop."""
    columns = []
    for v, a, j in zip(JOINT.dq_max, JOINT.ddq_max, JOINT.dddq_max):
        ramp = np.minimum(np.arange(1, math.ceil(a / (j * dt)) + 1) * j * dt, a)
        n_hold = 0
        while True:
            up = np.concatenate([ramp, np.full(n_hold, a), ramp[::-1][1:]])
            if up.sum() * dt >= v:
                break
            n_hold += 1
        # Lands on dq_max (scaling down keeps every limit). The 1e-6 keeps the profile off the limits by
        # more than roundoff: exactly on them, its own finite-difference jerk at 0.5 ms is ~1e-9 (relative)
        # above the limit, the limiter rightly clips that, and catching up grows it to ~1e-8 rad.
        up = up * (v / (up.sum() * dt)) * (1 - 1e-6)
        columns.append(
            np.concatenate([up, np.zeros(20), -up[::-1], np.zeros(5), -up, np.zeros(20), up[::-1], np.zeros(10)])
        )
    n = max(map(len, columns))
    return np.stack([np.pad(c, (0, n - len(c))) for c in columns], axis=1)


@pytest.mark.parametrize("dt", [1e-3, 5e-4])  # at dt J / A = 1 (2 ms) libfranka's bound is exact for it
def test_time_optimal_signal_passes_unchanged_where_libfrankas_bound_clips_it(dt):
    q0 = Q_DEFAULT[None]
    ddq = _time_optimal_to_dq_max(dt)
    q_ref = (q0 + np.cumsum(np.cumsum(ddq, axis=0) * dt, axis=0) * dt)[:, None, :]
    _assert_within_limits(q0, q_ref, dt, JointRateLimiter(dt))
    assert np.all(np.abs(_derivatives(q0, q_ref, dt)[0]).max(axis=(0, 1)) >= JOINT.dq_max * (1 - 2e-6))

    for mode in MODES:
        limiter = JointRateLimiter(dt, mode=mode)
        limiter.reset(q0)
        np.testing.assert_allclose(_run(limiter, q_ref)[0], q_ref, rtol=0, atol=1e-9)

    libfranka = _LinearBound(dt, mode="libfranka")
    libfranka.reset(q0)
    assert np.abs(_run(libfranka, q_ref)[0] - q_ref).max() > 1e-5  # the change is needed for passthrough


def test_libfrankas_bound_overshoots_velocity_where_the_exact_bound_does_not():
    # dt * J / A = 2 > 1: libfranka's linear bound lets the velocity run past dq_max.
    dt = 4e-3
    q0 = Q_DEFAULT[None]
    targets = np.repeat(q0[None] + 50.0, 300, axis=0)
    libfranka = _LinearBound(dt, mode="libfranka")
    libfranka.reset(q0)
    dq, _, _ = _derivatives(q0, _run(libfranka, targets)[0], dt)
    assert np.any(np.abs(dq) > JOINT.dq_max * 1.01)
    for mode in MODES:
        limiter = JointRateLimiter(dt, mode=mode)
        limiter.reset(q0)
        qs, _ = _run(limiter, targets)
        _assert_within_limits(q0, qs, dt, limiter)


def test_limiter_reaches_a_held_target_when_the_approach_is_feasible():
    # A slow ramp to a held target: the limiter leaves it alone and ends exactly on it.
    dt = 1e-3
    q0 = Q_DEFAULT[None]
    s = np.linspace(0, 1, 2001)[:, None, None]
    targets = q0 + 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # quintic: zero velocity/acceleration at both ends
    targets = np.concatenate([targets, np.repeat(targets[-1:], 200, axis=0)])
    for mode in MODES:
        limiter = JointRateLimiter(dt, mode=mode)
        limiter.reset(q0)
        qs, dqs = _run(limiter, targets)
        np.testing.assert_allclose(qs, targets, rtol=0, atol=1e-9)
        np.testing.assert_allclose(dqs[-1], 0.0, atol=1e-6)


def test_limiter_masked_reset_and_batch_independence():
    dt = 1e-3
    rng = np.random.default_rng(0)
    q0 = np.repeat(Q_DEFAULT[None], 3, axis=0)
    targets = q0 + rng.uniform(-1, 1, (100, 3, 7))
    batch = JointRateLimiter(dt)
    batch.reset(q0)
    qs, _ = _run(batch, targets)
    for i in range(3):  # vectorised over worlds: each world as if alone
        single = JointRateLimiter(dt)
        single.reset(q0[i : i + 1])
        np.testing.assert_array_equal(_run(single, targets[:, i : i + 1])[0][:, 0], qs[:, i])

    names = ("q", "dq", "ddq", "q_ref", "dq_ff")
    before = {name: getattr(batch, name).copy() for name in names}
    mask = np.array([False, True, False])
    q_new = np.repeat((Q_DEFAULT + 0.1)[None], 3, axis=0)
    batch.reset(q_new, mask=mask)
    np.testing.assert_array_equal(batch.q[1], q_new[1])
    np.testing.assert_array_equal(batch.q_ref[1], q_new[1])
    for name in ("dq", "ddq", "dq_ff"):
        np.testing.assert_array_equal(getattr(batch, name)[1], 0.0)
    for name in names:
        np.testing.assert_array_equal(getattr(batch, name)[~mask], before[name][~mask])
    assert np.any(before["dq"][1] != 0.0) and np.any(before["dq_ff"][1] != 0.0)  # the reset did change something
    target = batch.q.copy()
    target[1] = q_new[1]
    q, dq = batch(target)  # at rest on its own target: world 1 does not move
    np.testing.assert_array_equal(q[1], q_new[1])
    np.testing.assert_array_equal(dq[1], 0.0)


def test_limiter_defaults_margin_and_validation():
    limiter = JointRateLimiter(1e-3, margin=0.5)
    np.testing.assert_array_equal(limiter.dq_max, 0.5 * JOINT.dq_max)
    np.testing.assert_array_equal(limiter.ddq_max, 0.5 * JOINT.ddq_max)
    np.testing.assert_array_equal(limiter.dddq_max, 0.5 * JOINT.dddq_max)
    for margin in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError):
            JointRateLimiter(1e-3, margin=margin)
    limiter.reset(Q_DEFAULT[None])
    with pytest.raises(ValueError):
        limiter(np.full((1, 7), np.inf))

    # Tracking is the default; k_p = 0.3 J / (A + a_b) = 0.3 J / (1.5 A) = 100/s for Franka's J / A = 500/s.
    assert limiter.mode == "tracking" and limiter.approach == 0.5
    np.testing.assert_allclose(limiter.k_p, 100.0, rtol=1e-12)
    np.testing.assert_allclose(JointRateLimiter(1e-3).k_p, 100.0, rtol=1e-12)  # J / A does not depend on the margin
    np.testing.assert_allclose(JointRateLimiter(0.02).k_p, 50.0, rtol=1e-12)  # capped at 1 / dt
    np.testing.assert_array_equal(JointRateLimiter(1e-3, k_p=40.0).k_p, 40.0)
    for kwargs in (
        {"mode": "ruckig"},
        {"k_p": 0.0},
        {"k_p": 2000.0},
        {"k_p": np.full(7, np.nan)},
        {"approach": 0.0},
        {"approach": 1.0},
    ):
        with pytest.raises(ValueError):
            JointRateLimiter(1e-3, **kwargs)


# ----------------------------------------------------------------------------------------------------
# Tracking mode: approach law, held targets, no oscillation


def _settle_bound(limiter: JointRateLimiter, distance, tol: float = 1e-6) -> np.ndarray:
    """Time (s) to come within tol of a held target ``distance`` away, from rest (the class docstring).

    Accelerate at A, cruise at V, brake at a_b along the approach curve: at most s/V + (V/2)(1/A + 1/a_b)
    (exact with a cruise; below it, by AM-GM, for a triangular profile); then the linear zone, where the
    error decays as exp(-k_p t) from e_1 to tol. Plus 10 steps for the jerk ramps and the discretisation.
    """
    V, A, a_b, k = limiter.dq_max, limiter.ddq_max, limiter.a_approach, limiter.k_p
    tail = np.log(np.maximum(limiter._e_linear / tol, 1.0)) / k
    return np.abs(distance) / V + V / 2 * (1 / A + 1 / a_b) + tail + 10 * limiter.dt


def _stopping_distance(limiter: JointRateLimiter, v, a) -> np.ndarray:
    """Distance travelled braking as hard as the limits allow from velocity v >= 0, acceleration a, until v <= 0.

    Jerk -J until the acceleration is -A, then -A; discretised as the limiter integrates. The tracking
    mode brakes like this whenever it is too fast for its approach curve, and else follows the curve.
    """
    v, a = np.array(v, dtype=np.float64), np.array(a, dtype=np.float64)
    distance = np.zeros_like(v)
    dt, A, J = limiter.dt, limiter.ddq_max, limiter.dddq_max
    for _ in range(int(np.max((v / A + (np.abs(a) + A) / J) / dt)) + 3):
        a = np.maximum(a - J * dt, -A)
        distance += np.where(v > 0, np.maximum(v + a * dt, 0.0) * dt, 0.0)
        v = np.where(v > 0, v + a * dt, v)
    return distance


def _sign_changes(errors: np.ndarray, floor: float) -> np.ndarray:
    """Per column of (T, ...) errors, how often the sign flips, ignoring |error| <= floor."""
    signs = np.where(np.abs(errors) > floor, np.sign(errors), 0.0)
    last = np.zeros(errors.shape[1:])
    changes = np.zeros(errors.shape[1:], dtype=int)
    for s in signs:
        changes += (s != 0) & (last != 0) & (s != last)
        last = np.where(s != 0, s, last)
    return changes


@pytest.mark.parametrize("dt,margin", [(1e-3, 1.0), (4e-3, 0.5), (5e-4, 0.1)])
def test_approach_law_is_the_documented_curve(dt, margin):
    limiter = JointRateLimiter(dt, margin=margin)
    a_b, k, e_1 = limiter.a_approach, limiter.k_p, limiter._e_linear
    np.testing.assert_allclose(a_b, 0.5 * limiter.ddq_max)
    tau = (limiter.ddq_max + a_b) / limiter.dddq_max  # the swing from +A to -a_b
    np.testing.assert_allclose(k, np.minimum(0.3 / tau, 1 / dt), rtol=1e-12)
    assert np.all(k * a_b < limiter.dddq_max) and np.all(a_b < limiter.ddq_max)

    e = e_1 * np.geomspace(1e-3, 1e4, 4001)[:, None]  # (E, 7), across the linear zone and far beyond
    f = limiter.approach_velocity(e)
    np.testing.assert_array_equal(limiter.approach_velocity(-e), -f)  # odd
    np.testing.assert_array_equal(limiter.approach_velocity(np.zeros((1, 7))), 0.0)
    np.testing.assert_allclose(f[e[:, 0] <= e_1[0]], (k * e)[e[:, 0] <= e_1[0]], rtol=1e-12)
    assert np.all(f <= np.sqrt(2 * a_b * e) * (1 + 1e-12))
    # Continuous with its slope at e_1: value a_b / k and slope k on both sides.
    h = 1e-6 * e_1

    def at(x):
        return limiter.approach_velocity(x[None])[0]

    np.testing.assert_allclose(at(e_1), a_b / k, rtol=1e-12)
    np.testing.assert_allclose((at(e_1 + h) - at(e_1)) / h, k, rtol=1e-5)
    np.testing.assert_allclose((at(e_1) - at(e_1 - h)) / h, k, rtol=1e-5)
    # On the curve (v = f(e), de/dt = -v) the output decelerates at f f' = d(f^2 / 2)/de <= a_b (= a_b beyond
    # e_1) with jerk f (f f')' <= k a_b: by finite differences of the implementation.
    x = np.linspace(1e-3, 5.0, 50001)  # e / e_1
    fx = limiter.approach_velocity(x[:, None] * e_1)
    decel = np.gradient(fx**2 / 2, x, axis=0) / e_1
    assert np.all(decel <= a_b * (1 + 1e-6))
    np.testing.assert_allclose(decel[x > 1.01], np.broadcast_to(a_b, decel[x > 1.01].shape), rtol=1e-6)
    jerk = fx * np.gradient(decel, x, axis=0) / e_1
    assert np.all(jerk <= k * a_b * (1 + 1e-3)) and np.all(jerk >= -1e-6 * k * a_b)
    # Concave on e > 0 (so a velocity below the curve stays below it as the error shrinks).
    grid = np.linspace(0, 4 * e_1, 2001)  # (G, 7)
    second = np.diff(limiter.approach_velocity(grid), 2, axis=0)
    assert np.all(second <= 1e-12 * a_b / k)


_STEP_SIZES = np.concatenate([np.geomspace(1e-8, 5.0, 30), -np.geomspace(3e-8, 2.0, 10), [0.5, -0.5]])


@pytest.mark.parametrize("dt,margin", [(1e-3, 1.0), (4e-3, 1.0), (5e-4, 0.5), (2e-3, 0.5)])
@pytest.mark.parametrize("filtered", [False, True])
def test_held_step_from_rest_lands_without_overshoot_and_settles(dt, margin, filtered):
    """A held step from rest, 1e-8 to 5 rad, each joint, raw or through the 5 Hz filter (the safety layer).

    Through the filter it lands without overshoot (to roundoff). Raw, the overshoot is at most J dt^3: a
    limiter that passes within-limits signals unchanged has to follow the first step of a jump s <= J dt^3
    exactly (it is also the first step of a within-limits motion starting at full jerk, which the passthrough
    tests demand), and then sits on the target with velocity s/dt and acceleration s/dt^2, which it cannot
    stop at once (1e-5 rad at 1 kHz; the braking curve itself, tested without that first step, does not
    overshoot at all). Either way it settles below 1e-6 rad within the bound of _settle_bound (plus the
    filter's own lag when filtered), and the error changes sign at most once (raw) or never (filtered).
    """
    q0 = np.repeat(Q_DEFAULT[None], len(_STEP_SIZES), axis=0)
    target = q0 + _STEP_SIZES[:, None]
    if filtered:
        layer = SafetyLayer(dt=dt, margin=margin)
        limiter = layer.limiter
    else:
        limiter = JointRateLimiter(dt, margin=margin)
        layer = limiter
    layer.reset(q0)
    bound = _settle_bound(limiter, _STEP_SIZES[:, None])
    if filtered:
        tau = 1.0 / (2 * math.pi * layer.filter.cutoff_hz)
        bound = bound + tau * np.log(np.maximum(np.abs(_STEP_SIZES[:, None]) / 1e-6, 1.0))
    n = int(math.ceil(bound.max() / dt)) + 50
    errors = np.array([layer(target)[0] for _ in range(n)]) - target  # (T, N, 7)

    overshoot = np.max(errors * np.sign(_STEP_SIZES)[None, :, None], axis=0)  # past the target: positive
    roundoff = 64 * EPS * (1 + np.abs(target))
    allowed = roundoff if filtered else limiter.dddq_max * dt**3 + roundoff
    assert np.all(overshoot <= allowed), f"overshoot {np.max(overshoot - allowed):g} beyond the allowance"
    assert np.all(_sign_changes(errors, floor=1e-12) <= (0 if filtered else 1))

    t = np.arange(1, n + 1)[:, None, None] * dt
    late = t >= bound[None]
    assert np.all(np.abs(errors)[np.broadcast_to(late, errors.shape)] < 1e-6)
    if dt == 1e-3 and margin == 1.0:  # the stated figure: a 0.5 rad step settles within 0.7 s on every joint
        assert np.all(np.abs(errors[int(0.7 / dt) :, -2:]) < 1e-6)


def test_libfranka_mode_oscillates_about_a_held_target_where_tracking_settles():
    # The reason for the tracking mode: libfranka's rule on a 0.3 mrad step through the 5 Hz filter.
    q0 = Q_DEFAULT[None]
    target = q0 + 3e-4
    windows = {}
    for mode in MODES:
        layer = SafetyLayer(mode=mode)
        layer.reset(q0)
        err = np.abs(np.array([layer(target)[0] for _ in range(3000)]) - target).max(axis=(1, 2))
        windows[mode] = [err[i * 1000 : (i + 1) * 1000].max() for i in range(3)]
    first, second, third = windows["libfranka"]
    assert third > 10 * 3e-4 and third > second > first  # swings far beyond the step, and growing
    assert windows["tracking"][1] < 1e-9 and windows["tracking"][2] < 1e-12


@st.composite
def policy_targets(draw):
    """Held targets at 60 Hz (16-17 ms at 1 kHz), jumps of 1e-4 to 0.5 rad around q0: (q0, targets, dt)."""
    dt = draw(st.sampled_from([1e-3, 4e-3]))
    n_worlds = draw(st.integers(1, 2))
    n_holds = draw(st.integers(1, 30))
    hold = round(1 / 60 / dt)
    lengths = draw(st.lists(st.sampled_from([hold, hold + 1]), min_size=n_holds, max_size=n_holds))
    scales = draw(st.lists(st.sampled_from([1e-4, 1e-3, 1e-2, 0.1, 0.5]), min_size=n_holds, max_size=n_holds))
    seed = draw(st.integers(0, 2**31 - 1))
    q0 = np.repeat(draw(_q0)[None], n_worlds, axis=0)
    offsets = np.random.default_rng(seed).uniform(-1, 1, (n_holds, n_worlds, 7))
    targets = np.concatenate([np.repeat((q0 + s * o)[None], n, axis=0) for n, s, o in zip(lengths, scales, offsets)])
    return q0, targets, dt


@SMALL
@given(data=policy_targets(), margin=st.sampled_from([1.0, 0.5]))
def test_held_target_after_60hz_targets_is_reached_without_oscillation(data, margin):
    """After any history of 60 Hz jumps, holding the last target: one overshoot at most, then it settles.

    Moving when the target is fixed, the output may have to pass it: by at most what braking as hard as the
    limits allow from its velocity and acceleration takes beyond the target, plus the J dt^3 of a fresh jump
    (the test of steps from rest). After that the approach is monotone: the error changes sign at most once.
    It settles within the from-rest bound for the distance plus that braking distance, plus the time to stop.
    """
    q0, history, dt = data
    limiter = JointRateLimiter(dt, margin=margin)
    limiter.reset(q0)
    _run(limiter, history)
    target = history[-1]
    e0 = target - limiter.q
    towards = np.where(e0 < 0, -1.0, 1.0)
    v0, a0 = limiter.dq * towards, limiter.ddq * towards  # towards the target: positive
    A, J, a_b = limiter.ddq_max, limiter.dddq_max, limiter.a_approach
    beyond = np.maximum(_stopping_distance(limiter, v0, a0) - np.abs(e0), 0.0) + J * dt**3
    bound = _settle_bound(limiter, np.abs(e0) + beyond) + np.abs(v0) / A + (np.abs(a0) + A + a_b) / J
    n = int(math.ceil(bound.max() / dt)) + 20
    errors = np.array([limiter(target)[0] for _ in range(n)]) - target

    assert np.all(_sign_changes(errors, floor=1e-12) <= 1)
    passed = np.maximum(np.max(errors * towards, axis=0), 0.0)  # how far it went past the target
    assert np.all(passed <= beyond + 1e-12), f"passed the target by {np.max(passed - beyond):g} more than allowed"
    t = np.arange(1, n + 1)[:, None, None] * dt
    late = np.broadcast_to(t >= bound[None], errors.shape)
    assert np.all(np.abs(errors)[late] < 1e-6)


@SMALL
@given(data=policy_targets(), margin=st.sampled_from([1.0, 0.5]))
def test_60hz_targets_keep_the_output_within_their_range(data, margin):
    """The error cannot grow: the output stays within the range of the targets seen (and the start).

    Through the safety layer (filter, then tracking limiter). The filtered target is a running average of
    the targets, so it never leaves their range; the output may pass it only where it cannot stop in time
    (the filtered target turns at every jump), which near the edge of the range costs a few percent of its
    width. Allowed: 10% of the width. libfranka's rule leaves it by many widths (next test).
    """
    q0, targets, dt = data
    layer = SafetyLayer(dt=dt, margin=margin)
    layer.reset(q0)
    qs = np.array([layer(t)[0] for t in targets])
    seen = np.concatenate([q0[None], targets])
    lo, hi = np.minimum.accumulate(seen)[1:], np.maximum.accumulate(seen)[1:]
    width = hi - lo
    excess = np.maximum(qs - hi, lo - qs)
    assert np.all(excess <= 0.1 * width + 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("scale", [3e-4, 1e-2, 0.3])
def test_periodic_60hz_targets_do_not_grow_an_oscillation(seed, scale):
    """The same 60 Hz pattern, repeated: the largest error per repetition settles instead of growing.

    (libfranka's rule, for contrast, at scale 3e-4: the error leaves the targets' range many times over.)
    """
    dt = 1e-3
    rng = np.random.default_rng(seed)
    q0 = np.repeat(Q_DEFAULT[None], 2, axis=0)
    holds = [16 + (i % 3 == 0) for i in range(20)]
    pattern = np.concatenate([np.repeat((q0 + scale * rng.uniform(-1, 1, (2, 7)))[None], n, axis=0) for n in holds])
    n_rep = 6
    targets = np.concatenate([pattern] * n_rep)
    per_rep = {}
    for mode in MODES:
        layer = SafetyLayer(dt=dt, mode=mode)
        layer.reset(q0)
        err = np.abs(np.array([layer(t)[0] for t in targets]) - targets)
        per_rep[mode] = err.reshape(n_rep, len(pattern), 2, 7).max(axis=1)  # (n_rep, 2, 7)
    tracking = per_rep["tracking"].max(axis=(1, 2))
    assert np.all(tracking[2:] <= 1.1 * tracking[1])
    assert np.all(tracking <= 2.2 * scale)  # within the range of the targets (twice the scale) and a bit
    if scale == 3e-4:
        assert per_rep["libfranka"].max() > 10 * scale


# ----------------------------------------------------------------------------------------------------
# Safety layer


def test_safety_layer_is_filter_then_limiter():
    dt, fc = 1e-3, 5.0
    rng = np.random.default_rng(1)
    q0 = np.repeat(Q_DEFAULT[None], 2, axis=0)
    targets = np.repeat(q0 + rng.uniform(-0.5, 0.5, (5, 2, 7)), 80, axis=0)  # held, jumping policy targets
    layer = SafetyLayer(cutoff_hz=fc, dt=dt, margin=0.8)
    layer.reset(q0)
    lpf, limiter = LowPassFilter(fc, dt), JointRateLimiter(dt, margin=0.8)
    lpf.reset(q0)
    limiter.reset(q0)
    out = [layer(t) for t in targets]
    ref = [limiter(lpf(t)) for t in targets]
    for (q, dq), (q_ref, dq_ref) in zip(out, ref):
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_array_equal(dq, dq_ref)
    qs = np.array([q for q, _ in out])
    _assert_within_limits(q0, qs, dt, limiter)
    assert np.abs(qs - targets).max() > 0.1  # it did act on the jumps


def test_safety_layer_mode():
    assert SafetyLayer().limiter.mode == "tracking"
    assert SafetyLayer(mode="libfranka").limiter.mode == "libfranka"
    with pytest.raises(ValueError):
        SafetyLayer(mode="exact")


def test_safety_layer_masked_reset():
    q0 = np.repeat(Q_DEFAULT[None], 2, axis=0)
    layer = SafetyLayer()
    layer.reset(q0)
    for _ in range(50):
        layer(q0 + 0.2)
    mask = np.array([True, False])
    layer.reset(q0 - 0.1, mask=mask)
    q, dq = layer(q0 - 0.1)
    np.testing.assert_allclose(q[0], q0[0] - 0.1, atol=1e-15)  # at rest on its own target: nothing moves
    np.testing.assert_allclose(dq[0], 0.0, atol=1e-9)
    assert np.all(np.abs(dq[1]) > 1e-3)


def test_disabled_layer_passes_through_with_finite_difference_velocity():
    dt = 1e-3
    rng = np.random.default_rng(2)
    q0 = np.repeat(Q_DEFAULT[None], 2, axis=0)
    layer = SafetyLayer(dt=dt, enabled=False)
    layer.reset(q0)
    last = q0
    for target in q0 + rng.uniform(-2, 2, (20, 2, 7)):
        q, dq = layer(target)
        np.testing.assert_array_equal(q, target)
        np.testing.assert_allclose(dq, (target - last) / dt, rtol=1e-15)
        last = target
    layer.reset(q0 + 1.0, mask=np.array([False, True]))
    _, dq = layer(q0 + 1.0)
    np.testing.assert_allclose(dq[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(dq[0], (q0[0] + 1.0 - last[0]) / dt, rtol=1e-15)


def test_each_stage_can_be_switched_off_alone():
    """The gap budget's low-pass and rate-limit factors: one stage off, the other as in the full layer."""
    dt = 1e-3
    rng = np.random.default_rng(3)
    q0 = np.repeat(Q_DEFAULT[None], 2, axis=0)
    targets = q0 + rng.uniform(-0.3, 0.3, (40, 2, 7))
    filter_only, limiter_only = SafetyLayer(dt=dt, rate_limit=False), SafetyLayer(dt=dt, low_pass=False)
    alone_filter, alone_limiter = LowPassFilter(5.0, dt), JointRateLimiter(dt)
    for layer in (filter_only, limiter_only):
        layer.reset(q0)
    alone_filter.reset(q0)
    alone_limiter.reset(q0)
    last = q0
    for target in targets:
        q, dq = filter_only(target)
        filtered = alone_filter(target)
        np.testing.assert_array_equal(q, filtered)
        np.testing.assert_allclose(dq, (filtered - last) / dt, rtol=1e-12)
        last = filtered
        np.testing.assert_array_equal(limiter_only(target)[0], alone_limiter(target)[0])


def test_a_saved_and_loaded_layer_continues_exactly():
    """state_dict/load_state_dict (a training checkpoint with sim.safety): a fresh layer loaded mid-way
    gives the same outputs as the layer that ran on."""
    rng = np.random.default_rng(3)
    q0 = np.repeat(Q_DEFAULT[None], 3, axis=0)
    targets = q0 + np.cumsum(rng.uniform(-0.02, 0.02, (80, 3, 7)), axis=0)
    layer, fresh = SafetyLayer(dt=1 / 120), SafetyLayer(dt=1 / 120)
    layer.reset(q0)
    fresh.reset(q0 + 1.0)  # another state, all of it overwritten by the load
    for q in targets[:40]:
        layer(q)
    fresh.load_state_dict(layer.state_dict())
    for q in targets[40:]:
        for a, b in zip(layer(q), fresh(q)):
            np.testing.assert_array_equal(a, b)
