"""EMG conditioning chain (Xu 2023 Section 2): filter design, notch, streaming vs zero-phase, lag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import signal

from aan._validate import ConfigError
from aan.emg import (EMGFilterConfig, EMGProcessor, SEMGModel, envelope_group_delay, envelope_lag,
                     mvc_from_recording, notch_decay_rate, notch_settling_time,
                     smooth_random_activation, synthesize_emg)

FS = 1024.0
CFG = EMGFilterConfig()


def db(x):
    return 20.0 * np.log10(np.abs(x))


def response(sos, f):
    return signal.sosfreqz(sos, worN=np.atleast_1d(np.asarray(f, float)), fs=FS)[1]


def window_peaks(y, f0=50.0):
    """Peak |y| in consecutive windows of ~10 periods of f0 and the window centres [s]:
    the envelope of a decaying f0 oscillation."""
    n = int(round(10 * FS / f0))
    k = y.size // n
    return np.abs(y[: k * n]).reshape(k, n).max(axis=1), (np.arange(k) + 0.5) * n / FS


# ---------------------------------------------------------------- config validation

@pytest.mark.parametrize("kwargs, field", [
    (dict(fs=0.0), "fs"),
    (dict(fs=float("nan")), "fs"),
    (dict(band=(10.0, 512.0)), "band[1]"),      # at Nyquist
    (dict(band=(10.0, 600.0)), "band[1]"),
    (dict(band=(0.0, 500.0)), "band[0]"),
    (dict(band=(300.0, 200.0)), "low < high"),
    (dict(band=(10.0,)), "band"),
    (dict(band_order=-4), "band_order"),
    (dict(band_order=0), "band_order"),
    (dict(band_order=2.5), "band_order"),
    (dict(band_order=True), "band_order"),
    (dict(envelope_order=-1), "envelope_order"),
    (dict(mains=55.0), "mains"),
    (dict(mains=60.0, fs=100.0, band=(10.0, 40.0)), "mains"),
    (dict(notch_q=0.0), "notch_q"),
    (dict(notch_q=float("inf")), "notch_q"),
    (dict(envelope_cutoff=512.0), "envelope_cutoff"),
    (dict(envelope_cutoff=-6.0), "envelope_cutoff"),
])
def test_config_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        EMGFilterConfig(**kwargs)


def test_config_defaults_are_the_paper_chain():
    assert (CFG.fs, CFG.band, CFG.mains) == (1024.0, (10.0, 500.0), 50.0)
    assert CFG.front_sos().shape == (CFG.band_order + 1, 6)


# ---------------------------------------------------------------- band-pass design

@pytest.mark.parametrize("order", [1, 2, 4, 6, 8])
def test_bandpass_is_stable_with_the_edge_at_098_nyquist(order):
    p = signal.sos2zpk(EMGFilterConfig(band_order=order).bandpass_sos())[1]
    assert np.abs(p).max() < 1.0


def test_bandpass_order4_numbers():
    sos = CFG.bandpass_sos()
    assert np.abs(signal.sos2zpk(sos)[1]).max() == pytest.approx(0.9768, abs=5e-4)
    # Butterworth: exactly 1/√2 at both design edges
    np.testing.assert_allclose(np.abs(response(sos, [10.0, 500.0])), 1 / math.sqrt(2), rtol=1e-9)
    # below 300 Hz the band-pass is a 10 Hz 4th-order high-pass (to 0.05 dB)
    f = np.linspace(1.0, 300.0, 3000)
    hp = signal.butter(4, 10.0, btype="highpass", fs=FS, output="sos")
    assert np.abs(db(response(sos, f)) - db(response(hp, f))).max() < 0.05
    # past the upper edge it falls steeply: ≤ −60 dB at 510 Hz
    assert db(response(sos, 510.0))[0] < -60.0


def test_bandpass_passband_deviation_is_the_butterworth_high_pass_closed_form():
    # over 20-400 Hz the largest deviation is at 20 Hz: 10 log10(1 + (10/20)^(2N)) for N = 4
    f = np.linspace(20.0, 400.0, 20000)
    dev = -db(response(CFG.bandpass_sos(), f)).min()
    assert dev == pytest.approx(10 * math.log10(1 + 0.5 ** 8), abs=1e-3)  # 0.0169 dB


# ---------------------------------------------------------------- notch

@pytest.mark.parametrize("mains", [50.0, 60.0])
def test_notch_matches_the_analogue_prototype(mains):
    # |H|² = (f² − f0²)² / ((f² − f0²)² + (f f0 / Q)²); warping at 50 Hz of 1024 Hz is tiny
    cfg = EMGFilterConfig(mains=mains)
    f = mains + np.array([-5.0, -1.0, -0.5, -0.2, -0.05, 0.05, 0.2, 1.0, 5.0])
    d = f ** 2 - mains ** 2
    analog = np.abs(d) / np.hypot(d, f * mains / cfg.notch_q)
    np.testing.assert_allclose(db(response(cfg.notch_sos(), f)), db(analog), atol=0.01)


@pytest.mark.parametrize("mains", [50.0, 60.0])
def test_mains_attenuation_frequency_response_and_steady_state(mains):
    cfg = EMGFilterConfig(mains=mains)
    assert db(response(cfg.front_sos(), mains))[0] < -100.0          # a zero on the unit circle
    t = np.arange(int(4 * FS)) / FS
    front = cfg.front_sos()   # the causal front-end of the stream
    x = np.sin(2 * np.pi * mains * t + 0.3)
    out = signal.sosfilt(front, x)
    residual = math.sqrt(2) * out[int(3 * FS):].std()
    assert db(residual) < -30.0   # requirement; measured ≈ −140 dB after 3 s
    # a non-mains tone passes with the designed gain (independent: steady state = |H(f)|)
    x = np.sin(2 * np.pi * 100.0 * t)
    out = signal.sosfilt(front, x)
    assert math.sqrt(2) * out[int(3 * FS):].std() == pytest.approx(abs(response(front, 100.0)[0]), rel=1e-3)


def test_combined_passband_ripple_outside_the_notch():
    f = np.linspace(20.0, 400.0, 38001)
    gain = db(response(CFG.front_sos(), f))
    away = np.abs(f - 50.0) > 5.0
    # worst point is the notch skirt at 45/55 Hz (prototype: −0.13 dB), not the band-pass
    assert -gain[away].min() == pytest.approx(0.13, abs=0.01)
    assert gain.max() < 1e-6
    assert -gain[np.abs(f - 50.0) > 10.0].min() < 0.04


def test_notch_stopband_is_narrow():
    # ≥ 30 dB only within ±0.026 Hz of 50 Hz: 0.2 Hz of grid drift leaves only ≈ 12.6 dB
    assert db(response(CFG.front_sos(), 50.02))[0] < -30.0
    assert db(response(CFG.front_sos(), 50.03))[0] > -30.0
    assert db(response(CFG.front_sos(), 50.2))[0] == pytest.approx(-12.65, abs=0.05)


def test_notch_transient_decays_at_the_pole_radius_rate():
    # iirnotch: pole radius r² = (1 − β)/(1 + β), β = tan(π f0 / (Q fs))
    beta = math.tan(math.pi * 50.0 / (30.0 * FS))
    r = math.sqrt((1 - beta) / (1 + beta))
    assert notch_decay_rate(CFG) == pytest.approx(-20 * math.log10(r) * FS, rel=1e-3)   # 45.5 dB/s
    t = np.arange(int(2 * FS)) / FS
    x = np.sin(2 * np.pi * 50.0 * t + 0.7)      # mains switched on at t = 0
    y = signal.sosfilt(CFG.front_sos(), x)
    peaks, tc = window_peaks(y)
    use = (tc > 0.2) & (tc < 1.5)
    slope = np.polyfit(tc[use], db(peaks[use]), 1)[0]
    assert -slope == pytest.approx(notch_decay_rate(CFG), rel=0.02)
    # still ≈ −46 dB after 1 s (independent check; −44.7 dB here, peak over 1 s ± 20 ms),
    # at most −40 dB after the 40 dB settling time
    at_1s = db(np.abs(y[int(0.98 * FS):int(1.02 * FS)]).max())
    assert -49.0 < at_1s < -43.0
    ts = notch_settling_time(CFG, 40.0)
    assert ts == pytest.approx(0.88, abs=0.01)
    assert db(np.abs(y[int(ts * FS):]).max()) < -40.0


# ---------------------------------------------------------------- streaming

@pytest.fixture(scope="module")
def emg():
    a = smooth_random_activation(3, 12.0, rng=7)
    return a, synthesize_emg(a, SEMGModel(), rng=8)


@given(st.lists(st.integers(0, 12288), min_size=0, max_size=12))
def test_chunked_stream_equals_one_chunk_exactly(emg, cuts):
    raw = emg[1]
    proc = EMGProcessor(CFG, mvc=[0.4, 0.5, 0.6])
    whole = proc.stream().process(raw)
    s = proc.stream()
    pieces = [s.process(raw[:, i:j]) for i, j in zip([0, *sorted(cuts)], [*sorted(cuts), raw.shape[1]])]
    assert np.array_equal(np.concatenate(pieces, axis=1), whole)


def test_stream_is_the_causal_chain_and_reset_restarts_it(emg):
    raw = emg[1]
    # independent computation with scipy on the designed sections
    expected = signal.sosfilt(CFG.envelope_sos(), np.abs(signal.sosfilt(CFG.front_sos(), raw)))
    s = EMGProcessor(CFG).stream()
    first = s.process(raw)
    np.testing.assert_allclose(first, expected, rtol=1e-12, atol=1e-15)
    s.reset()
    assert np.array_equal(s.process(raw), first)
    assert s.process(raw[:, :0]).shape == (3, 0)
    with pytest.raises(ConfigError, match="3 channels"):
        s.process(raw[:2])


def test_stream_and_offline_agree_on_a_stationary_input():
    # same DC gain (1) for both modes: after the transient the mean levels agree
    raw = synthesize_emg(np.full((4, int(10 * FS)), 0.6), SEMGModel(), rng=3)
    p = EMGProcessor(CFG)
    m = int(2 * FS)
    s, o = p.stream().process(raw)[:, m:].mean(axis=1), p.offline(raw)[:, m:].mean(axis=1)
    assert np.abs(s / o - 1).max() < 0.01   # measured ≤ 0.22 %


def test_stream_and_offline_agree_after_shifting_by_the_lag(emg):
    a, raw = emg
    p = EMGProcessor(CFG)
    causal, zero_phase = p.stream().process(raw), p.offline(raw)
    m, L = int(2 * FS), int(round(envelope_lag(CFG) * FS))
    x = zero_phase[:, m:-m]

    def nrmse(y):
        return np.sqrt(((y - x) ** 2).mean(axis=1) / (x ** 2).mean(axis=1))

    shifted = nrmse(causal[:, m + L:causal.shape[1] - m + L])
    unshifted = nrmse(causal[:, m:-m])
    assert shifted.max() < 0.05                # measured ≈ 3.4 %
    assert np.all(shifted < 0.5 * unshifted)   # the lag is most of the disagreement


# ---------------------------------------------------------------- lag

@pytest.fixture(scope="module")
def lags():
    return {n: envelope_lag(EMGFilterConfig(envelope_order=n)) for n in (1, 2, 3, 4)}


def test_envelope_group_delay_closed_form_matches_scipy():
    for n in (1, 2, 3, 4):
        cfg = EMGFilterConfig(envelope_order=n)
        gd = signal.group_delay(signal.sos2tf(cfg.envelope_sos()), w=[0.05], fs=FS)[1][0] / FS
        assert envelope_group_delay(cfg) == pytest.approx(gd, rel=2e-3)


def test_envelope_lag_per_order(lags):
    # from order 2 on the lag is the envelope's DC group delay plus ≈ 1-5 ms (the front-end's
    # carrier delay and the Butterworth delay rising towards f_c): 39, 56, 73 ms
    for n in (2, 3, 4):
        tau = envelope_group_delay(EMGFilterConfig(envelope_order=n))
        assert tau < lags[n] < tau + 0.006
    assert 0.037 < lags[2] < 0.042 and 0.068 < lags[4] < 0.077
    # order 1 leaks the rectified broadband noise, whose phase delay is shorter: 18-21 ms < 26.5
    assert 0.015 < lags[1] < envelope_group_delay(EMGFilterConfig(envelope_order=1))
    assert lags[1] < lags[2] < lags[3] < lags[4]


def test_envelope_lag_does_not_depend_on_the_seed(lags):
    others = [envelope_lag(CFG, seed=s) for s in (1, 2)]
    assert max(abs(o - lags[2]) for o in others) < 0.002


def test_offline_envelope_has_no_lag_and_the_causal_one_has_the_measured_lag(emg):
    a, raw = emg
    p = EMGProcessor(CFG)
    m = int(2 * FS)

    def lag_against_truth(u):
        x = a[0, m:-m] - a[0, m:-m].mean()
        ks = np.arange(-60, 61)
        xc = [np.dot(x, u[0, m + k:u.shape[1] - m + k] - u[0, m + k:u.shape[1] - m + k].mean()) for k in ks]
        return ks[int(np.argmax(xc))] / FS

    assert abs(lag_against_truth(p.offline(raw))) <= 2 / FS
    assert lag_against_truth(p.stream().process(raw)) == pytest.approx(envelope_lag(CFG), abs=3 / FS)


def test_offline_envelope_is_unbiased_up_to_the_record_edges():
    # even-reflection padding: the mean over the first / last 50 ms of 200 stationary records is
    # the mid-record level (odd reflection, scipy's default, gives ≈ +5.5 %); SE ≈ 0.8 %
    raw = synthesize_emg(np.full((200, int(2 * FS)), 0.5), SEMGModel(mains_amplitude=0.0, noise_rms=0.0), rng=9)
    u = EMGProcessor(CFG).offline(raw) / (math.sqrt(2 / math.pi) * 0.25)
    n = int(0.05 * FS)
    assert u[:, :n].mean() == pytest.approx(1.0, abs=0.03)
    assert u[:, -n:].mean() == pytest.approx(1.0, abs=0.03)


# ---------------------------------------------------------------- normalisation and inputs

def test_mvc_normalisation_divides_per_channel(emg):
    raw = emg[1]
    R = np.array([0.2, 0.5, 1.5])
    np.testing.assert_allclose(EMGProcessor(CFG, mvc=R).offline(raw),
                               EMGProcessor(CFG).offline(raw) / R[:, None], rtol=1e-15)


def test_mvc_from_a_tone_is_its_rectified_mean():
    # |A sin| has mean 2A/π; a 100 Hz tone passes with gain ≈ 1 and the 200 Hz ripple of |·| is
    # removed by the 6 Hz envelope
    t = np.arange(int(3 * FS)) / FS
    A = np.array([[0.3], [1.2]])
    raw = A * np.sin(2 * np.pi * 100.0 * t)
    for window in (0.0, 0.5):
        np.testing.assert_allclose(mvc_from_recording(raw, CFG, window=window), 2 * A[:, 0] / np.pi, rtol=2e-3)


@pytest.mark.parametrize("bad, match", [
    (np.zeros(2048), "shape"),
    (np.zeros((1, 2, 2048)), "shape"),
    (np.zeros((0, 2048)), "channel"),
    (np.full((1, 2048), np.nan), "non-finite"),
    (np.full((1, 2048), np.inf), "non-finite"),
    (np.zeros((1, 20)), "samples"),
])
def test_offline_rejects_bad_inputs(bad, match):
    with pytest.raises(ConfigError, match=match):
        EMGProcessor(CFG).offline(bad)


def test_bad_mvc_and_bad_recordings_are_rejected():
    for mvc, match in (([0.5, -1.0], "> 0"), ([np.nan], "finite"), ([[1.0]], "vector"), ([], "vector")):
        with pytest.raises(ConfigError, match=match):
            EMGProcessor(CFG, mvc=mvc)
    with pytest.raises(ConfigError, match="2 channels"):
        EMGProcessor(CFG, mvc=[1.0, 1.0]).offline(np.zeros((3, 2048)))
    with pytest.raises(ConfigError, match="no positive envelope"):
        mvc_from_recording(np.zeros((2, 4096)))
    with pytest.raises(ConfigError, match="longer than 2 trim"):
        mvc_from_recording(np.ones((1, 2048)), window=0.5, trim=1.0)
    with pytest.raises(ConfigError, match="window"):
        mvc_from_recording(np.ones((1, 2048)), window=-1.0)


def test_overflow_raises_instead_of_returning_non_finite_values():
    x = np.full((1, 4096), 1e308)
    x[0, ::2] = -1e308
    with np.errstate(all="ignore"), pytest.raises(FloatingPointError):
        EMGProcessor(CFG).stream().process(x)
