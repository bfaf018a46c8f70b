"""Mutation-driven tests of aan.emg.synth (issue 15): oracles are a direct (non-FFT) evaluation of the
documented DFT construction, documented limits and the documented input contract."""

from __future__ import annotations

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.emg import band_limited_noise, resample_activation

FS = 1024.0


def _direct_noise(channels, samples, fs, band, seed):
    """The docstring's construction summed explicitly: on every DFT bin k of the band (never DC or
    Nyquist) an independent X_k = Z1 + i Z2 (Z1, then Z2, drawn as (channels, K) blocks), and
    x_n = (2/N) Σ_k Re(X_k e^{2πi k n / N}) scaled by N / (2 √K) to unit variance."""
    rng = np.random.default_rng(seed)
    f = np.arange(samples // 2 + 1) * fs / samples
    bins = [i for i, fi in enumerate(f) if band[0] <= fi <= band[1] and 0.0 < fi < fs / 2.0]
    z1 = rng.standard_normal((channels, len(bins)))
    z2 = rng.standard_normal((channels, len(bins)))
    n = np.arange(samples)
    x = np.zeros((channels, samples))
    for j, k in enumerate(bins):
        th = 2 * np.pi * k * n / samples
        x += z1[:, j:j + 1] * np.cos(th) - z2[:, j:j + 1] * np.sin(th)
    return x * (2.0 / samples) * samples / (2.0 * np.sqrt(len(bins))), bins


@pytest.mark.parametrize("samples, fs, band", [(64, 1024.0, (16.0, 160.0)), (65, FS, (0.0, 600.0)),
                                               (128, 1024.0, (40.0, 512.0))])
def test_band_limited_noise_is_the_stated_dft_sum(samples, fs, band):
    # 64 samples at 1024 Hz: bins every 16 Hz, the band edges fall exactly on bins 1 and 10, so
    # >= vs > matters; 128 samples: the band reaches the Nyquist bin 64 (512 Hz), which is excluded
    want, bins = _direct_noise(3, samples, fs, band, seed=11)
    got = band_limited_noise(3, samples, fs, band, np.random.default_rng(11))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    if samples == 64:
        assert bins[0] == 1 and bins[-1] == 10     # 16 Hz and 160 Hz are in
    if samples == 128:
        assert bins[-1] == 63                      # the Nyquist bin 64 (= 1024 Hz = fs/2) is out


def test_noise_excludes_dc_and_nyquist_even_with_a_band_from_0_to_nyquist():
    # an even record with a band covering everything: only bins 1..N/2-1 carry power, so every
    # channel has zero mean and no (-1)^n component
    x = band_limited_noise(2, 32, 32.0, (0.0, 16.0 - 1e-9), np.random.default_rng(3))
    X = np.fft.rfft(x, axis=-1)
    np.testing.assert_allclose(X[:, [0, -1]], 0.0, atol=1e-12)
    assert np.all(np.abs(X[:, 1:-1]) > 0)


def test_resample_rejects_activations_longer_than_the_times():
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ConfigError, match="shape"):
        resample_activation(t, np.full((2, 6), 0.5))
    with pytest.raises(ConfigError, match="shape"):
        resample_activation(t, np.full(6, 0.5))
    with pytest.raises(ConfigError, match="shape"):
        resample_activation(t, np.full((2, 4), 0.5))


@pytest.mark.parametrize("t", [np.linspace(0.0, 1.0, 5)[None, :], np.linspace(0.0, 1.0, 5)[:, None]])
def test_resample_rejects_times_that_are_not_a_vector(t):
    with pytest.raises(ConfigError, match="strictly increasing vector"):
        resample_activation(t, np.full(5, 0.5))


@pytest.mark.parametrize("channels", [0, 2.5, True, "2"])
def test_smooth_random_activation_channel_count_must_be_an_integer(channels):
    # a count given as text (e.g. read from a config file) is a ConfigError, not a TypeError
    from aan.emg import smooth_random_activation

    with pytest.raises(ConfigError, match="channels"):
        smooth_random_activation(channels, 1.0, rng=0)


def test_resample_linear_and_pchip_are_the_named_interpolants():
    # on a kinked, non-linear data set the two interpolants differ; each equals its scipy/numpy
    # counterpart
    from scipy.interpolate import PchipInterpolator

    t = np.array([0.0, 0.01, 0.03, 0.035, 0.06])
    a = np.array([[0.1, 0.9, 0.2, 0.6, 0.3], [0.0, 0.2, 0.8, 1.0, 0.5]])
    t_lin, a_lin = resample_activation(t, a, fs=1000.0, method="linear")
    t_pc, a_pc = resample_activation(t, a, fs=1000.0, method="pchip")
    np.testing.assert_allclose(t_lin, np.arange(61) / 1000.0, atol=1e-15)
    np.testing.assert_allclose(a_lin, [np.interp(t_lin, t, row) for row in a], atol=1e-15)
    np.testing.assert_allclose(a_pc, PchipInterpolator(t, a, axis=1)(t_pc), atol=1e-15)
    assert np.abs(a_lin - a_pc).max() > 0.05


def test_model_is_immutable_after_validation():
    # the parameters are checked once, at construction: they cannot be changed afterwards
    import dataclasses

    from aan.emg import SEMGModel

    m = SEMGModel()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.noise_rms = -1.0
