"""Mutation-driven tests of aan.emg.filters (issue 15): each oracle is independent of the code's own
expressions (a documented procedure recomputed with other numpy tools, a closed form, a documented limit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.emg import (EMGFilterConfig, EMGProcessor, SEMGModel, envelope_lag, mvc_from_recording,
                     smooth_random_activation, synthesize_emg)

FS = 1024.0
CFG = EMGFilterConfig()


def _lag_oracle(cfg, seed, duration):
    """envelope_lag's documented procedure recomputed independently: the same seeded synthetic
    record, an explicit dot-product cross-correlation over the record without 2 s at each end,
    and the vertex of a least-squares parabola (np.polyfit) through the three samples at the peak."""
    rng = np.random.default_rng(seed)
    a = smooth_random_activation(1, duration, fs=cfg.fs, bandwidth=2.0, rng=rng)
    raw = synthesize_emg(a, SEMGModel(fs=cfg.fs, mains_amplitude=0.0), rng=rng)
    p = EMGProcessor(cfg)
    causal, zero = p.stream().process(raw)[0], p.offline(raw)[0]
    m = int(2 * cfg.fs)
    x = zero[m:-m] - zero[m:-m].mean()
    lags = range(int(0.5 * cfg.fs) + 1)
    xc = np.array([np.dot(x, causal[m + k:m + k + x.size]) for k in lags])
    k = int(np.argmax(xc))
    c2, c1, _ = np.polyfit([-1.0, 0.0, 1.0], xc[k - 1:k + 2], 2)
    return (k - c1 / (2.0 * c2)) / cfg.fs, k


@pytest.mark.parametrize("order, seed", [(1, 3), (2, 1), (3, 1)])
def test_envelope_lag_is_the_parabola_refined_cross_correlation_peak(order, seed):
    cfg = EMGFilterConfig(envelope_order=order)
    want, k = _lag_oracle(cfg, seed, 8.0)
    # the sub-sample refinement is non-trivial here (0.25-0.41 samples), so its sign and form matter
    assert 0.2 < abs(want * FS - k) < 0.5
    assert envelope_lag(cfg, seed=seed, duration=8.0) == pytest.approx(want, abs=1e-6 / FS)


def test_envelope_lag_default_record_is_30_s_of_seed_0():
    # the documented lags (≈ 39 ms for order 2) are those of the default call
    want, _ = _lag_oracle(CFG, 0, 30.0)
    assert envelope_lag(CFG) == pytest.approx(want, abs=1e-6 / FS)
    assert 0.037 < want < 0.042


def test_envelope_lag_needs_more_than_4_s():
    # 2 s are dropped at each end: a 3.5 s record leaves nothing, 4.5 s is enough
    with pytest.raises(ConfigError, match="exceed 4 s"):
        envelope_lag(CFG, duration=3.5)
    assert 0.0 < envelope_lag(CFG, duration=4.5) < 0.1


def test_offline_envelope_of_a_tone_is_flat_up_to_both_edges():
    # |cos| of a 100 Hz tone has mean 2/π; an even reflection continues cos smoothly, and the
    # envelope low-pass is padded long enough (20 time constants) to forget its initial state:
    # the envelope is 2/π within 1 % at every sample, edges included (a one-sample pad starts it
    # ≈ 14 % high)
    t = np.arange(int(2 * FS)) / FS
    u = EMGProcessor(CFG).offline(np.cos(2 * np.pi * 100.0 * t)[None])[0]
    np.testing.assert_allclose(u, 2 / np.pi, rtol=0.01)


def _modulated(seed=4):
    rng = np.random.default_rng(seed)
    a = smooth_random_activation(3, 4.0, fs=FS, bandwidth=1.0, rng=rng)
    return synthesize_emg(a, SEMGModel(mvc_rms=(0.3, 0.6, 1.1), mains_amplitude=0.0), rng=rng)


def test_mvc_without_window_and_trim_is_the_plain_envelope_peak():
    raw = _modulated()
    u = EMGProcessor(CFG).offline(raw)
    np.testing.assert_array_equal(mvc_from_recording(raw, CFG, window=0.0, trim=0.0), u.max(axis=1))
    # the peaks do not sit in the first samples: the whole record must be searched
    assert np.all(u.argmax(axis=1) > 100)


def test_mvc_is_the_peak_of_the_windowed_mean_inside_the_trim():
    raw = _modulated()
    u = EMGProcessor(CFG).offline(raw)
    window, trim = 0.25, 0.5
    n, m = int(round(window * FS)), int(round(trim * FS))
    inner = u[:, m:u.shape[1] - m]
    want = [np.convolve(row, np.ones(n) / n, mode="valid").max() for row in inner]
    np.testing.assert_allclose(mvc_from_recording(raw, CFG, window=window, trim=trim), want, rtol=1e-12)
    # and a peak placed inside the trimmed margin is ignored
    raw2 = raw.copy()
    raw2[:, -200:] *= 20.0
    np.testing.assert_allclose(mvc_from_recording(raw2, CFG, window=window, trim=trim), want, rtol=0.02)


@pytest.mark.parametrize("mvc", [[0.0], [1.0, 0.0], [-0.5], [-1.5]])
def test_mvc_must_be_strictly_positive(mvc):
    with pytest.raises(ConfigError, match="> 0"):
        EMGProcessor(CFG, mvc=mvc)


@pytest.mark.parametrize("n", [30, 32, 33, 34, 40])
def test_offline_needs_more_samples_than_scipys_default_pad(n):
    # scipy's sosfiltfilt rejects a record no longer than its default pad length (3 (2 sections + 1)
    # = 33 for the 5-section front filter): offline accepts exactly the records scipy accepts
    from scipy import signal

    x = np.cos(0.3 * np.arange(n))[None]
    try:
        signal.sosfiltfilt(CFG.front_sos(), x, axis=-1, padtype="even")
        scipy_ok = True
    except ValueError:
        scipy_ok = False
    assert scipy_ok == (n > 33)
    if scipy_ok:
        assert EMGProcessor(CFG).offline(x).shape == x.shape
    else:
        with pytest.raises(ConfigError, match="more than 33 samples"):
            EMGProcessor(CFG).offline(x)
