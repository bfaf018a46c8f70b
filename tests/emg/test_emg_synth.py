"""Synthetic surface EMG: noise band and variance, mains, seeding, activation resampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.emg import (SEMGModel, band_limited_noise, resample_activation, smooth_random_activation,
                     synthesize_emg)

FS = 1024.0
QUIET = dict(mains_amplitude=0.0, noise_rms=0.0)


def test_band_limited_noise_has_unit_variance_and_no_power_outside_the_band():
    n = 1 << 15
    x = band_limited_noise(8, n, FS, (20.0, 450.0), np.random.default_rng(0))
    # ≈ 8 · 13760 independent bins: the sample variance is within ~0.4 % (1σ) of 1
    assert x.var() == pytest.approx(1.0, rel=0.02)
    assert abs(x.mean()) < 0.01
    f = np.fft.rfftfreq(n, 1 / FS)
    X = np.abs(np.fft.rfft(x, axis=1))
    out = (f < 20.0) | (f > 450.0)
    assert X[:, out].max() < 1e-9 * X.max()


def test_mains_pickup_is_the_stated_sinusoid_per_channel():
    n = 2048
    model = SEMGModel(mains_amplitude=(0.1, 0.3), mains_phase=(0.0, 1.0), mains_frequency=60.0, noise_rms=0.0)
    x = synthesize_emg(np.zeros((2, n)), model, rng=0)
    t = np.arange(n) / FS
    expected = np.array([[0.1], [0.3]]) * np.sin(2 * np.pi * 60.0 * t + np.array([[0.0], [1.0]]))
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-15)


def test_emg_amplitude_is_proportional_to_activation():
    # stationary activation a: EMG ~ N(0, (g a)²), so mean |x| = √(2/π) g a
    levels = np.array([[0.1], [0.4], [1.0]])
    model = SEMGModel(mvc_rms=(0.5, 0.5, 0.2), **QUIET)
    x = synthesize_emg(np.broadcast_to(levels, (3, 1 << 15)), model, rng=1)
    g = np.array([0.5, 0.5, 0.2])
    np.testing.assert_allclose(np.abs(x).mean(axis=1), math.sqrt(2 / math.pi) * g * levels[:, 0], rtol=0.02)
    np.testing.assert_allclose(x.std(axis=1), g * levels[:, 0], rtol=0.02)


def test_sensor_noise_adds_in_quadrature():
    x = synthesize_emg(np.full((2, 1 << 15), 0.2), SEMGModel(mvc_rms=0.5, mains_amplitude=0.0, noise_rms=0.05),
                       rng=2)
    assert x.std() == pytest.approx(math.hypot(0.1, 0.05), rel=0.02)


def test_shape_factor_uses_the_inverse_of_eq1():
    # A < 0: amplitude g · a⁻¹(a); at a = 1 it is g whatever A, at a = 0.25 it is below g · 0.25
    a = np.broadcast_to(np.array([[1.0], [0.25]]), (2, 1 << 15))
    A = -3.0
    x = synthesize_emg(a, SEMGModel(shape_factor=A, mvc_rms=1.0, **QUIET), rng=3)
    expected = np.log1p(0.25 * math.expm1(A)) / A   # 0.1297
    np.testing.assert_allclose(x.std(axis=1), [1.0, expected], rtol=0.02)


def test_seed_reproducibility():
    a = smooth_random_activation(2, 2.0, rng=4)
    x1 = synthesize_emg(a, rng=11)
    assert np.array_equal(x1, synthesize_emg(a, rng=11))
    assert np.array_equal(x1, synthesize_emg(a, rng=np.random.default_rng(11)))
    assert not np.allclose(x1, synthesize_emg(a, rng=12))
    assert np.array_equal(a, smooth_random_activation(2, 2.0, rng=4))


def test_smooth_random_activation_spans_0_1_and_is_slow():
    a = smooth_random_activation(3, 8.0, bandwidth=2.0, rng=5)
    np.testing.assert_allclose(a.min(axis=1), 0.0, atol=0)
    np.testing.assert_allclose(a.max(axis=1), 1.0, rtol=1e-15)
    f = np.fft.rfftfreq(a.shape[1], 1 / FS)
    A = np.abs(np.fft.rfft(a - a.mean(axis=1, keepdims=True), axis=1))
    assert A[:, f > 2.0].max() < 1e-9 * A.max()


@pytest.mark.parametrize("kwargs, field", [
    (dict(mvc_rms=0.0), "mvc_rms"),
    (dict(mvc_rms=(0.5, -0.1)), "mvc_rms"),
    (dict(mvc_rms=[[0.5]]), "mvc_rms"),
    (dict(mains_amplitude=-1.0), "mains_amplitude"),
    (dict(mains_phase=float("nan")), "mains_phase"),
    (dict(mains_frequency=600.0), "mains_frequency"),
    (dict(noise_rms=-0.1), "noise_rms"),
    (dict(shape_factor=0.5), "shape_factor"),
    (dict(band=(20.0, 520.0)), "band"),
    (dict(band=(450.0, 20.0)), "band"),
])
def test_model_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SEMGModel(**kwargs)


@pytest.mark.parametrize("a, match", [
    (np.full((1, 100), 1.5), r"\[0, 1\]"),
    (np.full((1, 100), -0.1), r"\[0, 1\]"),
    (np.full((1, 100), np.nan), "finite"),
    (np.zeros(100), "shape"),
])
def test_synthesize_rejects_bad_activations(a, match):
    with pytest.raises(ConfigError, match=match):
        synthesize_emg(a, rng=0)


def test_per_channel_parameters_must_match_the_channel_count():
    with pytest.raises(ConfigError, match="mvc_rms has 2 entries for 3 channels"):
        synthesize_emg(np.zeros((3, 100)), SEMGModel(mvc_rms=(0.1, 0.2)), rng=0)


# ---------------------------------------------------------------- resampling

def test_resample_linear_is_exact_on_a_linear_ramp_and_keeps_the_grid():
    t = np.linspace(0.0, 2.0, 21)             # 10 Hz
    t_out, a = resample_activation(t, t / 2.0, fs=FS, method="linear")
    assert t_out.size == 2049 and t_out[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.diff(t_out), 1 / FS, rtol=1e-9)
    np.testing.assert_allclose(a, t_out / 2.0, atol=1e-15)


def test_resample_pchip_tracks_a_smooth_activation_from_an_irregular_grid(rng):
    t = np.sort(np.r_[0.0, rng.uniform(0.0, 3.0, 300), 3.0])
    f = lambda s: 0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * s)      # noqa: E731
    t_out, a = resample_activation(t, np.stack([f(t), 1 - f(t)]), fs=FS)
    assert a.shape == (2, t_out.size)
    np.testing.assert_allclose(a[0], f(t_out), atol=2e-3)       # 100 Hz mean spacing, smooth target
    np.testing.assert_allclose(a[0] + a[1], 1.0, atol=1e-12)    # PCHIP is linear in the data


@pytest.mark.parametrize("method", ["pchip", "linear"])
def test_resample_stays_in_0_1_on_data_touching_the_bounds(method):
    t = np.arange(11) * (64 / FS)            # every 64th output sample is a data time
    data = np.array([0, 1, 0, 1, 1, 0, 0, 1, 0, 0.5, 1.0])
    _, a = resample_activation(t, data, method=method)
    assert a.min() >= 0.0 and a.max() <= 1.0
    np.testing.assert_allclose(a[::64], data, atol=1e-15)   # interpolates the data


@pytest.mark.parametrize("t, a, match", [
    ([0.0, 0.1, 0.1], [0.0, 0.5, 1.0], "increasing"),
    ([0.0], [0.0], "increasing"),
    ([0.0, 0.1, 0.2], [0.0, 0.5], "shape"),
    ([0.0, 0.1], [0.0, 2.0], r"\[0, 1\]"),
])
def test_resample_rejects_bad_inputs(t, a, match):
    with pytest.raises(ConfigError, match=match):
        resample_activation(t, a)
