"""Xu 2023 controller and admittance baseline: closed forms of the tracking loop and the gain law."""

import numpy as np
import pytest

from aan.controllers.admittance import AdmittanceController, AdmittanceGains
from aan.controllers.xu2023 import (TabulatedEstimate, XuController, XuGains, deformation_windows,
                                    gain_change_rate)
from aan.patients import ConstantTorque
from aan.robots.hipknee import HipKneeRobot
from aan.sim import SimOptions, simulate
from support import Sinusoid


def zero_required(t):
    return np.ones((np.size(t), 2))


def run(controller, reference, patient, trials=1, period=None, q0=None):
    robot = HipKneeRobot()
    T = reference.period if period is None else period
    q, qd, _ = reference.joint([0.0])
    opts = SimOptions(dt=1e-3, trial_period=T, trials=trials, reset=False, record_every=10)
    return simulate(robot, patient, reference, controller, q0=q[0] if q0 is None else q0, qd0=qd[0], options=opts)


def test_exact_model_tracks_the_reference_exactly_without_a_human():
    robot = HipKneeRobot()
    ref = Sinusoid(period=2.0)
    ctrl = XuController(model=robot, reference=ref, required_torque=zero_required,
                        gains=XuGains(deformation=False, adapt=False))
    res = run(ctrl, ref, ConstantTorque((0.0, 0.0)))
    # e = 0 is invariant when the model is exact and the state starts on the reference
    assert np.max(np.abs(res.signal("qt1", 0))) < 1e-8
    assert np.max(np.abs(res.signal("qt2", 0))) < 1e-8


@pytest.mark.parametrize("comp", [0.0, 1.0])
def test_human_torque_offset_is_tau_over_KD_lambda_or_cancelled(comp):
    """Set-point, constant τ_h: M ė + (C + K_D) e = τ_h − comp·τ̂_h ⇒ q̃ → (1 − comp) τ_h / (K_D Λ)."""
    robot = HipKneeRobot()
    ref = Sinusoid(period=4.0, amp=(0.0, 0.0), offset=(0.3, 0.6))
    tau = np.array([6.0, -3.0])
    est = TabulatedEstimate(1.0, np.tile(tau, (10, 1)))
    g = XuGains(deformation=False, adapt=False, compensation=comp, KD0=(20.0, 15.0), lam=(5.0, 4.0))
    ctrl = XuController(model=robot, reference=ref, required_torque=zero_required, estimate=est, gains=g)
    res = run(ctrl, ref, ConstantTorque(tau))
    qt_end = res.summaries[-1].get("final", "qt1", "qt2")[0]
    expect = (1.0 - comp) * tau / (np.array(g.KD0) * np.array(g.lam))
    np.testing.assert_allclose(qt_end, expect, atol=2e-4)


def test_gain_change_rate_matches_the_fig7_reading():
    """τ_exp = 0.1, ω_nom = 0.5: participation 0.2 → 0.5 gives ω = −0.6; 0.5 → 0.2 gives +0.6 (eq. (22))."""
    kw = dict(tau_exp=0.1, omega_nom=0.5, u_floor=0.02, omega_max=0.9)
    w_up, _ = gain_change_rate(0.2, 0.5, **kw)
    w_down, _ = gain_change_rate(0.5, 0.2, **kw)
    assert w_up == pytest.approx(-0.3 / 0.1 * (0.5 / 0.2) ** -1 * 0.5)
    assert w_down == pytest.approx(0.3 / 0.1 * (0.2 / 0.5) * 0.5)
    assert w_up < 0 < w_down
    same, _ = gain_change_rate(0.4, 0.4, **kw)
    assert same == 0.0
    # a previous effort of 0 is floored instead of dividing by zero
    w0, _ = gain_change_rate(0.0, 0.9, **kw)
    assert w0 == pytest.approx((0.02 - 0.9) / 0.1 * (0.02 / 0.9) * 0.5)
    # a large rise is clamped inside (−1, 1): 0.5 → 1.0 gives −1.25 unclamped
    w1, clamped = gain_change_rate(0.5, 1.0, **kw)
    assert w1 == -0.9 and clamped


def test_admittance_settles_at_tau_over_Kd_plus_the_loop_offset():
    """Set-point, constant τ_h: x_a → τ/K_d; the loop (no −τ̂_h) adds τ/(K_D Λ) ⇒ q → q* + τ/K_d + τ/(K_D Λ)."""
    robot = HipKneeRobot()
    ref = Sinusoid(period=6.0, amp=(0.0, 0.0), offset=(0.3, 0.6))
    tau = np.array([5.0, 2.0])
    g = AdmittanceGains(Kd=(100.0, 80.0), Dd=(30.0, 30.0))
    res = run(AdmittanceController(model=robot, gains=g), ref, ConstantTorque(tau))
    s = res.summaries[-1]
    xa = s.get("final", "phi1", "phi2")[0]
    np.testing.assert_allclose(xa, tau / np.array(g.Kd), rtol=1e-3)
    q = s.get("final", "q1", "q2")[0]
    np.testing.assert_allclose(q - ref.offset, tau / np.array(g.Kd) + tau / (np.array(g.KD) * np.array(g.lam)),
                               atol=3e-4)


def test_deformation_windows_follow_the_velocity_sign():
    t = np.arange(0, 4.0 + 1e-9, 0.01)
    q = np.stack([np.sin(2 * np.pi * t / 4), np.cos(2 * np.pi * t / 4)], axis=1)
    wins = deformation_windows(q, 0.01, 0.01, 0.1)
    hip = [(t0, p) for j, t0, p in wins if j == 0]
    # sin rises on [0, 1), falls on [1, 3), rises on [3, 4]
    assert [t0 for t0, _ in hip] == pytest.approx([0.0, 1.0, 3.0], abs=0.011)
    assert [p for _, p in hip] == pytest.approx([1.0, 2.0, 1.0], abs=0.011)


def test_bad_gains_name_the_field():
    with pytest.raises(ValueError, match="omega_max"):
        XuGains(omega_max=1.0)
    with pytest.raises(ValueError, match="norm"):
        XuGains(norm="nuclear")
    with pytest.raises(ValueError, match="estimate table"):
        TabulatedEstimate(0.01, np.zeros((5, 3)))
