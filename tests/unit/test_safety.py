"""Safety layer: libfranka's low-pass filter and (tightened) joint rate limiter, batched."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.control.safety import JointRateLimiter, LowPassFilter, SafetyLayer
from pipeline.robot.limits import JOINT, Q_DEFAULT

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
    for name, x, limit, order in (("velocity", dq, limiter.dq_max, 1), ("acceleration", ddq, limiter.ddq_max, 2),
                                  ("jerk", dddq, limiter.dddq_max, 3)):
        excess = np.max(np.abs(x) - limit)
        assert excess <= _roundoff(outputs, dt, order), f"{name} limit exceeded by {excess:g}"


def _run(limiter: JointRateLimiter, targets: np.ndarray):
    qs, dqs = zip(*(limiter(t) for t in targets))
    return np.array(qs), np.array(dqs)


class _LinearBound(JointRateLimiter):
    """libfranka's own safe acceleration bound, min(J/A * headroom, A), everything else unchanged."""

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
    lambda u: (JOINT.q_min + JOINT.q_max) / 2 + np.array(u) * (JOINT.q_max - JOINT.q_min) / 2)


@st.composite
def wild_targets(draw):
    """Piecewise-constant targets with jumps from 1e-4 rad to 20 rad, plus per-step jitter (T, N, 7)."""
    n_worlds = draw(st.integers(1, 3))
    n_segments = draw(st.integers(1, 8))
    lengths = draw(st.lists(st.integers(1, 50), min_size=n_segments, max_size=n_segments))
    offsets = draw(arrays(np.float64, (n_segments, n_worlds, 7), elements=st.floats(-1.0, 1.0)))
    scales = draw(st.lists(st.sampled_from([1e-4, 1e-3, 1e-2, 0.1, 1.0, 20.0]), min_size=n_segments, max_size=n_segments))
    jitter = draw(st.sampled_from([0.0, 1e-3, 0.1, 1.0]))
    seed = draw(st.integers(0, 2**31 - 1))
    q0 = np.repeat(draw(_q0)[None], n_worlds, axis=0)
    targets = np.concatenate([np.repeat((q0 + s * o)[None], n, axis=0) for n, s, o in zip(lengths, scales, offsets)])
    targets = targets + jitter * np.random.default_rng(seed).uniform(-1, 1, targets.shape)
    return q0, targets


@PROPERTY
@given(data=wild_targets(), dt=st.sampled_from([1e-3, 4e-3]), margin=st.sampled_from([1.0, 0.5, 0.1]))
def test_limiter_never_exceeds_limits(data, dt, margin):
    q0, targets = data
    limiter = JointRateLimiter(dt, margin=margin)
    limiter.reset(q0)
    qs, dqs = _run(limiter, targets)
    _assert_within_limits(q0, qs, dt, limiter)
    dq, _, _ = _derivatives(q0, qs, dt)
    np.testing.assert_allclose(dqs, dq, rtol=0, atol=1e-12)  # returned velocity is the output's own


@SMALL
@given(data=wild_targets(), dt=st.sampled_from([1e-3, 4e-3]))
def test_limiter_output_passes_a_second_limiter_unchanged(data, dt):
    # The output rides the limits (and their boundary) wherever the targets jump: a sharp passthrough check.
    q0, targets = data
    first, second = JointRateLimiter(dt), JointRateLimiter(dt)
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
        scale = fraction * margin * np.min([JOINT.dq_max / np.abs(dq).max(0), JOINT.ddq_max / np.abs(ddq).max(0),
                                            JOINT.dddq_max / np.abs(dddq).max(0)], axis=0)
    scale = np.where(np.isfinite(scale), scale, 0.0)
    return q0[None], (q0 + scale * shape)[:, None], dt, margin


@PROPERTY
@given(signal=smooth_signals())
def test_smooth_signal_within_limits_passes_unchanged(signal):
    q0, q_ref, dt, margin = signal
    limiter = JointRateLimiter(dt, margin=margin)
    limiter.reset(q0)
    qs, dqs = _run(limiter, q_ref)
    np.testing.assert_allclose(qs, q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(dqs, _derivatives(q0, q_ref, dt)[0], rtol=0, atol=1e-6)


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
        columns.append(np.concatenate([up, np.zeros(20), -up[::-1], np.zeros(5), -up, np.zeros(20), up[::-1],
                                       np.zeros(10)]))
    n = max(map(len, columns))
    return np.stack([np.pad(c, (0, n - len(c))) for c in columns], axis=1)


@pytest.mark.parametrize("dt", [1e-3, 5e-4])  # at dt J / A = 1 (2 ms) libfranka's bound is exact for it
def test_time_optimal_signal_passes_unchanged_where_libfrankas_bound_clips_it(dt):
    q0 = Q_DEFAULT[None]
    ddq = _time_optimal_to_dq_max(dt)
    q_ref = (q0 + np.cumsum(np.cumsum(ddq, axis=0) * dt, axis=0) * dt)[:, None, :]
    limiter = JointRateLimiter(dt)
    _assert_within_limits(q0, q_ref, dt, limiter)
    assert np.all(np.abs(_derivatives(q0, q_ref, dt)[0]).max(axis=(0, 1)) >= JOINT.dq_max * (1 - 2e-6))

    limiter.reset(q0)
    np.testing.assert_allclose(_run(limiter, q_ref)[0], q_ref, rtol=0, atol=1e-9)

    libfranka = _LinearBound(dt)
    libfranka.reset(q0)
    assert np.abs(_run(libfranka, q_ref)[0] - q_ref).max() > 1e-5  # the change is needed for passthrough


def test_libfrankas_bound_overshoots_velocity_where_the_exact_bound_does_not():
    # dt * J / A = 2 > 1: libfranka's linear bound lets the velocity run past dq_max.
    dt = 4e-3
    q0 = Q_DEFAULT[None]
    targets = np.repeat(q0[None] + 50.0, 300, axis=0)
    libfranka = _LinearBound(dt)
    libfranka.reset(q0)
    dq, _, _ = _derivatives(q0, _run(libfranka, targets)[0], dt)
    assert np.any(np.abs(dq) > JOINT.dq_max * 1.01)
    limiter = JointRateLimiter(dt)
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
    limiter = JointRateLimiter(dt)
    limiter.reset(q0)
    qs, dqs = _run(limiter, targets)
    np.testing.assert_allclose(qs[-1], q0 + 0.3, atol=1e-9)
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
        single.reset(q0[i:i + 1])
        np.testing.assert_array_equal(_run(single, targets[:, i:i + 1])[0][:, 0], qs[:, i])

    q_before, dq_before, ddq_before = batch.q.copy(), batch.dq.copy(), batch.ddq.copy()
    mask = np.array([False, True, False])
    q_new = np.repeat((Q_DEFAULT + 0.1)[None], 3, axis=0)
    batch.reset(q_new, mask=mask)
    np.testing.assert_array_equal(batch.q[1], q_new[1])
    np.testing.assert_array_equal(batch.dq[1], 0.0)
    np.testing.assert_array_equal(batch.ddq[1], 0.0)
    for state, before in ((batch.q, q_before), (batch.dq, dq_before), (batch.ddq, ddq_before)):
        np.testing.assert_array_equal(state[~mask], before[~mask])
    assert np.any(dq_before[1] != 0.0)  # the reset did change something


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
