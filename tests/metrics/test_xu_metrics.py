"""Xu 2023 metrics, eqs. (23)–(25) and normalised EMG: closed forms and invariances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aan._validate import ConfigError
from aan.metrics.xu import (dimensionless_squared_jerk, energy_per_unit_distance, jerk, normalized_emg,
                            rmse)


def min_jerk(D, T, n):
    t = np.linspace(0.0, T, n)
    s = t / T
    return t, D * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


def test_dsj_of_a_minimum_jerk_movement_is_720():
    # q = D(10s³ − 15s⁴ + 6s⁵): q⃛ = (D/T³)(60 − 360s + 360s²) exactly (the Savitzky–Golay jerk is
    # exact for quintics), ∫q⃛² dt = 720 D²/T⁵ and q_max = D. For the quartic integrand the
    # trapezoidal rule's Euler–Maclaurin series ends: + h²/12·[f']₀¹ − h⁴/720·[f''']₀¹
    # = 7200 h² − 4320 h⁴ (h = 1/(n − 1)).
    # Rounding: the jerk is within dj = 200 ε|D|/dt³ of the exact one (measured 30-170), so the DSJ is within
    # T⁵/D² (2 dj ∫|q⃛| dt + dj² T) of the exact sum. That bound is what the DSJ is held to: at n = 2001
    # (dt³ = 1e-9) it is 0.016, more than the 0.0018 of the Euler–Maclaurin terms, which the other two
    # cases check (there it is 6e-5 against 0.045, and 1e-9 against 2.9); at n = 2001 it holds the 720 to
    # 2.3e-5 relative. A fixed 1e-8 relative failed on a
    # machine whose rounding gave 720.0018074 for 720.0018000.
    for D, T, n in [(0.7, 2.0, 2001), (-1.3, 0.4, 401), (2.0, 5.0, 51)]:
        t, q = min_jerk(D, T, n)
        s = t / T
        dt = t[1] - t[0]
        exact = D / T ** 3 * (60 - 360 * s + 360 * s ** 2)
        dj = 1e-12 + 200 * np.finfo(float).eps * abs(D) / dt ** 3
        np.testing.assert_allclose(jerk(q, dt), exact, rtol=0, atol=dj)
        expected = 720.0 + 7200.0 / (n - 1) ** 2 - 4320.0 / (n - 1) ** 4
        bound = 1e-12 * expected + T ** 5 / D ** 2 * (2 * dj * np.trapezoid(np.abs(exact), t) + dj ** 2 * T)
        assert bound < (3e-5 * expected if n == 2001 else 0.01 * (expected - 720.0))  # not vacuous
        for amp in ("range", "excursion"):
            assert abs(dimensionless_squared_jerk(q, dt, amplitude=amp) - expected) <= bound
        assert abs(dimensionless_squared_jerk(q, dt, amplitude="half_range") - 4 * expected) <= 4 * bound


def test_jerk_and_dsj_of_a_sinusoid():
    # q = A sin ωt over k periods: q⃛ = −Aω³ cos ωt, ∫q⃛² = A²ω⁶T/2, so DSJ = (ωT)⁶/2 with q_max = A
    A, k, T = 0.4, 3, 6.0
    w = 2 * np.pi * k / T
    t = np.linspace(0, T, 6001)
    q = A * np.sin(w * t) + 0.2
    np.testing.assert_allclose(jerk(q, t[1] - t[0]), -A * w ** 3 * np.cos(w * t), rtol=0, atol=1e-5 * A * w ** 3)
    dsj = dimensionless_squared_jerk(q, t[1] - t[0], amplitude="half_range")
    assert dsj == pytest.approx((w * T) ** 6 / 2, rel=1e-6)
    assert dimensionless_squared_jerk(q, t[1] - t[0]) == pytest.approx((w * T) ** 6 / 8, rel=1e-6)


@settings(max_examples=25)
@given(c=st.floats(1e-3, 1e3), lam=st.floats(0.05, 20.0), shift=st.floats(-5, 5))
def test_dsj_is_invariant_to_amplitude_and_duration(c, lam, shift):
    t, q = min_jerk(1.0, 1.0, 301)
    q = q + 0.05 * np.sin(7 * t)                 # not a pure polynomial
    dt = t[1] - t[0]
    base = dimensionless_squared_jerk(q, dt)
    assert dimensionless_squared_jerk(c * q, dt) == pytest.approx(base, rel=1e-9)
    # (a shift only costs rounding: jerk of values ~|shift| from differences scaled by 1/dt³)
    assert dimensionless_squared_jerk(c * q + shift, dt) == pytest.approx(base, rel=1e-6)
    assert dimensionless_squared_jerk(q, lam * dt) == pytest.approx(base, rel=1e-9)


def test_dsj_is_invariant_to_duration_when_resampled():
    # the same movement slowed down 3x and sampled with the same dt
    dt = 1e-3
    fast = min_jerk(0.5, 0.6, 601)[1] + 0.02 * np.sin(np.linspace(0, 3 * np.pi, 601))
    t_slow = np.arange(1801) * dt
    s = t_slow / 1.8
    slow = 0.5 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5) + 0.02 * np.sin(3 * np.pi * s)
    assert dimensionless_squared_jerk(slow, dt) == pytest.approx(dimensionless_squared_jerk(fast, dt), rel=1e-4)


def test_dsj_batches_over_leading_axes(rng):
    q = np.cumsum(rng.normal(size=(3, 2, 200)), axis=-1)
    out = dimensionless_squared_jerk(q, 0.01, window=11)
    assert out.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            assert out[i, j] == pytest.approx(dimensionless_squared_jerk(q[i, j], 0.01, window=11), rel=1e-12)


def test_smoother_is_smaller():
    t, q = min_jerk(1.0, 1.0, 1001)
    bumpy = q + 0.01 * np.sin(2 * np.pi * 10 * t)
    assert dimensionless_squared_jerk(bumpy, t[1] - t[0]) > 10 * dimensionless_squared_jerk(q, t[1] - t[0])


def test_epud_closed_forms():
    d = np.linspace(-0.2, 0.3, 50)
    assert energy_per_unit_distance(np.full(50, -7.5), d) == pytest.approx(7.5, rel=1e-14)
    assert energy_per_unit_distance([1.0, 2.0, 3.0], [1.0, -1.0, 2.0]) == pytest.approx((1 + 2 + 6) / 4)
    assert energy_per_unit_distance([5.0, 5.0], [0.0, 0.0]) == 0.0          # no deformation: 0, not NaN
    out = energy_per_unit_distance([[2.0, 2.0], [1.0, 3.0]], [[0.1, -0.1], [0.0, 0.0]])
    np.testing.assert_array_equal(out, [2.0, 0.0])


def test_rmse_closed_forms():
    t = np.arange(1000) * (2 * np.pi / 1000)
    q_d = np.stack([np.cos(t), 0.3 * np.ones_like(t)])
    q = q_d + np.stack([0.2 * np.sin(3 * t), np.full_like(t, -0.05)])
    np.testing.assert_allclose(rmse(q, q_d), [0.2 / np.sqrt(2), 0.05], rtol=1e-12)
    assert rmse([1.0, 2.0], [1.0, 2.0]) == 0.0


def test_normalized_emg():
    n = 100
    env = np.empty((4, n))
    for c, level in enumerate([0.1, 0.4, 0.3, 0.8]):
        env[c] = level * (1 + np.sin(np.linspace(0, 2 * np.pi, n, endpoint=False)))   # mean = level
    mvc = np.array([0.5, 0.8, 0.6, 1.0])
    ratios = np.array([0.2, 0.5, 0.5, 0.8])
    out = normalized_emg(env, mvc, [[0, 1, 2], [2, 3]])        # channel 2 serves both joints
    np.testing.assert_allclose(out, [ratios[:3].mean(), ratios[2:].mean()], rtol=1e-12)
    named = normalized_emg(np.stack([env, 2 * env]), mvc, {"hip": [0, 1, 2], "knee": [2, 3]})
    np.testing.assert_allclose(named["knee"], [ratios[2:].mean(), 2 * ratios[2:].mean()], rtol=1e-12)


@pytest.mark.parametrize("call, field", [
    (lambda: dimensionless_squared_jerk(np.ones(50), 0.01), "zero amplitude"),
    (lambda: dimensionless_squared_jerk(np.arange(5.0), 0.01), "samples"),
    (lambda: dimensionless_squared_jerk(np.arange(50.0), 0.0), "dt"),
    (lambda: dimensionless_squared_jerk(np.arange(50.0), 0.01, window=8), "window"),
    (lambda: dimensionless_squared_jerk(np.arange(50.0), 0.01, polyorder=2), "polyorder"),
    (lambda: dimensionless_squared_jerk(np.arange(50.0), 0.01, amplitude="rms"), "amplitude"),
    (lambda: dimensionless_squared_jerk(np.r_[np.arange(49.0), np.nan], 0.01), "finite"),
    (lambda: energy_per_unit_distance(np.ones(3), np.ones(4)), "broadcast"),
    (lambda: energy_per_unit_distance(1.0, 1.0), "scalar"),
    (lambda: rmse(np.ones(3), np.ones(2)), "broadcast"),
    (lambda: normalized_emg(np.ones((2, 10)), [1.0, 0.0], [[0, 1]]), "mvc"),
    (lambda: normalized_emg(np.ones((2, 10)), [1.0, 1.0], [[0, 2]]), "channel"),
    (lambda: normalized_emg(np.ones((2, 10)), [1.0, 1.0], [[]]), "non-empty"),
    (lambda: normalized_emg(-np.ones((2, 10)), [1.0, 1.0], [[0]]), ">= 0"),
])
def test_bad_input(call, field):
    with pytest.raises(ConfigError, match=field):
        call()
