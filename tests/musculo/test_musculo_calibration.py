"""Eq. (6) calibration: recovery of known (A, α) from synthetic data of the model itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, filtfilt, lfilter

from aan._validate import ConfigError
from aan.emg import activation, activation_inverse
from aan.musculo import EMGTorqueEstimator
from aan.musculo.calibration import activation_and_derivative

A_TRUE, ALPHA_TRUE = -2.0, 1.3
FS_RAW = 1000.0  # raw EMG sampling rate of the synthetic electrodes [Hz]
FC = 3.0  # envelope low-pass cut-off [Hz]


def _channel_activations(t, n, seed):
    """Smooth, independent channel activations in (0.02, 0.62)."""
    rng = np.random.default_rng(seed)
    a = np.empty((n, t.size))
    for c in range(n):
        z = sum(rng.normal() * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
                for f in rng.uniform(0.2, 1.5, 4))
        a[c] = 0.02 + 0.6 / (1.0 + np.exp(-1.5 * z))
    return a


@pytest.fixture(scope="module")
def data(model, gait):
    t, dt, q, qd = gait
    a = _channel_activations(t, model.n_channels, 3)
    u = activation_inverse(a, A_TRUE)  # the envelopes that give a through eq. (1)
    tau = model.torque(q, qd, a.T, alpha=ALPHA_TRUE)
    return {"t": t, "dt": dt, "q": q, "qd": qd, "a": a, "u": u, "tau": tau}


@pytest.fixture(scope="module")
def envelopes(data):
    """Envelopes of synthetic raw EMG (u × white noise at 1 kHz): zero-phase and causal low-pass."""
    rng = np.random.default_rng(4)
    up = int(round(FS_RAW * data["dt"]))
    t_raw = np.arange(data["t"].size * up) / FS_RAW
    u_raw = np.array([np.interp(t_raw, data["t"], row) for row in data["u"]])
    rect = np.abs(u_raw * rng.normal(size=u_raw.shape)) * math.sqrt(math.pi / 2)  # E|rect| = u
    b, a = butter(2, FC / (FS_RAW / 2))
    zero_phase = np.maximum(filtfilt(b, a, rect, axis=1)[:, ::up], 0.0)
    causal = np.maximum(lfilter(b, a, rect, axis=1)[:, ::up], 0.0)
    return zero_phase, causal


def test_activation_and_derivative():
    x = np.linspace(0, 1.2, 25)
    for A in (-4.0, -2.0, -0.3, -1e-7, 0.5):
        a, da = activation_and_derivative(x, A)
        if A < 0:
            np.testing.assert_allclose(a, activation(x, A), rtol=1e-12, atol=1e-15)
        h = 1e-6
        fd = (activation_and_derivative(x, A + h)[0] - activation_and_derivative(x, A - h)[0]) / (2 * h)
        np.testing.assert_allclose(da, fd, rtol=1e-5, atol=1e-8)


def test_fit_recovers_A_and_alpha_exactly(model, data):
    est = EMGTorqueEstimator(model).fit(data["u"], data["q"], data["qd"], data["tau"])
    print(f"\nexact data: A = {est.A_:.6f}, alpha = {est.alpha_:.6f}, rel. torque error {est.rel_error_:.2e}, "
          f"{est.n_iter_} BFGS iterations, corr(A, alpha) = {est.correlation_:.4f}, "
          f"cond(H) = {est.condition_number_:.1f}")
    assert est.success_ and not est.at_bound_
    assert abs(est.A_ - A_TRUE) < 1e-3 * abs(A_TRUE)
    assert abs(est.alpha_ - ALPHA_TRUE) < 1e-3 * ALPHA_TRUE
    assert est.rel_error_ < 1e-4
    # predict() goes through aan.emg.activation and MuscleModel.torque
    np.testing.assert_allclose(est.predict(data["u"], data["q"], data["qd"]),
                               model.torque(data["q"], data["qd"], activation(data["u"], est.A_).T, est.alpha_),
                               rtol=1e-12, atol=1e-9)
    assert est.score(data["u"], data["q"], data["qd"], data["tau"]) > 1 - 1e-8


def test_hessian_correlation_and_conditioning(model, data):
    """Against the Gauss-Newton Hessian from finite differences of MuscleModel.torque (zero residual)."""
    est = EMGTorqueEstimator(model).fit(data["u"], data["q"], data["qd"], data["tau"])
    q, qd, u = data["q"], data["qd"], data["u"]

    def tau_hat(A, al):
        return model.torque(q, qd, activation(u, A).T, alpha=al)

    h = 1e-6
    dA = (tau_hat(est.A_ + h, est.alpha_) - tau_hat(est.A_ - h, est.alpha_)) / (2 * h)
    dal = (tau_hat(est.A_, est.alpha_ + h) - tau_hat(est.A_, est.alpha_ - h)) / (2 * h)
    G = np.stack([dA.ravel(), dal.ravel()], axis=1)
    H = 2.0 * G.T @ G / len(q)
    np.testing.assert_allclose(est.hessian_, H, rtol=1e-4)
    corr = -H[0, 1] / math.sqrt(H[0, 0] * H[1, 1])
    ev = np.linalg.eigvalsh(H)
    assert est.correlation_ == pytest.approx(corr, rel=1e-4)
    assert est.condition_number_ == pytest.approx(ev[1] / ev[0], rel=1e-3)
    # weakly identifiable: strongly correlated estimates, ill-conditioned Hessian
    assert 0.9 < est.correlation_ < 0.999
    assert est.condition_number_ > 50


def test_zero_phase_vs_causal_envelopes_and_delay_fit(model, data, envelopes):
    zero_phase, causal = envelopes
    args = (data["q"], data["qd"], data["tau"])
    zp = EMGTorqueEstimator(model).fit(zero_phase, *args)
    lag = EMGTorqueEstimator(model).fit(causal, *args)
    dl = EMGTorqueEstimator(model, fit_delay=True, dt=data["dt"], max_delay=0.2).fit(causal, *args)
    group_delay = math.sqrt(2.0) / (2 * math.pi * FC)  # 2nd-order Butterworth at DC [s]
    print(f"\nzero-phase: A = {zp.A_:.3f}, alpha = {zp.alpha_:.3f}, error {zp.rel_error_:.3f}; "
          f"causal: A = {lag.A_:.3f}, alpha = {lag.alpha_:.3f}, error {lag.rel_error_:.3f}; "
          f"causal + delay: A = {dl.A_:.3f}, alpha = {dl.alpha_:.3f}, delay {dl.delay_ * 1e3:.1f} ms "
          f"(filter group delay {group_delay * 1e3:.1f} ms), error {dl.rel_error_:.3f}")
    assert abs(zp.A_ - A_TRUE) < 0.15 * abs(A_TRUE) and abs(zp.alpha_ - ALPHA_TRUE) < 0.1 * ALPHA_TRUE
    assert zp.rel_error_ < 0.10
    assert lag.rel_error_ > 2.5 * zp.rel_error_  # the lag, not the noise, dominates
    assert abs(dl.delay_ - group_delay) < 0.015
    assert abs(dl.A_ - A_TRUE) < 0.15 * abs(A_TRUE) and dl.rel_error_ < 0.10
    assert dl.delay_scan_.shape == (21, 4)


def test_bounds_hold_when_data_ask_for_more(model, data):
    """Data made with A = −8 (outside [−6, −0.05]): the fit stops at the bound, flagged."""
    u = activation_inverse(data["a"], -8.0)
    est = EMGTorqueEstimator(model).fit(u, data["q"], data["qd"], data["tau"])
    assert est.at_bound_
    assert -6.0 <= est.A_ < -5.99
    wide = EMGTorqueEstimator(model, A_bounds=(-12.0, -0.05)).fit(u, data["q"], data["qd"], data["tau"])
    assert not wide.at_bound_ and abs(wide.A_ + 8.0) < 1e-2


def test_validation(model, data):
    with pytest.raises(ConfigError, match="A0"):
        EMGTorqueEstimator(model, A0=-7.0)
    with pytest.raises(ConfigError, match="A_bounds"):
        EMGTorqueEstimator(model, A_bounds=(-1.0, 0.5))
    with pytest.raises(ConfigError, match="dt"):
        EMGTorqueEstimator(model, fit_delay=True)
    est = EMGTorqueEstimator(model)
    with pytest.raises(ConfigError, match="not fitted"):
        est.predict(data["u"], data["q"], data["qd"])
    with pytest.raises(ConfigError, match=r"envelopes must have shape \(9, T\)"):
        est.fit(data["u"][:4], data["q"], data["qd"], data["tau"])
    with pytest.raises(ConfigError, match="tau_ref must have shape"):
        est.fit(data["u"], data["q"], data["qd"], data["tau"][:10])
    with pytest.raises(ConfigError, match="identically zero"):
        est.fit(data["u"], data["q"], data["qd"], 0 * data["tau"])
    with pytest.raises(ConfigError, match="unknown parameter"):
        est.set_params(beta=1.0)
    assert est.set_params(A0=-3.0).get_params()["A0"] == -3.0
