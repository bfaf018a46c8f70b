"""End to end: synthetic EMG → conditioning chain → normalised envelope → eq. (1) activation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from aan.emg import (EMGFilterConfig, EMGProcessor, SEMGModel, activation, envelope_lag,
                     mvc_from_recording, smooth_random_activation, synthesize_emg)

FS = 1024.0
CFG = EMGFilterConfig()
GAINS = (0.3, 0.5, 1.0)         # MVC RMS per channel [mV]
EDGE = int(2 * FS)              # ignored at both ends (notch and envelope transients)


def inner(x, shift=0):
    return x[..., EDGE + shift:x.shape[-1] - EDGE + shift]


@pytest.fixture(scope="module")
def session():
    """MVC recordings at activation 1 (5 s) and a 30 s trial, both with mains pickup and noise."""
    model = SEMGModel(mvc_rms=GAINS, mains_amplitude=0.2, mains_phase=(0.0, 1.0, 2.0))
    R = mvc_from_recording(synthesize_emg(np.ones((3, int(5 * FS))), model, rng=21), CFG)
    a = smooth_random_activation(3, 30.0, rng=22)
    return model, R, a, synthesize_emg(a, model, rng=23)


def test_mvc_is_the_rectified_mean_at_full_activation(session):
    # √(2/π) g, biased up by the peak of the 0.5 s mean of a fluctuating envelope (measured +3-6 %)
    R = session[1]
    ratio = R / (math.sqrt(2 / math.pi) * np.array(GAINS))
    assert np.all((ratio > 1.0) & (ratio < 1.1))


def test_normalised_offline_envelope_tracks_the_true_activation(session):
    model, R, a, raw = session
    u = inner(EMGProcessor(CFG, mvc=R).offline(raw))
    a = inner(a)
    for c in range(3):
        assert np.corrcoef(u[c], a[c])[0, 1] > 0.9     # measured ≈ 0.97
        slope, offset = np.polyfit(a[c], u[c], 1)
        assert slope == pytest.approx(1.0, abs=0.1)    # scale recovered up to the MVC bias
        assert abs(offset) < 0.05


def test_normalised_stream_tracks_the_true_activation_after_its_lag(session):
    model, R, a, raw = session
    u = EMGProcessor(CFG, mvc=R).stream().process(raw)
    L = int(round(envelope_lag(CFG) * FS))
    for c in range(3):
        assert np.corrcoef(inner(u[c], L), inner(a[c]))[0, 1] > 0.9


def test_mains_pickup_is_removed(session):
    model, R, a, raw = session
    p = EMGProcessor(CFG, mvc=R)
    clean = synthesize_emg(a, SEMGModel(mvc_rms=GAINS, mains_amplitude=0.0), rng=23)  # same noise draws
    for mode in (p.offline, lambda x: p.stream().process(x)):
        diff = inner(mode(raw) - mode(clean))
        assert np.abs(diff).max() < 0.01               # of the MVC level; 0.2 mV mains vs 0.3-1 mV EMG
    # mains alone: after the transient its envelope is < −30 dB of its unfiltered 2M/π
    t = np.arange(int(4 * FS)) / FS
    mains = 0.2 * np.sin(2 * np.pi * 50.0 * t + 0.4)[None]
    u = EMGProcessor(CFG).stream().process(mains)
    assert 20 * math.log10(np.abs(u[0, EDGE:]).max() / (2 * 0.2 / math.pi)) < -30.0


def test_stationary_level_is_the_gaussian_rectified_mean_with_filtered_sensor_noise():
    # x = g a s + w: after the front-end H, Var = (g a)² ⟨|H|²⟩_band + σ_w² ⟨|H|²⟩_[0, fs/2]
    # and the envelope (DC gain 1) is √(2/π) times its square root
    g, level, sigma_w = 0.5, 0.3, 0.05
    model = SEMGModel(mvc_rms=g, mains_amplitude=0.0, noise_rms=sigma_w)
    raw = synthesize_emg(np.full((4, int(12 * FS)), level), model, rng=31)
    f = np.linspace(0.0, FS / 2, 20001)
    h2 = np.abs(signal.sosfreqz(CFG.front_sos(), worN=f, fs=FS)[1]) ** 2
    band = (f >= 20.0) & (f <= 450.0)
    var = (g * level) ** 2 * h2[band].mean() + sigma_w ** 2 * h2.mean()
    u = EMGProcessor(CFG).offline(raw)
    assert inner(u).mean() == pytest.approx(math.sqrt(2 / math.pi * var), rel=0.01)


def test_eq1_recovers_the_activation_for_a_nonlinear_shape_factor():
    A = -3.0
    model = SEMGModel(shape_factor=A, mains_amplitude=0.1)
    R = mvc_from_recording(synthesize_emg(np.ones((2, int(5 * FS))), model, rng=41), CFG)
    a = smooth_random_activation(2, 30.0, rng=42)
    u = inner(EMGProcessor(CFG).offline(synthesize_emg(a, model, rng=43)))
    a = inner(a)
    a_hat = activation(u, A, R[:, None])
    for c in range(2):
        assert np.corrcoef(a_hat[c], a[c])[0, 1] > 0.9
        # eq. (1) undoes the curvature: its error is far below that of the raw u / R
        assert np.abs(a_hat[c] - a[c]).mean() < 0.06
        assert np.abs(a_hat[c] - a[c]).mean() < 0.5 * np.abs(u[c] / R[c] - a[c]).mean()
